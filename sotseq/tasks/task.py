"""The abstract task: a feature s(q), an error e = s(q) ⊖ s*, and their Jacobians.

Every task kind implements two obligations, the feature and its Jacobian with respect to the
configuration (in the ``nv``-dimensional tangent space, as pinocchio's ``integrate`` uses it):

    s = feature(state)               (feature_dim,)
    ∂s/∂q = feature_jacobian(state)  (feature_dim, nv)

For vector features the task error is e = s − s* and J = ∂e/∂q = ∂s/∂q, which is what the
base class provides. Kinds whose error is not a plain difference (orientation: e = log₃(R*ᵀR);
gaze: a 2-D image-plane error) override :meth:`Task.error` and :meth:`Task.jacobian`.

Tasks read a :class:`KinematicState`: the configuration and pinocchio data updated at it, so
that every task of a stack (and every candidate of a library) shares one kinematics pass.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from sotseq.robots.model import RobotModel


class KinematicState:
    """The configuration ``q`` ``(nq,)`` and pinocchio data holding its kinematics.

    :meth:`update` computes joint placements and Jacobians, frame placements, the centre of
    mass and its Jacobian: everything a task reads. One state serves every task at that ``q``.
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.data = robot.create_data()
        self.q = np.array(robot.reference_posture, dtype=float)
        self.update(self.q)

    def update(self, q: np.ndarray) -> KinematicState:
        model = self.robot.model
        self.q = q
        pin.computeJointJacobians(model, self.data, q)
        pin.updateFramePlacements(model, self.data)
        pin.jacobianCenterOfMass(model, self.data, q, False)
        return self


class Task(ABC):
    """A task function on a robot (paper §II-A): feature, error and Jacobians.

    Attributes:
        kind: the registry key of the class (``frame_position``, ``com``…).
        name: the task's name in a candidate library (``right_hand``…).
        robot: the robot the task is evaluated on.
    """

    kind: ClassVar[str]

    def __init__(self, robot: RobotModel, name: str) -> None:
        self.robot = robot
        self.name = name

    @property
    @abstractmethod
    def dim(self) -> int:
        """Dimension of the error e."""

    @property
    def feature_dim(self) -> int:
        """Dimension of the feature s (equal to :attr:`dim` for vector tasks)."""
        return self.dim

    @property
    def target_dim(self) -> int:
        """Dimension of the target s* (equal to :attr:`feature_dim` for vector tasks)."""
        return self.feature_dim

    @property
    def holdable(self) -> bool:
        """Whether a feature value is a valid target (so the task can hold where it is)."""
        return True

    @abstractmethod
    def feature(self, state: KinematicState) -> np.ndarray:
        """s(q): ``(feature_dim,)``."""

    @abstractmethod
    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        """∂s/∂q: ``(feature_dim, nv)``."""

    def extras(self, state: KinematicState) -> dict[str, np.ndarray]:
        """Further per-frame quantities identification needs to fit this task (none here)."""
        return {}

    def error(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        """e = s(q) − s*: ``(dim,)``."""
        return self.feature(state) - target

    def jacobian(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        """J = ∂e/∂q: ``(dim, nv)``."""
        return self.feature_jacobian(state)

    def spec(self) -> dict[str, Any]:
        """The candidate-library entry that rebuilds this task."""
        return {"name": self.name, "kind": self.kind}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class FrameTask(Task, ABC):
    """A task on one operational frame of the robot."""

    def __init__(self, robot: RobotModel, name: str, frame: str) -> None:
        super().__init__(robot, name)
        self.frame = frame
        self.frame_index = robot.frame_id(frame)

    def placement(self, state: KinematicState) -> pin.SE3:
        return state.data.oMf[self.frame_index]

    def frame_jacobian(self, state: KinematicState, reference: pin.ReferenceFrame) -> np.ndarray:
        """The frame's ``(6, nv)`` Jacobian (linear rows first) in ``reference``."""
        return pin.getFrameJacobian(self.robot.model, state.data, self.frame_index, reference)

    def spec(self) -> dict[str, Any]:
        return {**super().spec(), "frame": self.frame}
