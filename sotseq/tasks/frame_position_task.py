"""Position of a frame in the world: s = p(q) ∈ ℝ³ [m].

The error a controller drives to zero is a convention of that controller (issue 13), and a
candidate says which ones identification should try (``conventions``):

- ``world``: e = p − p*, world-aligned (this project's controllers, TSID's and placo's
  position tasks);
- ``body-log``: e = the translation part of log₆(T(q)⁻¹ T*), the body-frame twist from the
  frame to a target pose T* = (R*, p*) — pink's and mink's ``FrameTask`` with a zero
  orientation cost. Its zero is still p = p*, but the path bows and the wrist turns, so the
  target's orientation R* is a parameter too
  (:func:`~sotseq.identification.task_models.body_log_translation`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from sotseq.robots.model import RobotModel
from sotseq.tasks.task import FrameTask, KinematicArrays, KinematicState

CONVENTIONS = ("world", "body-log")


class FramePositionTask(FrameTask):
    """s = p(q), the frame origin in the world frame; ∂s/∂q = J_lin (LOCAL_WORLD_ALIGNED).

    ``conventions``: the error conventions identification tries for this candidate, the
    first being the one of :meth:`error` (``world``). With ``body-log`` among them, the
    kinematics sweep also records the frame's rotation and its LOCAL Jacobian
    (:meth:`extras`), from which the fit and its control Jacobian are computed.
    """

    kind = "frame_position"

    def __init__(
        self,
        robot: RobotModel,
        name: str,
        frame: str,
        conventions: list[str] | tuple[str, ...] = ("world",),
    ) -> None:
        super().__init__(robot, name, frame)
        unknown = [c for c in conventions if c not in CONVENTIONS]
        if unknown or not conventions or conventions[0] != "world":
            raise ValueError(
                f"conventions must start with 'world' and be among {list(CONVENTIONS)}, "
                f"got {list(conventions)}"
            )
        self.conventions = tuple(dict.fromkeys(conventions))

    @property
    def dim(self) -> int:
        return 3

    def feature(self, state: KinematicState) -> np.ndarray:
        return np.array(self.placement(state).translation)

    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        return self.frame_jacobian(state, pin.LOCAL_WORLD_ALIGNED)[:3]

    def extras(self, state: KinematicState) -> dict[str, np.ndarray]:
        if "body-log" not in self.conventions:
            return {}
        return {
            "rotation": np.array(self.placement(state).rotation),
            "local_jacobian": self.frame_jacobian(state, pin.LOCAL),
        }

    def features_over(self, arrays: KinematicArrays) -> np.ndarray:
        return arrays.positions[self.frame_index]

    def feature_jacobians_over(self, arrays: KinematicArrays) -> np.ndarray:
        return np.ascontiguousarray(arrays.world_jacobian(self.frame_index)[:, :3])

    def extras_over(self, arrays: KinematicArrays) -> dict[str, np.ndarray]:
        if "body-log" not in self.conventions:
            return {}
        f = self.frame_index
        return {"rotation": arrays.rotations[f], "local_jacobian": arrays.local_jacobian(f)}

    def spec(self) -> dict[str, Any]:
        spec = super().spec()
        if self.conventions != ("world",):
            spec["conventions"] = list(self.conventions)
        return spec


def body_log_jacobian(
    target_position: np.ndarray,
    target_rotation: np.ndarray,
    positions: np.ndarray,
    rotations: np.ndarray,
    local_jacobians: np.ndarray,
) -> np.ndarray:
    """∂e/∂q ``(T, 3, nv)`` of the ``body-log`` error, e = trans log₆(T⁻¹T*), over a motion.

    A body-frame velocity ν = J_local q̇ moves T to T exp(ν dt), so T⁻¹T* to exp(−ν dt) T⁻¹T*,
    and d log₆(M) = −Jlog₆(M⁻¹) ν with M = T⁻¹T* (pinocchio's ``Jlog6`` is the inverse right
    Jacobian; the left one at M is the right one at M⁻¹). ``positions`` ``(T, 3)``,
    ``rotations`` ``(T, 3, 3)``, ``local_jacobians`` ``(T, 6, nv)`` (linear rows first).
    """
    target = pin.SE3(np.asarray(target_rotation, dtype=float), np.asarray(target_position, float))
    inverse_target = target.inverse()
    rows = np.empty((len(positions), 3, 6))
    for k, (position, rotation) in enumerate(zip(positions, rotations, strict=True)):
        rows[k] = pin.Jlog6(inverse_target * pin.SE3(rotation, position))[:3]
    return -np.einsum("tij,tjv->tiv", rows, local_jacobians)
