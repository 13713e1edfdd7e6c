"""Velocity estimation: Savitzky–Golay on the configuration manifold, and the noise estimate."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sotseq.errors import SotseqError
from sotseq.identification.velocity import estimate_noise, estimate_velocity
from sotseq.motion import make_motion
from sotseq.simulation.scenarios import generate

DT = 0.005
EDGE = 20  # frames left out at each end (the filter's half-window is 10)


def smooth_posture(robot, n_frames: int = 600, seed: int = 0) -> np.ndarray:
    """Reference posture plus a slow sinusoid on every joint: ``(T, nq)``."""
    rng = np.random.default_rng(seed)
    n_joints = robot.nq - robot.root_nq
    times = np.arange(n_frames) * DT
    amplitude = rng.uniform(0.05, 0.3, n_joints)
    frequency = rng.uniform(0.2, 1.5, n_joints)
    phase = rng.uniform(0.0, 2 * np.pi, n_joints)
    q = np.tile(robot.reference_posture, (n_frames, 1))
    q[:, robot.root_nq :] += amplitude * np.sin(2 * np.pi * frequency * times[:, None] + phase)
    return q


def central_differences(model, q: np.ndarray, dt: float) -> np.ndarray:
    """(q[k+1] ⊖ q[k−1]) / 2dt on the manifold for the interior frames: ``(T − 2, nv)``."""
    return np.array(
        [pin.difference(model, q[k - 1], q[k + 1]) / (2 * dt) for k in range(1, len(q) - 1)]
    )


# ---------------------------------------------------------------- noise estimate


@pytest.mark.parametrize("sigma", [1e-3, 5e-3])
def test_noise_estimate_recovers_white_noise(talos, sigma: float) -> None:
    q = smooth_posture(talos)
    rng = np.random.default_rng(int(sigma * 1e6))
    q[:, talos.root_nq :] += rng.normal(0.0, sigma, q[:, talos.root_nq :].shape)
    assert estimate_noise(talos, q) == pytest.approx(sigma, rel=0.1)


def test_noise_estimate_is_zero_on_smooth_data(talos) -> None:
    assert estimate_noise(talos, smooth_posture(talos)) < 1e-5


def test_noise_estimate_ignores_the_root(talos) -> None:
    q = smooth_posture(talos)
    rng = np.random.default_rng(1)
    q[:, :3] += rng.normal(0.0, 0.01, (len(q), 3))  # a jittery base estimate
    assert estimate_noise(talos, q) < 1e-5


# ---------------------------------------------------------------- velocity estimate


@pytest.fixture(scope="module")
def scale_motions():
    return generate("scale", 0).motion, generate("scale", 0, noise=1e-3).motion


def test_noiseless_velocity_matches_central_differences(talos, scale_motions) -> None:
    motion, _ = scale_motions
    estimate = estimate_velocity(talos, motion)
    assert estimate.qdot.shape == (motion.n_frames, talos.nv)
    assert estimate.q.shape == motion.q.shape
    reference = central_differences(talos.model, motion.q, motion.dt)
    error = (estimate.qdot[1:-1] - reference)[EDGE:-EDGE]
    assert np.sqrt(np.mean(error**2)) < 1e-3
    assert np.abs(reference[:, :6]).max() > 0.05  # the root does move in this scenario
    assert np.sqrt(np.mean(error[:, :6] ** 2)) < 1e-3
    # the smoothed configurations stay on the data
    assert np.abs(estimate.q - motion.q).max() < 1e-4
    assert estimate.noise_std < 1e-6


def test_noisy_velocity_error_matches_reported_noise(talos, scale_motions) -> None:
    clean, noisy = scale_motions
    estimate = estimate_velocity(talos, noisy)
    assert estimate.noise_std == pytest.approx(1e-3, rel=0.1)
    truth = central_differences(talos.model, clean.q, clean.dt)
    joints = slice(talos.root_nv, None)
    error = (estimate.qdot[1:-1] - truth)[EDGE:-EDGE, joints]
    rms = float(np.sqrt(np.mean(error**2)))
    ratio = rms / estimate.velocity_noise_std
    assert 1 / 1.5 < ratio < 1.5, (rms, estimate.velocity_noise_std)
    # and far below what plain differences of the noisy data leave (√2 σ / 2dt ≈ 0.14 rad/s)
    plain = central_differences(talos.model, noisy.q, noisy.dt)[EDGE:-EDGE, joints]
    assert rms < 0.3 * float(np.sqrt(np.mean((plain - truth[EDGE:-EDGE, joints]) ** 2)))
    # the smoothed positions: their error matches position_noise_std as well
    position_error = (estimate.q - clean.q)[EDGE:-EDGE, talos.root_nq :]
    position_ratio = float(np.sqrt(np.mean(position_error**2))) / estimate.position_noise_std
    assert 1 / 1.5 < position_ratio < 1.5


def test_given_noise_std_is_used(talos, scale_motions) -> None:
    _, noisy = scale_motions
    estimate = estimate_velocity(talos, noisy, noise_std=2e-3)
    assert estimate.noise_std == 2e-3
    reference = estimate_velocity(talos, noisy)
    assert estimate.velocity_noise_std == pytest.approx(
        reference.velocity_noise_std * 2e-3 / reference.noise_std
    )
    np.testing.assert_array_equal(estimate.qdot, reference.qdot)


def constant_twist_motion(robot, n_frames: int, twist=(0.3, -0.2, 0.1, 0.4, -0.3, 0.25)):
    """Root moving at a constant body twist, joints at constant rates: (motion, v)."""
    v = np.zeros(robot.nv)
    v[:6] = twist  # [m/s, rad/s], LOCAL frame
    v[robot.root_nv :] = np.linspace(-0.2, 0.2, robot.nv - robot.root_nv)
    q0 = robot.reference_posture.copy()
    q0[3:7] = pin.Quaternion(pin.exp3(np.array([0.2, -0.4, 1.0]))).coeffs()
    q = np.array([pin.integrate(robot.model, q0, v * k * DT) for k in range(n_frames)])
    return make_motion(robot, q, dt=DT), v


def test_free_flyer_root_constant_twist(talos) -> None:
    motion, v = constant_twist_motion(talos, 400)  # 2 s: the root turns by ≈ 1 rad
    estimate = estimate_velocity(talos, motion)
    np.testing.assert_allclose(estimate.qdot[:, :6], np.tile(v[:6], (400, 1)), atol=1e-6)
    np.testing.assert_allclose(estimate.qdot[:, 6:], np.tile(v[6:], (400, 1)), atol=1e-6)
    np.testing.assert_allclose(estimate.q, motion.q, atol=1e-9)
    np.testing.assert_allclose(estimate.displacement[-1], v * 399 * DT, atol=1e-9)


def test_free_flyer_root_turning_more_than_half_a_turn(talos) -> None:
    motion, v = constant_twist_motion(talos, 1000, twist=(0.3, -0.2, 0.1, 0.0, 0.0, 1.0))
    estimate = estimate_velocity(talos, motion)  # the root turns by 5 rad in all
    np.testing.assert_allclose(estimate.qdot[:, :6], np.tile(v[:6], (1000, 1)), atol=1e-6)
    np.testing.assert_allclose(estimate.q, motion.q, atol=1e-9)


@pytest.mark.parametrize("n_frames", [2, 3, 5])
def test_short_motions(talos, n_frames: int) -> None:
    motion, v = constant_twist_motion(talos, n_frames)
    estimate = estimate_velocity(talos, motion)
    assert estimate.qdot.shape == (n_frames, talos.nv)
    assert estimate.q.shape == (n_frames, talos.nq)
    assert np.all(np.isfinite(estimate.qdot))
    assert np.isfinite(estimate.velocity_noise_std)
    np.testing.assert_allclose(estimate.qdot, np.tile(v, (n_frames, 1)), atol=1e-6)


@pytest.mark.parametrize("window", [0.0, -0.1])
def test_non_positive_window_raises(talos, scale_motions, window: float) -> None:
    with pytest.raises(SotseqError, match="window"):
        estimate_velocity(talos, scale_motions[0], window=window)
