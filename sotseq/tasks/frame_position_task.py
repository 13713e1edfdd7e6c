"""Position of a frame in the world: s = p(q) ∈ ℝ³ [m]."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from sotseq.tasks.task import FrameTask, KinematicState


class FramePositionTask(FrameTask):
    """s = p(q), the frame origin in the world frame; ∂s/∂q = J_lin (LOCAL_WORLD_ALIGNED)."""

    kind = "frame_position"

    @property
    def dim(self) -> int:
        return 3

    def feature(self, state: KinematicState) -> np.ndarray:
        return np.array(self.placement(state).translation)

    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        return self.frame_jacobian(state, pin.LOCAL_WORLD_ALIGNED)[:3]
