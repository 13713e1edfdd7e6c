"""Identification of the stack of tasks behind a motion (paper §III), end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sotseq.errors import MotionError, SotseqError, UnknownTaskError
from sotseq.identification import (
    STACK_SCHEMA,
    Stack,
    identify_stack,
    prepare_identification,
    projected_motion_norms,
    stack_to_json,
)
from sotseq.identification.context import moving_span
from sotseq.identification.replay import replay_stack
from sotseq.motion import make_motion
from sotseq.reports.evaluation import EvaluationReport, evaluate_identification
from sotseq.simulation.scenarios import generate

DT = 0.005
BENCH_COUNT = 20
BENCH_FIRST_SEED = 0
NOISE = 1e-3


@pytest.fixture(scope="module")
def no_task_stack() -> Stack:
    return identify_stack(generate("reach-no-task", seed=0).motion)


@pytest.fixture(scope="module")
def task_stack(reach_motion) -> Stack:
    return identify_stack(reach_motion)


# ---------------------------------------------------------------- unit: the reach pair


def test_reach_no_task_is_the_right_hand_alone(no_task_stack: Stack) -> None:
    stack = no_task_stack
    assert stack.names == ["right_hand"]
    reasons = {c.name: c.reason for c in stack.constraints}
    assert reasons["left_foot"] == "contact"
    assert reasons["right_foot"] == "contact"
    assert reasons["com"] == "held"
    assert "right_hand" not in reasons and "left_hand" not in reasons
    assert stack.remaining_ratio[0] == 1.0
    assert stack.remaining_ratio[-1] < 0.01
    assert len(stack.remaining_ratio) == len(stack.tasks) + 1
    assert stack.unexplained < 0.01
    assert stack.confidence > 0.9


def test_reach_no_task_parameters(no_task_stack: Stack) -> None:
    motion = generate("reach-no-task", seed=0).motion
    assert motion.truth is not None
    truth = {t["name"]: t for t in motion.truth["segments"][0]["tasks"]}["right_hand"]
    hand = no_task_stack.task("right_hand")
    np.testing.assert_allclose(hand.target, truth["target"], atol=1e-4)
    assert hand.gain == pytest.approx(truth["gain"], rel=1e-3)
    assert hand.kind == "frame_position"
    assert hand.frame == "gripper_right_base_link"
    assert hand.priority == 0
    assert hand.r2 > 0.999
    assert 0.9 < hand.explained <= 1.0 + 1e-9
    with pytest.raises(UnknownTaskError):
        no_task_stack.task("left_hand")


def test_reach_task_has_both_hands(task_stack: Stack) -> None:
    assert set(task_stack.names) == {"right_hand", "left_hand"}
    assert task_stack.remaining_ratio[-1] < 0.01
    assert np.all(np.diff(task_stack.remaining_ratio) <= 1e-12)


def test_stack_json(no_task_stack: Stack) -> None:
    document = json.loads(json.dumps(stack_to_json(no_task_stack)))  # JSON-serialisable
    assert document["schema"] == STACK_SCHEMA == "sotseq/stack/v1"
    assert document["robot"] == no_task_stack.robot
    assert [t["name"] for t in document["tasks"]] == ["right_hand"]
    task = document["tasks"][0]
    for key in ("name", "kind", "frame", "target", "gain"):
        assert key in task
    assert task["kind"] == "frame_position"
    assert task["frame"] == "gripper_right_base_link"
    assert task["target"] == pytest.approx(list(no_task_stack.tasks[0].target))
    assert task["gain"] == pytest.approx(no_task_stack.tasks[0].gain)
    assert {(c["name"], c["reason"]) for c in document["constraints"]} >= {
        ("left_foot", "contact"),
        ("right_foot", "contact"),
        ("com", "held"),
    }
    assert document["remaining_ratio"][0] == 1.0


def test_projected_norms_tell_the_left_hand_task_apart(
    no_task_stack: Stack, task_stack: Stack
) -> None:
    """Paper Fig. 3: after projecting the right hand, only the controlled left hand moves."""
    for stack in (no_task_stack, task_stack):
        assert stack.names[0] == "right_hand"
        times = stack.projection_times
        assert stack.projected_norms.shape == (len(stack.tasks) + 2, len(times))
        assert times[0] == stack.t_start and times[-1] <= stack.t_end
        assert times[-1] > stack.t_end - 0.1  # the projections cover the whole window
    after_right = {
        name: float(np.trapezoid(stack.projected_norms[2], stack.projection_times))
        for name, stack in (("no_task", no_task_stack), ("task", task_stack))
    }
    print("∫‖P q̇‖ after the right hand:", after_right)
    assert after_right["task"] > 10.0 * after_right["no_task"]
    # before any selection the two motions look alike
    before = [
        float(np.trapezoid(s.projected_norms[1], s.projection_times))
        for s in (no_task_stack, task_stack)
    ]
    assert before[1] < 3.0 * before[0]


def test_projected_motion_norms_fig3(reach_motion) -> None:
    """The same curves with the right hand projected out by hand, no selection involved."""
    no_task = generate("reach-no-task", seed=0).motion
    contacts = ("left_foot", "right_foot")
    integrals = {}
    for name, motion in (("no_task", no_task), ("task", reach_motion)):
        times, norms = projected_motion_norms(
            prepare_identification(motion), ["right_hand"], contacts=contacts
        )
        assert norms.shape == (2, len(times))
        integrals[name] = [float(np.trapezoid(n, times)) for n in norms]
    print("∫‖P q̇‖ (constraints, then right hand):", integrals)
    assert integrals["task"][1] > 10.0 * integrals["no_task"][1]
    assert integrals["no_task"][1] < 0.01 * integrals["no_task"][0]
    with pytest.raises(UnknownTaskError):
        projected_motion_norms(prepare_identification(no_task), ["no_such_task"])


# ---------------------------------------------------------------- degenerate input


@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_motionless_recording_gives_an_empty_stack(talos, noise: float) -> None:
    q = np.tile(talos.reference_posture, (400, 1))
    rng = np.random.default_rng(0)
    q[:, talos.root_nq :] += rng.normal(0.0, noise, q[:, talos.root_nq :].shape)
    stack = identify_stack(make_motion(talos, q, dt=DT))
    assert stack.tasks == ()
    assert stack.unexplained == 0
    assert stack.remaining_ratio.tolist() == [1.0]


@pytest.mark.parametrize("seed", range(3))
def test_random_walk_is_never_a_confident_answer(talos, seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = np.tile(talos.reference_posture, (600, 1))
    joints = q[:, talos.root_nq :]
    q[:, talos.root_nq :] = joints + np.cumsum(rng.normal(0.0, 0.003, joints.shape), axis=0)
    stack = identify_stack(make_motion(talos, q, dt=DT, contacts=("left_foot", "right_foot")))
    print(f"random walk {seed}: {stack.names}, unexplained {stack.unexplained:.3f}")
    assert (not stack.tasks and stack.unexplained > 0.5) or stack.confidence < 0.5
    assert stack.confidence < 0.5


def test_unknown_contact_name(reach_motion) -> None:
    with pytest.raises(UnknownTaskError, match="no_such_foot"):
        identify_stack(reach_motion, contacts=("left_foot", "no_such_foot"))
    with pytest.raises(UnknownTaskError):
        identify_stack(reach_motion, constraints=("no_such_constraint",))
    assert issubclass(UnknownTaskError, SotseqError)


# ---------------------------------------------------------------- replay


def test_replay_reproduces_the_reach_task(task_stack: Stack, reach_motion) -> None:
    replay = replay_stack(task_stack, reach_motion)
    assert replay.motion.n_frames == reach_motion.n_frames
    assert replay.joint_rms < 1e-3
    assert set(replay.feature_rms) == {"right_hand", "left_hand"}
    assert max(replay.feature_rms.values()) < 1e-3


# ---------------------------------------------------------------- benchmark sets

BENCH_SETS = {
    ("reach-no-task", 0.0),
    ("reach-task", 0.0),
    ("reach-no-task", NOISE),
    ("reach-task", NOISE),
    ("scale", NOISE),
}


@pytest.fixture(scope="module")
def benchmark():
    """Evaluates each (scenario, noise) set once for the whole module."""
    reports: dict[tuple[str, float], EvaluationReport] = {}

    def report(scenario: str, noise: float) -> EvaluationReport:
        key = (scenario, noise)
        assert key in BENCH_SETS
        if key not in reports:
            reports[key] = evaluate_identification(
                scenario, count=BENCH_COUNT, noise=noise, first_seed=BENCH_FIRST_SEED
            )
            seeds = [r.seed for r in reports[key].results]
            print(f"\n{scenario} noise={noise} seeds={seeds}\n{reports[key].summary()}")
            for result in reports[key].results:
                if not result.exact:
                    print(f"  seed {result.seed}: {result.recognised} vs truth {result.truth}")
        return reports[key]

    return report


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["reach-no-task", "reach-task"])
def test_benchmark_reach_noiseless_exact(benchmark, scenario: str) -> None:
    report = benchmark(scenario, 0.0)
    assert len(report.results) == BENCH_COUNT
    assert report.exact_accuracy == 1.0


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["reach-no-task", "reach-task"])
def test_benchmark_reach_noisy(benchmark, scenario: str) -> None:
    report = benchmark(scenario, NOISE)
    assert report.exact_accuracy >= 0.95


@pytest.mark.slow
def test_benchmark_scale_noisy(benchmark) -> None:
    report = benchmark("scale", NOISE)
    precision, recall, f1 = report.precision_recall_f1
    assert f1 >= 0.95, (precision, recall)
    assert report.exact_accuracy >= 0.90
    assert report.median_angle_error <= 0.01  # gaze direction [rad]


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["reach-no-task", "reach-task", "scale"])
def test_benchmark_noisy_parameters(benchmark, scenario: str) -> None:
    report = benchmark(scenario, NOISE)
    assert report.median_position_error <= 0.01  # [m]
    assert report.median_gain_error <= 0.05  # relative
    assert report.median_replay_feature_rms <= 0.01


@pytest.mark.parametrize("frames", [2, 10, 41])
def test_too_short_motion_is_a_clear_error(talos, reach_motion, frames: int) -> None:
    short = make_motion(talos, reach_motion.q[:frames], dt=reach_motion.dt)
    with pytest.raises(MotionError, match=rf"{frames} frames .* too few to identify"):
        identify_stack(short)


def test_stillness_after_the_motion_changes_nothing() -> None:
    """A converged scale motion followed by 40 s of stillness gives the stack of the motion
    alone, identified on the same span (the stillness would dilute every statistic)."""
    short = generate("scale", seed=0, noise=1e-3, duration=3.0).motion
    long = generate("scale", seed=0, noise=1e-3, duration=43.0).motion
    a, b = identify_stack(short), identify_stack(long)
    truth = {"com_xy", "right_hand", "left_hand", "gaze", "feet_distance"}
    assert set(a.names) == set(b.names) == truth  # (the two hands may come in either order)
    assert b.t_end < 15.0  # the span of the movement, not the whole recording
    for x in a.tasks:  # (a gaze point is loose along its ray)
        y = b.tasks[b.names.index(x.name)]
        if x.name != "gaze":
            np.testing.assert_allclose(x.target, y.target, atol=2e-3, err_msg=x.name)
        assert y.gain == pytest.approx(x.gain, rel=0.02), x.name


def test_the_moving_span_of_a_still_motion_is_all_of_it(talos) -> None:
    q = np.tile(talos.reference_posture, (300, 1))
    motion = make_motion(talos, q, dt=0.005)
    context = prepare_identification(motion)
    assert moving_span(context.velocity, context.settings) == (0, 300)
