"""Second-order and minimum-jerk task models, and the choice among models (issue 6).

References are independent of the code under test: the minimum-jerk profile against a
numerical triple integration of its jerk, PD trajectories from their closed forms, and
parameters recovered from trajectories synthesised with known ones.
"""

from __future__ import annotations

import numpy as np
import pytest

from sotseq.identification.task_models import (
    TASK_MODELS,
    MinimumJerkModel,
    SecondOrderModel,
    SelectingModel,
    minimum_jerk_profile,
)

T = np.arange(601) * 0.005  # 3 s at 200 Hz


def _shape_draw(rng: np.random.Generator) -> tuple[float, float, float, float]:
    """(t0, t1, t2, ratio) of a minimum-jerk reach that ends inside the window."""
    t1, t2 = rng.uniform(0.15, 0.45), rng.uniform(0.3, 0.8)
    high, low = -t1 / t2, -(t1 * t1 + 2 * t1 * t2) / (t2 * t2)
    return rng.uniform(0.1, 0.6), t1, t2, high + rng.uniform(0.3, 0.8) * (low - high)


def test_minimum_jerk_profile_is_the_triple_integral_of_its_jerk():
    t0, t1, t2, ratio = 0.3, 0.25, 0.5, -1.0
    u, details = minimum_jerk_profile(T, t0, t1, t2, ratio)
    fine = np.linspace(0.0, 3.0, 300_001)
    h = fine[1] - fine[0]
    edges = t0 + np.cumsum([0.0, t1, t2, details["t3"]])
    jerk = np.select(
        [(fine >= edges[k]) & (fine < edges[k + 1]) for k in range(3)],
        [details["K1"], details["K2"], details["K3"]],
        0.0,
    )
    acceleration = np.cumsum(jerk) * h
    velocity = np.cumsum(acceleration) * h
    position = np.cumsum(velocity) * h
    np.testing.assert_allclose(np.interp(T, fine, position), u, atol=2e-4)
    assert abs(velocity[-1]) < 1e-3 and abs(acceleration[-1]) < 1e-2  # at rest at the end
    assert u[0] == 0.0 and u[-1] == pytest.approx(1.0)
    assert np.all(np.diff(u) >= -1e-12)  # point to point, no overshoot


def test_minimum_jerk_profile_rejects_stages_that_never_stop():
    with pytest.raises(ValueError, match="rest"):
        minimum_jerk_profile(T, 0.0, 0.3, 0.3, -0.5)  # acceleration still ≥ 0 after stage 2


@pytest.mark.parametrize("seed", range(20))
def test_minimum_jerk_parameters_recovered_within_one_percent(seed):
    rng = np.random.default_rng(seed)
    t0, t1, t2, ratio = _shape_draw(rng)
    u, truth = minimum_jerk_profile(T, t0, t1, t2, ratio)
    start = rng.uniform(-0.5, 0.5, 3)
    target = start + rng.uniform(0.1, 0.3, 3) * rng.choice([-1, 1], 3)
    fit = MinimumJerkModel().fit(T, start + np.outer(u, target - start))
    for key in ("t0", "t1", "t2", "t3", "K1", "K2", "K3"):
        assert fit.details[key] == pytest.approx(truth[key], rel=0.01, abs=1e-3), key
    np.testing.assert_allclose(fit.target, target, atol=1e-6)
    assert fit.r2 > 1 - 1e-8


@pytest.mark.parametrize(("omega", "zeta"), [(4.0, 1.0), (6.0, 0.6), (3.0, 1.6)])
def test_second_order_gains_recovered(omega, zeta):
    """Closed-form PD responses (with an initial velocity) give back kp = ω², kd = 2ζω."""
    e0, v0 = np.array([0.2, -0.1, 0.05]), np.array([0.3, 0.0, -0.2])
    if zeta < 1:
        damped = omega * np.sqrt(1 - zeta * zeta)
        b = (v0 + zeta * omega * e0) / damped
        e = np.exp(-zeta * omega * T)[:, None] * (
            np.outer(np.cos(damped * T), e0) + np.outer(np.sin(damped * T), b)
        )
    elif zeta == 1:
        e = np.exp(-omega * T)[:, None] * (e0 + np.outer(T, v0 + omega * e0))
    else:
        root = omega * np.sqrt(zeta * zeta - 1)
        r1, r2 = zeta * omega - root, zeta * omega + root
        a = (v0 + r2 * e0) / (r2 - r1)
        e = np.outer(np.exp(-r1 * T), a) + np.outer(np.exp(-r2 * T), e0 - a)
    target = np.array([0.5, 0.1, 1.0])
    fit = SecondOrderModel().fit(T, target + e)
    assert fit.details["kp"] == pytest.approx(omega * omega, rel=0.01)
    assert fit.details["kd"] == pytest.approx(2 * zeta * omega, rel=0.01)
    np.testing.assert_allclose(fit.target, target, atol=1e-6)
    np.testing.assert_allclose(SecondOrderModel().predict(fit, T), target + e, atol=1e-6)


