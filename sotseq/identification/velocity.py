"""Velocity from noisy joint angles: Savitzky–Golay smoothing on the configuration manifold.

Observed data is q(t) only, with noise. Plain differences amplify the noise by √2/dt; instead
each coordinate is fitted locally by a cubic over a sliding window (Savitzky–Golay), which gives
a smoothed q and its derivative in one pass.

The free-flyer root lives on SE(3): configurations are lifted to tangent coordinates by
summing the steps between consecutive frames, x_k = Σⱼ≤ₖ ``pinocchio.difference(q_{j−1}, q_j)``
(exact for revolute joints; for the root the sum of body-frame twists, which never wraps
however far the base turns), filtered there; the derivative of x is the tangent velocity
(the root's body twist, to second order in the step), and the smoothing correction x̂_k − x_k is
applied to each frame with ``integrate``.

The joint noise σ is estimated, unless given, from third differences of the joint coordinates:
for white noise Δ³n has variance 20σ², while a smooth signal contributes only dt³ q⃛. The median
absolute deviation makes it robust to the few frames where a stack switches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.signal import savgol_coeffs, savgol_filter

from sotseq.errors import SotseqError
from sotseq.motion import Motion
from sotseq.robots.model import RobotModel

DEFAULT_WINDOW = 0.1  # [s] Savitzky–Golay window
POLYORDER = 3


@dataclass(frozen=True)
class VelocityEstimate:
    """Smoothed configurations and tangent velocities of a motion.

    Attributes:
        q: ``(T, nq)`` smoothed configurations.
        qdot: ``(T, nv)`` tangent velocities [rad/s, m/s].
        noise_std: σ [rad] of the joint noise (estimated or given).
        velocity_noise_std: [rad/s] standard deviation the noise leaves on each velocity
            coordinate after the filter (σ ‖h‖ / dt, h the derivative filter's coefficients).
        position_noise_std: [rad] the same for the smoothed coordinates.
        window: filter window [samples]; 0 when the motion was too short to filter.
        displacement: ``(T, nv)`` smoothed tangent coordinates x(t) (see the module doc).
    """

    q: np.ndarray
    qdot: np.ndarray
    displacement: np.ndarray
    noise_std: float
    velocity_noise_std: float
    position_noise_std: float
    window: int


def estimate_noise(robot: RobotModel, q: np.ndarray) -> float:
    """σ [rad] of white joint noise, from the MAD of third differences (see module doc)."""
    joints = q[:, robot.root_nq :]
    if joints.shape[0] < 8 or joints.shape[1] == 0:
        return 0.0
    third = np.diff(joints, n=3, axis=0)
    mad = np.median(np.abs(third - np.median(third, axis=0)), axis=0)
    return float(np.median(1.4826 * mad / np.sqrt(20.0)))


def _window_samples(window: float, dt: float, n_frames: int) -> int:
    samples = round(window / dt) | 1  # odd
    samples = max(samples, POLYORDER + 2 + (POLYORDER + 2 + 1) % 2)
    if samples > n_frames:
        samples = n_frames if n_frames % 2 else n_frames - 1
    return samples if samples > POLYORDER + 1 else 0


def estimate_velocity(
    robot: RobotModel,
    motion: Motion,
    window: float = DEFAULT_WINDOW,
    noise_std: float | None = None,
) -> VelocityEstimate:
    """Smooth ``motion.q`` and estimate its tangent velocity (see module doc).

    Args:
        robot: the motion's robot.
        motion: the observed motion.
        window: Savitzky–Golay window [s] (cubic fit); shortened for short motions.
        noise_std: σ [rad] of the joint noise if known; estimated from the data otherwise.
    """
    if window <= 0:
        raise SotseqError(f"velocity window must be > 0 s, got {window}")
    model, dt = robot.model, motion.dt
    n_frames = motion.n_frames
    steps = [pin.difference(model, a, b) for a, b in zip(motion.q[:-1], motion.q[1:], strict=True)]
    lifted = np.vstack([np.zeros(robot.nv), np.cumsum(steps, axis=0)])
    samples = _window_samples(window, dt, n_frames)
    sigma = estimate_noise(robot, motion.q) if noise_std is None else float(noise_std)
    if samples:
        smooth = savgol_filter(lifted, samples, POLYORDER, axis=0, mode="interp")
        rate = savgol_filter(lifted, samples, POLYORDER, deriv=1, delta=dt, axis=0, mode="interp")
        gain_v = float(np.linalg.norm(savgol_coeffs(samples, POLYORDER, deriv=1)))
        gain_q = float(np.linalg.norm(savgol_coeffs(samples, POLYORDER)))
    else:  # too short to filter: central differences
        smooth = lifted
        rate = np.gradient(lifted, dt, axis=0)
        gain_v, gain_q = np.sqrt(0.5), 1.0
    correction = smooth - lifted
    q_smooth = np.array(
        [pin.integrate(model, q, c) for q, c in zip(motion.q, correction, strict=True)]
    )
    qdot = rate
    return VelocityEstimate(
        q=q_smooth,
        qdot=qdot,
        displacement=smooth,
        noise_std=sigma,
        velocity_noise_std=sigma * gain_v / dt,
        position_noise_std=sigma * gain_q,
        window=samples,
    )
