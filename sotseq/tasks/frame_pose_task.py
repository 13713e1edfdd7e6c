"""6-D pose of a frame: e = (p − p*, log₃(R*ᵀR)) ∈ ℝ⁶ [m, rad].

Position and orientation are decoupled (position in the world, orientation error on SO(3),
rotation vectors in the chart of :mod:`frame_orientation_task`), which is how foot contacts are
usually written; the target is (p*, rotation vector of R* in that chart).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from sotseq.robots.model import RobotModel
from sotseq.tasks.frame_orientation_task import reference_chart
from sotseq.tasks.task import FrameTask, KinematicArrays, KinematicState


class FramePoseTask(FrameTask):
    """Position and orientation of a frame; a foot contact is this task held at its start."""

    kind = "frame_pose"

    def __init__(self, robot: RobotModel, name: str, frame: str) -> None:
        super().__init__(robot, name, frame)
        self.chart = reference_chart(robot, self.frame_index)

    @property
    def dim(self) -> int:
        return 6

    def feature(self, state: KinematicState) -> np.ndarray:
        placement = self.placement(state)
        return np.concatenate([placement.translation, self.chart.coordinates(placement.rotation)])

    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        placement = self.placement(state)
        linear = self.frame_jacobian(state, pin.LOCAL_WORLD_ALIGNED)[:3]
        angular = self.frame_jacobian(state, pin.LOCAL)[3:]
        return np.vstack([linear, self.chart.coordinates_jacobian(placement.rotation, angular)])

    def features_over(self, arrays: KinematicArrays) -> np.ndarray:
        f = self.frame_index
        return np.concatenate(
            [arrays.positions[f], self.chart.coordinates_over(arrays.rotations[f])], axis=1
        )

    def feature_jacobians_over(self, arrays: KinematicArrays) -> np.ndarray:
        f = self.frame_index
        angular = arrays.local_jacobian(f)[:, 3:]
        coordinates = self.chart.coordinates_over(arrays.rotations[f])
        return np.concatenate(
            [
                arrays.world_jacobian(f)[:, :3],
                self.chart.coordinates_jacobian_over(coordinates, angular),
            ],
            axis=1,
        )

    def error(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        placement = self.placement(state)
        return np.concatenate(
            [placement.translation - target[:3], self.chart.error(placement.rotation, target[3:])]
        )

    def jacobian(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        placement = self.placement(state)
        linear = self.frame_jacobian(state, pin.LOCAL_WORLD_ALIGNED)[:3]
        angular = self.frame_jacobian(state, pin.LOCAL)[3:]
        return np.vstack(
            [linear, self.chart.error_jacobian(placement.rotation, target[3:], angular)]
        )