def test_second_order_nests_the_exponential():
    """An exponential decay is a second-order response with B = 0: both fit it exactly."""
    y = 1.0 + 0.3 * np.exp(-2.5 * T)[:, None]
    assert SecondOrderModel().fit(T, y).r2 > 1 - 1e-10
    assert TASK_MODELS["exponential"].fit(T, y).gain == pytest.approx(2.5, rel=1e-6)


def _trajectory(kind: str, rng: np.random.Generator) -> np.ndarray:
    start = rng.uniform(-0.3, 0.3, 3)
    target = start + rng.uniform(0.08, 0.25, 3) * rng.choice([-1, 1], 3)
    if kind == "exponential":
        progress = 1 - np.exp(-rng.uniform(2.0, 5.0) * T)
    elif kind == "second-order":
        omega = rng.uniform(3.0, 7.0)
        progress = 1 - (1 + omega * T) * np.exp(-omega * T)
    else:
        progress, _ = minimum_jerk_profile(T, *_shape_draw(rng))
    return start + np.outer(progress, target - start)


@pytest.mark.parametrize("kind", ["exponential", "second-order", "minimum-jerk"])
def test_model_choice_on_noisy_trajectories(kind):
    """The information criterion picks the generating model on ≥ 95 % of 20 draws."""
    rng = np.random.default_rng({"exponential": 1, "second-order": 2, "minimum-jerk": 3}[kind])
    chooser = SelectingModel(list(TASK_MODELS.values()))
    chosen = []
    for _ in range(20):
        y = _trajectory(kind, rng)
        chosen.append(chooser.fit(T, y + rng.normal(0.0, 5e-4, y.shape)).model)
    assert chosen.count(kind) >= 19, chosen


def test_an_adequate_exponential_is_kept_without_fitting_the_others():
    y = _trajectory("exponential", np.random.default_rng(5))
    fit = SelectingModel(list(TASK_MODELS.values())).fit(T, y, noise=1e-4)
    assert fit.model == "exponential"


def test_minimum_jerk_figure(tmp_path):
    from sotseq.reports.plotting import plot_minimum_jerk

    y = _trajectory("minimum-jerk", np.random.default_rng(9))
    fit = MinimumJerkModel().fit(T, y)
    path = plot_minimum_jerk(T, y, fit, tmp_path / "fig9.png", title="fig. 9")
    assert path.read_bytes()[:4] == b"\x89PNG" and path.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3))
def test_minimum_jerk_reach_recognised_with_its_timing(seed):
    """A hand driven along a minimum-jerk profile: the right hand, by the minimum-jerk model,
    with the start of the motion and its target (end to end, σ = 1e-3 rad)."""
    from sotseq.identification.identify import identify_stack
    from sotseq.simulation.scenarios import generate

    motion = generate("minjerk-reach", seed=seed, noise=1e-3).motion
    truth = motion.truth["segments"][0]["tasks"]
    hand = next(t for t in truth if t["name"] == "right_hand")
    stack = identify_stack(motion)
    assert stack.names == ["right_hand"]
    task = stack.task("right_hand")
    assert task.model == "minimum-jerk"
    assert np.linalg.norm(task.target - np.array(hand["target"])) < 1e-3
    assert abs(task.parameters["t0"] - hand["t0"]) < 0.1  # the quintic starts more gently


