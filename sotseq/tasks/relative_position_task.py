"""Position of one frame in another's frame: s = R_aᵀ(p_b − p_a) ∈ ℝ³ [m].

The "feet distance" task of the paper's scale test (§IV-B): the free foot placed relative to the
support foot. With v world linear velocities and ω_a the LOCAL angular velocity of frame a,
ṡ = R_aᵀ(v_b − v_a) + [s]ₓ ω_a.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from sotseq.robots.model import RobotModel
from sotseq.tasks.rotations import skew
from sotseq.tasks.task import FrameTask, KinematicArrays, KinematicState


class RelativePositionTask(FrameTask):
    """Frame ``other_frame``'s origin expressed in frame ``frame``."""

    kind = "relative_position"

    def __init__(self, robot: RobotModel, name: str, frame: str, other_frame: str) -> None:
        super().__init__(robot, name, frame)
        self.other_frame = other_frame
        self.other_index = robot.frame_id(other_frame)

    @property
    def dim(self) -> int:
        return 3

    def feature(self, state: KinematicState) -> np.ndarray:
        a = self.placement(state)
        b = state.data.oMf[self.other_index]
        return np.array(a.rotation.T @ (b.translation - a.translation))

    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        model = self.robot.model
        a = self.placement(state)
        s = self.feature(state)
        jb = pin.getFrameJacobian(model, state.data, self.other_index, pin.LOCAL_WORLD_ALIGNED)[:3]
        ja = self.frame_jacobian(state, pin.LOCAL_WORLD_ALIGNED)[:3]
        wa = self.frame_jacobian(state, pin.LOCAL)[3:]
        return a.rotation.T @ (jb - ja) + pin.skew(s) @ wa

    @property
    def frames(self) -> tuple[int, ...]:
        return (self.frame_index, self.other_index)

    def features_over(self, arrays: KinematicArrays) -> np.ndarray:
        a, b = self.frame_index, self.other_index
        offset = arrays.positions[b] - arrays.positions[a]
        return np.einsum("tji,tj->ti", arrays.rotations[a], offset)

    def feature_jacobians_over(self, arrays: KinematicArrays) -> np.ndarray:
        a, b = self.frame_index, self.other_index
        rotated = np.swapaxes(arrays.rotations[a], -1, -2)
        linear = arrays.world_jacobian(b)[:, :3] - arrays.world_jacobian(a)[:, :3]
        angular = arrays.local_jacobian(a)[:, 3:]
        return rotated @ linear + skew(self.features_over(arrays)) @ angular

    def spec(self) -> dict[str, Any]:
        return {**super().spec(), "other_frame": self.other_frame}
