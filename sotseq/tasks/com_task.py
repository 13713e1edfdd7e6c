"""Centre of mass: s = c(q) ∈ ℝ³ [m], or its horizontal part (x, y) for balance."""

from __future__ import annotations

from typing import Any

import numpy as np

from sotseq.robots.model import RobotModel
from sotseq.tasks.task import KinematicArrays, KinematicState, Task


class ComTask(Task):
    """s = c(q), ∂s/∂q = J_com (pinocchio's ``jacobianCenterOfMass``)."""

    kind = "com"

    def __init__(self, robot: RobotModel, name: str, horizontal: bool = False) -> None:
        super().__init__(robot, name)
        self.horizontal = horizontal
        self._rows = slice(0, 2 if horizontal else 3)

    @property
    def dim(self) -> int:
        return 2 if self.horizontal else 3

    def feature(self, state: KinematicState) -> np.ndarray:
        return np.array(state.data.com[0][self._rows])

    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        return np.array(state.data.Jcom[self._rows])

    @property
    def reads_com(self) -> bool:
        return True

    def features_over(self, arrays: KinematicArrays) -> np.ndarray:
        assert arrays.com is not None
        return np.ascontiguousarray(arrays.com[:, self._rows])

    def feature_jacobians_over(self, arrays: KinematicArrays) -> np.ndarray:
        assert arrays.com_jacobian is not None
        return np.ascontiguousarray(arrays.com_jacobian[:, self._rows])

    def spec(self) -> dict[str, Any]:
        return {**super().spec(), "horizontal": self.horizontal}