@pytest.mark.slow
@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_second_order_stack_hands_and_gains(noise: float):
    """A PD stack: both hands recognised first, by the second-order model, kp and kd within
    10 %; then its null-space damping, q̈ = −10 q̇ over every velocity coordinate, as a
    second-order regulariser of all coordinates (kp = 0), and nothing else. Noiseless, a
    second-order fit of the torso used to end the stack instead (the damping makes every
    feature decay smoothly), and a posture law over the actuated joints alone did not fit."""
    from sotseq.identification.identify import identify_stack
    from sotseq.simulation.scenarios import generate

    motion = generate("pd-reach", seed=0, noise=noise).motion
    truth = {t["name"]: t for t in motion.truth["segments"][0]["tasks"] if not t["held"]}
    stack = identify_stack(motion)
    assert set(stack.names[:2]) == {"right_hand", "left_hand"}
    for task in stack.tasks[:2]:
        assert task.model == "second-order"
        for key in ("kp", "kd"):
            assert task.parameters[key] == pytest.approx(truth[task.name][key], rel=0.1)
    assert stack.names[2:] == ["posture"]
    damping = stack.task("posture")
    assert damping.model == "posture-regulariser"
    assert damping.parameters["all_coordinates"] == 1.0 and damping.parameters["kp"] == 0.0
    # the noisy velocity regressor biases kd low (errors in variables)
    assert damping.parameters["kd"] == pytest.approx(10.0, rel=0.03 if noise == 0 else 0.1)


def test_only_parts_of_one_feature_replace_each_other(talos):
    """com replaces com_xy, a frame's pose its position; a posture never replaces a task."""
    from sotseq.identification.selection import _same_feature
    from sotseq.robots.candidates import load_candidates

    library = load_candidates(talos)
    assert _same_feature(library["com_xy"], library["com"])
    assert _same_feature(library["right_hand"], library["right_hand_orientation"])
    assert not _same_feature(library["right_hand"], library["posture"])
    assert not _same_feature(library["com"], library["posture"])
    assert not _same_feature(library["right_hand"], library["left_hand"])


@pytest.mark.slow
def test_weighted_ik_posture_regulariser_reported_as_such():
    """Weighted IK: the soft hand task, then the low-weight posture regulariser (fitted on
    velocities in the joints left free), not spurious Cartesian tasks; gains within 10 %."""
    from sotseq.identification.identify import identify_stack
    from sotseq.simulation.scenarios import generate

    motion = generate("qp-right-hand", seed=0, noise=1e-3).motion
    truth = {t["name"]: t for t in motion.truth["segments"][0]["tasks"] if not t["held"]}
    stack = identify_stack(motion)
    assert stack.names == ["right_hand", "posture"]
    posture = stack.task("posture")
    assert posture.model == "posture-regulariser"
    for task in stack.tasks:
        assert task.gain == pytest.approx(truth[task.name]["gain"], rel=0.1)


def test_a_round_prefers_the_part_of_a_feature_and_a_regulariser_over_its_growth(talos):
    """com_xy over com when both fit; com growing from com_xy loses to an adequate
    regulariser (the CoM's height then follows the regulariser); otherwise the best fit."""
    from sotseq.identification.selection import _Candidate, _choose, _part_of
    from sotseq.robots.candidates import load_candidates

    library = load_candidates(talos)
    assert _part_of(library["com_xy"], library["com"])
    assert not _part_of(library["com"], library["com_xy"])
    assert not _part_of(library["right_hand"], library["right_hand_orientation"])
    assert not _part_of(library["right_hand"], library["posture"])

    def candidate(name: str, chi: float) -> _Candidate:
        return _Candidate(name, 1.0, None, chi, 100.0, np.eye(3))  # type: ignore[arg-type]

    com, com_xy = candidate("com", 0.5), candidate("com_xy", 0.9)
    hand, posture = candidate("right_hand", 0.3), candidate("posture", 1.5)
    assert _choose([com, com_xy], library, []).name == "com_xy"
    assert _choose([com, hand], library, []).name == "right_hand"
    assert _choose([com, posture], library, ["com_xy"]).name == "posture"
    assert _choose([com, posture], library, []).name == "com"
    assert _choose([hand, posture], library, ["com_xy"]).name == "right_hand"


@pytest.mark.slow
def test_horizontal_com_task_is_reported_as_com_xy():
    """qp-hands-gaze-com seed 15 moves com_xy while the CoM height drifts: it used to be
    reported as the 3-D com."""
    from sotseq.identification.identify import identify_stack
    from sotseq.simulation.scenarios import generate

    motion = generate("qp-hands-gaze-com", seed=15, noise=1e-3).motion
    truth = {t["name"] for t in motion.truth["segments"][0]["tasks"] if not t["held"]}
    stack = identify_stack(motion)
    assert "com_xy" in stack.names and "com" not in stack.names
    assert set(stack.names) == truth
