"""Posture: a subset of joint angles, s = q[joints] [rad]; ∂s/∂q selects their velocity columns."""

from __future__ import annotations

from typing import Any

import numpy as np

from sotseq.errors import CandidateLibraryError, UnknownJointError
from sotseq.robots.model import RobotModel
from sotseq.tasks.task import KinematicArrays, KinematicState, Task


class PostureTask(Task):
    """Joint-space task on 1-DoF joints (all non-root joints when ``joints`` is None)."""

    kind = "posture"

    def __init__(self, robot: RobotModel, name: str, joints: list[str] | None = None) -> None:
        super().__init__(robot, name)
        model = robot.model
        self.joints = list(joints) if joints is not None else robot.joint_names
        if not self.joints:
            raise CandidateLibraryError(f"posture task {name!r} has no joints")
        idx_q, idx_v = [], []
        for joint in self.joints:
            if not model.existJointName(joint):
                raise UnknownJointError(joint, robot.joint_names)
            joint_model = model.joints[model.getJointId(joint)]
            if joint_model.nq != 1 or joint_model.nv != 1:
                raise CandidateLibraryError(
                    f"posture task {name!r}: joint {joint!r} is not a 1-DoF joint"
                )
            idx_q.append(joint_model.idx_q)
            idx_v.append(joint_model.idx_v)
        self.idx_q = np.array(idx_q)
        self.idx_v = np.array(idx_v)
        self._selection = np.zeros((len(idx_v), robot.nv))
        self._selection[np.arange(len(idx_v)), self.idx_v] = 1.0

    @property
    def dim(self) -> int:
        return len(self.joints)

    def feature(self, state: KinematicState) -> np.ndarray:
        return np.array(state.q[self.idx_q])

    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        return self._selection.copy()

    def features_over(self, arrays: KinematicArrays) -> np.ndarray:
        return arrays.q[:, self.idx_q]

    def feature_jacobians_over(self, arrays: KinematicArrays) -> np.ndarray:
        return np.broadcast_to(self._selection, (arrays.n_frames, *self._selection.shape))

    def spec(self) -> dict[str, Any]:
        return {**super().spec(), "joints": self.joints}
