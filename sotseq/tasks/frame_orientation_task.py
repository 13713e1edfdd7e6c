"""Orientation of a frame: e = log₃(R*ᵀ R) ∈ ℝ³ [rad].

Rotation vectors are taken relative to the frame's orientation R₀ at the robot's reference
posture, so that the feature stays far from the log₃ cut at π for ordinary motions: the feature
(for plots and fitting) is s = log₃(R₀ᵀR) and a target s* stands for R* = R₀ exp₃(s*). With ω
the frame's angular velocity in its own (LOCAL) frame, d/dt log₃(M) = Jlog₃(M) ω for
M = XᵀR with X constant, hence ∂s/∂q = Jlog₃(R₀ᵀR) J_ω and J = Jlog₃(R*ᵀR) J_ω.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from sotseq.robots.model import RobotModel
from sotseq.tasks.rotations import so3_log, so3_log_jacobian
from sotseq.tasks.task import FrameTask, KinematicArrays, KinematicState


class OrientationChart:
    """Rotation vectors relative to a fixed reference rotation R₀ ``(3, 3)``."""

    def __init__(self, reference: np.ndarray) -> None:
        self.reference = np.array(reference)

    def coordinates(self, rotation: np.ndarray) -> np.ndarray:
        """s = log₃(R₀ᵀR): ``(3,)`` [rad]."""
        return np.array(pin.log3(self.reference.T @ rotation))

    def coordinates_jacobian(self, rotation: np.ndarray, angular_local: np.ndarray) -> np.ndarray:
        """∂s/∂q = Jlog₃(R₀ᵀR) J_ω, J_ω the LOCAL angular Jacobian ``(3, nv)``."""
        return np.array(pin.Jlog3(self.reference.T @ rotation)) @ angular_local

    def coordinates_over(self, rotations: np.ndarray) -> np.ndarray:
        """:meth:`coordinates` of rotations ``(T, 3, 3)`` → ``(T, 3)``."""
        return so3_log(self.reference.T @ rotations)

    def coordinates_jacobian_over(
        self, coordinates: np.ndarray, angular_local: np.ndarray
    ) -> np.ndarray:
        """:meth:`coordinates_jacobian` from the coordinates ``(T, 3)`` and the LOCAL angular
        Jacobians ``(T, 3, nv)`` → ``(T, 3, nv)``."""
        return so3_log_jacobian(coordinates) @ angular_local

    def error(self, rotation: np.ndarray, target: np.ndarray) -> np.ndarray:
        """e = log₃(R*ᵀR) with R* = R₀ exp₃(target): ``(3,)`` [rad]."""
        desired = self.reference @ pin.exp3(target)
        return np.array(pin.log3(desired.T @ rotation))

    def error_jacobian(
        self, rotation: np.ndarray, target: np.ndarray, angular_local: np.ndarray
    ) -> np.ndarray:
        """∂e/∂q = Jlog₃(R*ᵀR) J_ω: ``(3, nv)``."""
        desired = self.reference @ pin.exp3(target)
        return np.array(pin.Jlog3(desired.T @ rotation)) @ angular_local


def reference_chart(robot: RobotModel, frame_index: int) -> OrientationChart:
    """The chart centred on the frame's orientation at the robot's reference posture."""
    state = KinematicState(robot)
    return OrientationChart(state.data.oMf[frame_index].rotation)


class FrameOrientationTask(FrameTask):
    """Orientation of a frame, error on SO(3) (paper §II-A task function)."""

    kind = "frame_orientation"

    def __init__(self, robot: RobotModel, name: str, frame: str) -> None:
        super().__init__(robot, name, frame)
        self.chart = reference_chart(robot, self.frame_index)

    @property
    def dim(self) -> int:
        return 3

    def feature(self, state: KinematicState) -> np.ndarray:
        return self.chart.coordinates(self.placement(state).rotation)

    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        angular = self.frame_jacobian(state, pin.LOCAL)[3:]
        return self.chart.coordinates_jacobian(self.placement(state).rotation, angular)

    def features_over(self, arrays: KinematicArrays) -> np.ndarray:
        return self.chart.coordinates_over(arrays.rotations[self.frame_index])

    def feature_jacobians_over(self, arrays: KinematicArrays) -> np.ndarray:
        angular = arrays.local_jacobian(self.frame_index)[:, 3:]
        return self.chart.coordinates_jacobian_over(self.features_over(arrays), angular)

    def error(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        return self.chart.error(self.placement(state).rotation, target)

    def jacobian(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        angular = self.frame_jacobian(state, pin.LOCAL)[3:]
        return self.chart.error_jacobian(self.placement(state).rotation, target, angular)
