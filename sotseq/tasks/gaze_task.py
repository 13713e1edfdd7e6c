"""Gaze: point a head axis at a 3-D point; a 2-D image-plane error.

With c = Rᵀ(p* − o) the target point in the gaze frame (o, R its placement) and the optical axis
along the frame's x, the error is the pinhole projection e = (c_y / c_x, c_z / c_x): zero when
the axis goes through p*. With the frame's LOCAL velocity (v, ω), ċ = −ω × c − v, so
∂c/∂q = −J_v + [c]ₓ J_ω, and the quotient rule gives J.

The feature (for plots and fitting) is the axis direction in the world, s = R x̂ (unit, 2 DoF),
with ∂s/∂q = −R [x̂]ₓ J_ω. Targets are points [m] in front of the frame (c_x > 0).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from sotseq.tasks.rotations import skew
from sotseq.tasks.task import FrameTask, KinematicArrays, KinematicState

_AXIS = np.array([1.0, 0.0, 0.0])
_MIN_DEPTH = 1e-3  # [m] targets closer to the image plane than this are clipped to it


class GazeTask(FrameTask):
    """Head gaze toward a point (2-D error, 3-D target)."""

    kind = "gaze"

    @property
    def dim(self) -> int:
        return 2

    @property
    def feature_dim(self) -> int:
        return 3

    @property
    def holdable(self) -> bool:
        return False  # the target is a point, the feature a direction

    def feature(self, state: KinematicState) -> np.ndarray:
        return np.array(self.placement(state).rotation @ _AXIS)

    def feature_jacobian(self, state: KinematicState) -> np.ndarray:
        rotation = self.placement(state).rotation
        angular = self.frame_jacobian(state, pin.LOCAL)[3:]
        return -rotation @ pin.skew(_AXIS) @ angular

    def extras(self, state: KinematicState) -> dict[str, np.ndarray]:
        """The gaze frame's origin ``(3,)``, rotation ``(3, 3)`` and LOCAL Jacobian ``(6, nv)``.

        The error depends on the frame's position as well as its axis; with these, identification
        evaluates the error and its Jacobian for any target over a whole motion at once
        (:func:`batched_gaze_jacobian`).
        """
        placement = self.placement(state)
        return {
            "origin": np.array(placement.translation),
            "rotation": np.array(placement.rotation),
            "local_jacobian": self.frame_jacobian(state, pin.LOCAL),
        }

    def features_over(self, arrays: KinematicArrays) -> np.ndarray:
        return arrays.rotations[self.frame_index] @ _AXIS

    def feature_jacobians_over(self, arrays: KinematicArrays) -> np.ndarray:
        angular = arrays.local_jacobian(self.frame_index)[:, 3:]
        return -(arrays.rotations[self.frame_index] @ pin.skew(_AXIS)) @ angular

    def extras_over(self, arrays: KinematicArrays) -> dict[str, np.ndarray]:
        f = self.frame_index
        return {
            "origin": arrays.positions[f],
            "rotation": arrays.rotations[f],
            "local_jacobian": arrays.local_jacobian(f),
        }

    def target_in_frame(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        """c = Rᵀ(p* − o): ``(3,)`` [m]."""
        placement = self.placement(state)
        return np.array(placement.rotation.T @ (target - placement.translation))

    def error(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        c = self.target_in_frame(state, target)
        depth = max(c[0], _MIN_DEPTH)
        return np.array([c[1] / depth, c[2] / depth])

    def jacobian(self, state: KinematicState, target: np.ndarray) -> np.ndarray:
        c = self.target_in_frame(state, target)
        local = self.frame_jacobian(state, pin.LOCAL)
        dc = -local[:3] + pin.skew(c) @ local[3:]
        if c[0] <= _MIN_DEPTH:  # clipped depth: a constant denominator
            return dc[1:] / _MIN_DEPTH
        return np.vstack(
            [
                (dc[1] * c[0] - c[1] * dc[0]) / c[0] ** 2,
                (dc[2] * c[0] - c[2] * dc[0]) / c[0] ** 2,
            ]
        )


def batched_gaze_jacobian(
    target: np.ndarray, origins: np.ndarray, rotations: np.ndarray, local_jacobians: np.ndarray
) -> np.ndarray:
    """∂e/∂q ``(T, 2, nv)`` of the gaze error toward ``target`` ``(3,)`` over a motion.

    ``origins`` ``(T, 3)``, ``rotations`` ``(T, 3, 3)``, ``local_jacobians`` ``(T, 6, nv)``:
    the same formula as :meth:`GazeTask.jacobian`, vectorised over time.
    """
    c = np.einsum("tji,tj->ti", rotations, target - origins)
    dc = -local_jacobians[:, :3] + skew(c) @ local_jacobians[:, 3:]
    depth = np.maximum(c[:, 0], _MIN_DEPTH)[:, None]
    clipped = (c[:, 0] <= _MIN_DEPTH)[:, None]
    rows = []
    for k in (1, 2):
        quotient = (dc[:, k] * depth - c[:, k : k + 1] * dc[:, 0]) / depth**2
        rows.append(np.where(clipped, dc[:, k] / _MIN_DEPTH, quotient))
    return np.stack(rows, axis=1)


def batched_axis_gaze(
    target: np.ndarray, origins: np.ndarray, rotations: np.ndarray, local_jacobians: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The 3-D axis-alignment gaze error ``(T, 3)`` and its Jacobian ``(T, 3, nv)`` toward
    ``target`` ``(3,)`` — the convention of gaze tasks written as e = a − u, a = R x̂ the axis
    and u = r/‖r‖ the unit direction of r = p* − o (pink-style tasks), not this module's
    image-plane one; both vanish at the same configurations. With the LOCAL velocity (v, ω),
    ȧ = −R[x̂]ₓ ω and u̇ = −(I − uuᵀ) R v / ‖r‖, so J = −R[x̂]ₓ J_ω + (I − uuᵀ) R J_v / ‖r‖."""
    offsets = target - origins
    distances = np.maximum(np.linalg.norm(offsets, axis=1), _MIN_DEPTH)[:, None]
    directions = offsets / distances
    error = rotations @ _AXIS - directions
    tangent = (np.eye(3) - directions[:, :, None] * directions[:, None, :]) / distances[:, :, None]
    jacobian = -(rotations @ pin.skew(_AXIS)) @ local_jacobians[:, 3:] + (
        tangent @ rotations @ local_jacobians[:, :3]
    )
    return error, jacobian
