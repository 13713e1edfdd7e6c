"""SO(3) and skew-matrix algebra batched over time: the per-frame pinocchio calls of the tasks
(``log3``, ``Jlog3``, ``skew``) as numpy on ``(T, 3, 3)`` stacks, for the kinematics sweep.

Each is checked against pinocchio's own function frame by frame (tests/tasks).
"""

from __future__ import annotations

import numpy as np

_SMALL_ANGLE = 1e-3  # below, the series of log3's Jacobian (next terms ~θ⁴/30240)


def skew(vectors: np.ndarray) -> np.ndarray:
    """[v]× of vectors ``(T, 3)`` → ``(T, 3, 3)``."""
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    zero = np.zeros_like(x)
    return np.stack(
        [
            np.stack([zero, -z, y], axis=-1),
            np.stack([z, zero, -x], axis=-1),
            np.stack([-y, x, zero], axis=-1),
        ],
        axis=-2,
    )


def so3_log(rotations: np.ndarray) -> np.ndarray:
    """log₃ of rotations ``(T, 3, 3)`` → rotation vectors ``(T, 3)``, accurate at every angle.

    θ = atan2(‖v‖/2, (tr R − 1)/2) with v the skew part's vector; ω = θ v/‖v‖ away from π.
    Near π the skew part vanishes, so the axis comes from the symmetric part,
    (R + Rᵀ)/2 − cos θ I = (1 − cos θ) a aᵀ, signed by v.
    """
    vector = np.stack(
        [
            rotations[:, 2, 1] - rotations[:, 1, 2],
            rotations[:, 0, 2] - rotations[:, 2, 0],
            rotations[:, 1, 0] - rotations[:, 0, 1],
        ],
        axis=-1,
    )
    cos = (np.trace(rotations, axis1=-2, axis2=-1) - 1.0) / 2.0
    sin = 0.5 * np.linalg.norm(vector, axis=-1)
    angle = np.arctan2(sin, cos)
    small = angle < 1e-6
    factor = np.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * np.where(small, 1.0, sin)))
    omega = vector * factor[:, None]
    near_pi = cos < -0.99
    if np.any(near_pi):
        r = rotations[near_pi]
        c = cos[near_pi]
        outer = (0.5 * (r + np.swapaxes(r, -1, -2)) - c[:, None, None] * np.eye(3)) / (
            1.0 - c[:, None, None]
        )
        rows = np.arange(len(r))
        column = np.argmax(np.diagonal(outer, axis1=-2, axis2=-1), axis=-1)
        axis = outer[rows, :, column] / np.sqrt(outer[rows, column, column])[:, None]
        sign = np.where(np.einsum("ti,ti->t", axis, vector[near_pi]) < 0.0, -1.0, 1.0)
        omega[near_pi] = axis * (sign * angle[near_pi])[:, None]
    return omega


def so3_log_jacobian(omega: np.ndarray) -> np.ndarray:
    """pinocchio's ``Jlog3`` at exp₃(ω), from the rotation vectors ``(T, 3)`` → ``(T, 3, 3)``:

        Jlog₃ = a I + b ωωᵀ + ½[ω]×,   a = θ sin θ / (2(1 − cos θ)),
                                       b = 1/θ² − sin θ / (2θ(1 − cos θ)),

    (a → 1 − θ²/12, b → 1/12 + θ²/720 as θ → 0), so that d log₃(R) = Jlog₃ ω_local dt.
    """
    theta = np.linalg.norm(omega, axis=-1)
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    ratio = np.sin(safe) / (1.0 - np.cos(safe))
    a = np.where(small, 1.0 - theta**2 / 12.0, safe * ratio / 2.0)
    b = np.where(small, 1.0 / 12.0 + theta**2 / 720.0, 1.0 / safe**2 - ratio / (2.0 * safe))
    return (
        a[:, None, None] * np.eye(3)
        + b[:, None, None] * omega[:, :, None] * omega[:, None, :]
        + 0.5 * skew(omega)
    )
