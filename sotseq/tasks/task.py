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
Over a whole motion they read a :class:`KinematicArrays` instead — one pinocchio pass per
frame, recording the placements and world-aligned Jacobians of the frames the tasks name and
the centre of mass — and compute their features, Jacobians and extras from it in numpy over
the time axis (:meth:`Task.features_over`, :meth:`Task.feature_jacobians_over`,
:meth:`Task.extras_over`): the same values as the per-frame methods, which the tests check.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from sotseq.robots.model import RobotModel
from sotseq.tasks.rotations import skew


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


class KinematicArrays:
    """One pinocchio pass per frame over configurations ``(T, nq)``, stacked over time.

    Per frame: ``computeJointJacobians`` (forward kinematics and the world-frame motion
    subspaces of every joint, ``data.J``, copied once), ``updateFramePlacements`` (the
    placements of the frames asked for are read), and the CoM and its Jacobian from that same
    pass. A frame's Jacobian is then derived in numpy over the whole time axis, as
    ``getFrameJacobian`` derives it from ``data.J``: the columns of the joints supporting the
    frame, their linear rows moved to the frame's origin (LOCAL_WORLD_ALIGNED:
    J_lin − [p]× J_ang), and rotated into the frame for LOCAL (blockdiag(Rᵀ, Rᵀ) J_lwa).
    Without ``jacobians`` the pass is ``forwardKinematics`` and ``updateFramePlacements``.

    Attributes:
        q: ``(T, nq)`` the configurations.
        positions / rotations: frame index → ``(T, 3)`` / ``(T, 3, 3)`` world placement.
        com / com_jacobian: ``(T, 3)`` / ``(T, 3, nv)`` (None when not asked for).
        joint_positions: joint index → ``(T, 3)`` world position of the joints asked for.
    """

    def __init__(
        self,
        robot: RobotModel,
        configurations: np.ndarray,
        frames: Iterable[int] = (),
        com: bool = False,
        jacobians: bool = True,
        joints: Iterable[int] = (),
    ) -> None:
        model, data = robot.model, robot.create_data()
        q = np.asarray(configurations, dtype=float)
        n, nv = len(q), robot.nv
        frames, joints = tuple(dict.fromkeys(frames)), tuple(dict.fromkeys(joints))
        self.robot, self.q = robot, q
        homogeneous = {f: np.empty((n, 4, 4)) for f in frames}
        self._joint_jacobians = np.empty((n, 6, nv)) if jacobians else None
        self.com = np.empty((n, 3)) if com else None
        self.com_jacobian = np.empty((n, 3, nv)) if com and jacobians else None
        self.joint_positions = {j: np.empty((n, 3)) for j in joints}
        placements = data.oMf
        for k in range(n):
            if self._joint_jacobians is not None:
                pin.computeJointJacobians(model, data, q[k])
                self._joint_jacobians[k] = data.J
            else:
                pin.forwardKinematics(model, data, q[k])
            pin.updateFramePlacements(model, data)
            for f, stack in homogeneous.items():
                stack[k] = placements[f].homogeneous
            if self.com_jacobian is not None:
                self.com_jacobian[k] = pin.jacobianCenterOfMass(model, data, False)
                self.com[k] = data.com[0]  # type: ignore[index]
            elif self.com is not None:
                self.com[k] = pin.centerOfMass(model, data, pin.POSITION, False)  # (this pass)
            for j, trajectory in self.joint_positions.items():
                trajectory[k] = data.oMi[j].translation
        self.positions = {f: np.ascontiguousarray(h[:, :3, 3]) for f, h in homogeneous.items()}
        self.rotations = {f: np.ascontiguousarray(h[:, :3, :3]) for f, h in homogeneous.items()}
        self._world: dict[int, np.ndarray] = {}
        self._local: dict[int, np.ndarray] = {}

    @property
    def n_frames(self) -> int:
        return len(self.q)

    def _supporting_mask(self, frame: int) -> np.ndarray:
        """``(nv,)`` 1 on the velocity indices of the joints from the root to the frame's
        parent joint, 0 elsewhere."""
        model = self.robot.model
        mask = np.zeros(self.robot.nv)
        for j in model.supports[model.frames[frame].parentJoint]:
            if j > 0:
                mask[model.joints[j].idx_v : model.joints[j].idx_v + model.joints[j].nv] = 1.0
        return mask

    def world_jacobian(self, frame: int) -> np.ndarray:
        """``(T, 6, nv)`` the frame's LOCAL_WORLD_ALIGNED Jacobian (linear rows first)."""
        if frame not in self._world:
            if self._joint_jacobians is None:
                raise ValueError("this pass was run without Jacobians")
            jacobian = self._joint_jacobians * self._supporting_mask(frame)
            jacobian[:, :3] -= skew(self.positions[frame]) @ jacobian[:, 3:]  # J_lin − [p]× J_ang
            self._world[frame] = jacobian
        return self._world[frame]

    def local_jacobian(self, frame: int) -> np.ndarray:
        """``(T, 6, nv)`` the frame's LOCAL Jacobian (linear rows first)."""
        if frame not in self._local:
            transposed = np.ascontiguousarray(np.swapaxes(self.rotations[frame], -1, -2))
            world = self.world_jacobian(frame).reshape(self.n_frames, 2, 3, -1)
            self._local[frame] = (transposed[:, None] @ world).reshape(self.n_frames, 6, -1)
        return self._local[frame]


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

    @property
    def frames(self) -> tuple[int, ...]:
        """The frame indices the task reads (what :class:`KinematicArrays` must record)."""
        return ()

    @property
    def reads_com(self) -> bool:
        """Whether the task reads the centre of mass."""
        return False

    @abstractmethod
    def features_over(self, arrays: KinematicArrays) -> np.ndarray:
        """s(q(t)) over a motion: ``(T, feature_dim)``, the values of :meth:`feature`."""

    @abstractmethod
    def feature_jacobians_over(self, arrays: KinematicArrays) -> np.ndarray:
        """∂s/∂q over a motion: ``(T, feature_dim, nv)``, the values of
        :meth:`feature_jacobian` (a constant Jacobian may be a read-only broadcast view)."""

    def extras_over(self, arrays: KinematicArrays) -> dict[str, np.ndarray]:
        """:meth:`extras` over a motion: key → ``(T, ...)``."""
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

    @property
    def frames(self) -> tuple[int, ...]:
        return (self.frame_index,)

    def frame_jacobian(self, state: KinematicState, reference: pin.ReferenceFrame) -> np.ndarray:
        """The frame's ``(6, nv)`` Jacobian (linear rows first) in ``reference``."""
        return pin.getFrameJacobian(self.robot.model, state.data, self.frame_index, reference)

    def spec(self) -> dict[str, Any]:
        return {**super().spec(), "frame": self.frame}
