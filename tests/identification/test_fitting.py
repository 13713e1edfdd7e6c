"""Task-model fits against closed forms (paper eqs. 6–9) and the gaze image-plane model."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import pytest

from sotseq.identification.task_models import (
    TASK_MODELS,
    ExponentialDecayModel,
    GazeExponentialModel,
    exponential_first_guess,
    fit_exponential_decay,
    gaze_image_error,
)

DT = 0.005
TIMES = np.arange(600) * DT  # 3 s at 200 Hz, the scenarios' sampling
SEEDS = range(8)


def decay(seed: int, times: np.ndarray = TIMES):
    """A seeded s(t) = s* + (s0 − s*) e^{−λt} in 1–3 dimensions: (values, λ, s*, s0)."""
    rng = np.random.default_rng(seed)
    gain = float(rng.uniform(0.5, 10.0))
    dim = int(rng.integers(1, 4))
    target = rng.uniform(-1.0, 1.0, dim)
    direction = rng.normal(size=dim)
    direction /= np.linalg.norm(direction)
    start = target + rng.uniform(0.3, 1.0) * np.sqrt(dim) * direction
    t = times - times[0]
    values = target + (start - target) * np.exp(-gain * t)[:, None]
    return values, gain, target, start


# ---------------------------------------------------------------- exponential decay model


@pytest.mark.parametrize("seed", SEEDS)
def test_noiseless_decay_recovers_gain_and_target(seed: int) -> None:
    values, gain, target, start = decay(seed)
    fit = fit_exponential_decay(TIMES, values)
    assert fit.model == "exponential"
    assert fit.gain == pytest.approx(gain, rel=1e-6)
    scale = max(1.0, float(np.max(np.abs(target))))
    np.testing.assert_allclose(fit.target, target, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(fit.start, start, rtol=0, atol=1e-6 * scale)
    assert fit.r2 == pytest.approx(1.0, abs=1e-9)
    assert fit.residual_rms < 1e-8
    assert fit.target.shape == (values.shape[1],)


@pytest.mark.parametrize("seed", SEEDS)
def test_noisy_decay_errors_are_small(seed: int) -> None:
    values, gain, target, _ = decay(seed)
    rng = np.random.default_rng([seed, 99])
    noisy = values + rng.normal(0.0, 1e-3, values.shape)
    fit = fit_exponential_decay(TIMES, noisy)
    assert abs(fit.gain / gain - 1.0) < 0.02
    assert np.max(np.abs(fit.target - target)) < 1e-3
    # the residual is the noise: neither much above it (bad fit) nor far below (overfit)
    assert 0.8e-3 < fit.residual_rms < 1.2e-3
    assert fit.r2 > 0.99


def test_fit_does_not_depend_on_the_time_origin() -> None:
    values, gain, target, _ = decay(3)
    fit = fit_exponential_decay(TIMES + 12.5, values)
    assert fit.gain == pytest.approx(gain, rel=1e-6)
    np.testing.assert_allclose(fit.target, target, atol=1e-6)


def test_one_dimensional_values_are_accepted() -> None:
    values, gain, target, _ = decay(2)  # seed 2 is one-dimensional
    assert values.shape[1] == 1
    fit = fit_exponential_decay(TIMES, values[:, 0])
    assert fit.gain == pytest.approx(gain, rel=1e-6)
    np.testing.assert_allclose(fit.target, target, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 4])
def test_predict_reproduces_the_fitted_curve(seed: int) -> None:
    values, _, _, _ = decay(seed)
    model = TASK_MODELS["exponential"]
    times = TIMES + 1.0  # a window that does not start at 0
    fit = model.fit(times, values)
    np.testing.assert_allclose(model.predict(fit, times), values, atol=1e-8)
    # on noisy data the prediction's residual is the one the fit reports
    rng = np.random.default_rng(seed)
    noisy = values + rng.normal(0.0, 1e-3, values.shape)
    fit = model.fit(times, noisy)
    residual = noisy - model.predict(fit, times)
    assert np.sqrt(np.mean(residual**2)) == pytest.approx(fit.residual_rms, rel=1e-9)
    assert fit.relative_residual == pytest.approx(fit.residual_rms / fit.amplitude_rms)


def test_parameter_count_and_vector() -> None:
    model = ExponentialDecayModel()
    assert [model.parameter_count(d) for d in (1, 2, 3)] == [3, 5, 7]
    values, gain, target, start = decay(5)
    fit = model.fit(TIMES, values)
    assert fit.parameters.shape == (model.parameter_count(values.shape[1]),)
    assert fit.parameters[0] == pytest.approx(gain, rel=1e-6)
    dim = values.shape[1]  # then s* and s(t₀) − s*
    np.testing.assert_allclose(fit.parameters[1 : 1 + dim], target, atol=1e-6)
    np.testing.assert_allclose(fit.parameters[1 + dim :], start - target, atol=1e-6)


def test_constant_trajectory_has_no_gain() -> None:
    values = np.tile([0.3, -1.2], (len(TIMES), 1))
    fit = fit_exponential_decay(TIMES, values)
    assert np.isnan(fit.gain)
    assert np.isnan(fit.r2)
    assert fit.amplitude_rms == 0.0
    assert fit.residual_rms == 0.0
    np.testing.assert_allclose(fit.target, [0.3, -1.2])
    assert fit.relative_residual == float("inf")


NON_EXPONENTIAL = {
    "sine": lambda rng: np.sin(2 * np.pi * 1.3 * TIMES)[:, None] * [1.0, 0.5],
    "random_walk": lambda rng: np.cumsum(rng.normal(0.0, 0.01, (len(TIMES), 3)), axis=0),
    "step": lambda rng: (TIMES > 1.5).astype(float)[:, None],
    "triangle": lambda rng: np.abs(TIMES - 1.5)[:, None],
}


@pytest.mark.parametrize("shape", sorted(NON_EXPONENTIAL))
def test_non_exponential_trajectories_end_with_a_poor_fit(shape: str) -> None:
    values = NON_EXPONENTIAL[shape](np.random.default_rng(7))
    start = time.perf_counter()
    fit = fit_exponential_decay(TIMES, values)
    seconds = time.perf_counter() - start
    assert seconds < 1.0, f"fit took {seconds:.2f} s"
    assert np.isfinite(fit.gain) and fit.gain > 0
    assert np.all(np.isfinite(fit.target))
    assert fit.r2 < 0.9


def test_fit_cost_is_bounded_on_long_noisy_data() -> None:
    rng = np.random.default_rng(3)
    times = np.arange(20_000) * DT
    values = rng.normal(0.0, 1.0, (len(times), 3))
    start = time.perf_counter()
    fit = fit_exponential_decay(times, values)
    assert time.perf_counter() - start < 3.0
    assert fit.r2 < 0.1


# ---------------------------------------------------------------- closed-form first guess


@pytest.mark.parametrize(
    ("x1", "x2", "x3", "t1", "step"),
    [
        (1.0, 2.0, 0.5, 0.0, 0.1),
        (-0.7, 0.6, 1.3, 0.4, 0.5),  # rising toward x3, not starting at 0
        (3.0, 9.0, -2.0, 0.2, 0.02),
        (0.01, 4.0, 100.0, 0.0, 0.25),
    ],
)
def test_first_guess_is_exact_on_three_equally_spaced_samples(x1, x2, x3, t1, step) -> None:
    times = t1 + step * np.arange(3)
    values = x1 * np.exp(-x2 * times) + x3
    guess = exponential_first_guess(times, values)
    assert guess is not None
    np.testing.assert_allclose(guess, (x1, x2, x3), rtol=1e-7)


def test_first_guess_none_on_collinear_samples() -> None:
    times = np.array([0.0, 0.5, 1.0])
    assert exponential_first_guess(times, np.array([1.0, 2.0, 3.0])) is None
    assert exponential_first_guess(times, np.array([4.0, 4.0, 4.0])) is None


@pytest.mark.parametrize(
    "values",
    [
        [1.0, 0.0, 1.0],  # oscillating: no monotone convergence
        [1.0, 2.0, 4.0],  # growing exponential
    ],
)
def test_first_guess_none_without_a_decaying_exponential(values) -> None:
    assert exponential_first_guess(np.array([0.0, 1.0, 2.0]), np.array(values)) is None


def test_first_guess_rejects_unequal_spacing() -> None:
    with pytest.raises(ValueError, match="equally spaced"):
        exponential_first_guess(np.array([0.0, 1.0, 3.0]), np.array([1.0, 0.5, 0.2]))


# ---------------------------------------------------------------- gaze


def test_gaze_image_error_by_hand() -> None:
    origins = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [0.0, 0.0, 1.0]])
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90° about z
    ry = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # 90° about y
    rotations = np.array([np.eye(3), rz, ry])
    point = np.array([2.0, 0.4, -0.2])
    # frame 0: c = p = (2, 0.4, -0.2)                 → (0.2, -0.1)
    # frame 1: p − o = (1, -1.6, -3.2), c = Rzᵀ(p − o) = (-1.6, -1, -3.2): behind, depth 1e-3
    # frame 2: p − o = (2, 0.4, -1.2), c = Ryᵀ(p − o) = (1.2, 0.4, 2) → (1/3, 5/3)
    expected = np.array([[0.2, -0.1], [-1.0 / 1e-3, -3.2 / 1e-3], [1.0 / 3.0, 5.0 / 3.0]])
    np.testing.assert_allclose(gaze_image_error(point, origins, rotations), expected, rtol=1e-12)


def _look_at(direction: np.ndarray) -> np.ndarray:
    """The smallest rotation taking x̂ to ``direction`` (normalised)."""
    x = np.array([1.0, 0.0, 0.0])
    unit = direction / np.linalg.norm(direction)
    axis = np.cross(x, unit)
    sine = np.linalg.norm(axis)
    if sine < 1e-15:
        return np.eye(3)
    return pin.exp3(axis / sine * np.arctan2(sine, x @ unit))


def gaze_motion(seed: int, moving: bool, n_frames: int = 500):
    """Frames whose image error toward a known point decays as e0 e^{−λt}.

    R(t) = R_look(t) · R_rel(t)ᵀ: R_look(t) points x̂ at p* from o(t); R_rel(t) is a rotation
    about an axis ⊥ x̂ taking x̂ to u(t)/‖u(t)‖, u = (1, e0 e^{−λt}), so c = ρ u/‖u‖.
    """
    rng = np.random.default_rng(seed)
    point = np.array([2.0, 0.0, 1.0]) + rng.uniform(-0.5, 0.5, 3)
    origins = np.tile([0.05, 0.0, 1.5], (n_frames, 1))
    if moving:
        origins = origins + np.linspace(0.0, 1.0, n_frames)[:, None] * rng.uniform(-0.05, 0.05, 3)
    gain = float(rng.uniform(1.0, 6.0))
    e0 = rng.uniform(-0.4, 0.4, 2)
    times = np.arange(n_frames) * DT
    rotations = np.empty((n_frames, 3, 3))
    for k, t in enumerate(times):
        u = np.array([1.0, *(e0 * np.exp(-gain * t))])
        rotations[k] = _look_at(point - origins[k]) @ _look_at(u).T
    return times, origins, rotations, point, gain, e0


def test_synthetic_gaze_motion_is_exponential() -> None:
    times, origins, rotations, point, gain, e0 = gaze_motion(0, moving=True)
    error = gaze_image_error(point, origins, rotations)
    np.testing.assert_allclose(error, e0 * np.exp(-gain * times)[:, None], atol=1e-12)


@pytest.mark.parametrize("moving", [False, True], ids=["fixed_origin", "moving_origin"])
@pytest.mark.parametrize("seed", range(3))
def test_gaze_model_recovers_direction_and_gain(seed: int, moving: bool) -> None:
    times, origins, rotations, point, gain, _ = gaze_motion(seed, moving)
    fit = GazeExponentialModel().fit(times, origins, rotations, initial_gain=0.6 * gain)
    fitted = (fit.target - origins[-1]) / np.linalg.norm(fit.target - origins[-1])
    truth = (point - origins[-1]) / np.linalg.norm(point - origins[-1])
    angle = float(np.arccos(np.clip(fitted @ truth, -1.0, 1.0)))
    assert angle < 1e-3
    assert fit.gain == pytest.approx(gain, rel=0.01)
    assert fit.r2 > 0.999
    if moving:  # parallax makes the depth observable: the point itself is recovered
        assert np.linalg.norm(fit.target - point) < 1e-3


def test_gaze_model_with_rotation_noise_and_no_initial_gain() -> None:
    times, origins, rotations, point, gain, _ = gaze_motion(4, moving=False)
    rng = np.random.default_rng(4)
    noisy = np.array([r @ pin.exp3(rng.normal(0.0, 1e-4, 3)) for r in rotations])
    fit = GazeExponentialModel().fit(times, origins, noisy, initial_gain=float("nan"))
    fitted = (fit.target - origins[-1]) / np.linalg.norm(fit.target - origins[-1])
    truth = (point - origins[-1]) / np.linalg.norm(point - origins[-1])
    assert float(np.arccos(np.clip(fitted @ truth, -1.0, 1.0))) < 1e-3
    assert fit.gain == pytest.approx(gain, rel=0.01)
    np.testing.assert_allclose(fit.start, gaze_image_error(fit.target, origins, noisy)[0])
