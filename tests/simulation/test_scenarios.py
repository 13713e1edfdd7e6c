"""Seeded scenarios: the ground truth is consistent with the generated motion."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from sotseq.errors import ScenarioError, UnknownScenarioError
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import load_robot
from sotseq.simulation.controller import Simulation
from sotseq.simulation.scenarios import (
    BOXING_LABELS,
    BOXING_TRANSITIONS,
    DT,
    SCENARIOS,
    generate,
)
from sotseq.tasks import GazeTask, KinematicState

ROBOT = load_robot("talos")
LIBRARY = load_candidates(ROBOT)
REACH_SEEDS = (0, 1, 2)
NOISE = 1e-3

# (scenario, seed) pairs checked for ground-truth consistency
CASES = [
    *((name, seed) for name in ("reach-no-task", "reach-task") for seed in REACH_SEEDS),
    ("scale", 0),
    ("boxing", 0),
]
HELD_FEET = {
    "reach-no-task": ("left_foot", "right_foot"),
    "reach-task": ("left_foot", "right_foot"),
    "scale": ("left_foot",),
    "boxing": ("left_foot", "right_foot"),
}


@pytest.fixture(scope="module")
def simulations() -> dict[tuple[str, int], Simulation]:
    return {case: generate(*case) for case in CASES}


@pytest.fixture(scope="module")
def noisy() -> Simulation:
    return generate("scale", 0, noise=NOISE)


def track(name: str, q: np.ndarray) -> np.ndarray:
    """The feature of candidate ``name`` at every frame of ``q`` ``(T, nq)``."""
    state = KinematicState(ROBOT)
    task = LIBRARY[name]
    return np.array([task.feature(state.update(row)) for row in q])


def frame_at(simulation: Simulation, t: float) -> int:
    return min(round(t / simulation.motion.dt), simulation.motion.n_frames - 1)


def task_error(record: dict, q: np.ndarray) -> np.ndarray:
    """The task's error at ``q`` (the error() for gaze, feature − target otherwise)."""
    task = LIBRARY[record["name"]]
    assert task.kind == record["kind"]
    state = KinematicState(ROBOT).update(q)
    target = np.array(record["target"])
    if isinstance(task, GazeTask):
        return task.error(state, target)
    return task.feature(state) - target


# --------------------------------------------------------------------------- ground truth


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-{s}" for n, s in CASES])
def test_segments_cover_duration(simulations, case) -> None:
    motion = simulations[case].motion
    segments = motion.truth["segments"]
    assert motion.truth["scenario"] == case[0] and motion.truth["seed"] == case[1]
    assert motion.dt == DT
    assert segments[0]["t_start"] == 0.0
    for before, after in pairwise(segments):
        assert before["t_end"] == after["t_start"], f"{case}: gap at {before['t_end']}"
    assert all(s["t_end"] > s["t_start"] for s in segments)
    assert segments[-1]["t_end"] == pytest.approx(motion.duration, abs=1e-9)


@pytest.mark.parametrize(
    "case",
    [
        ("reach-no-task", 0),
        ("scale", 0),
        ("boxing", 0),
    ],
    ids=["reach-no-task-0", "scale-0", "boxing-0"],
)
def test_last_segment_ends_at_last_sample(simulations, case) -> None:
    motion = simulations[case].motion
    assert motion.truth["segments"][-1]["t_end"] == pytest.approx(motion.duration, abs=1e-9)


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-{s}" for n, s in CASES])
def test_tasks_reach_their_targets(simulations, case) -> None:
    simulation = simulations[case]
    q = simulation.motion.q
    tolerance = 1e-2 if case[0] == "boxing" else 1e-3
    checked = 0
    for segment in simulation.motion.truth["segments"]:
        if case[0] == "boxing" and segment["t_end"] - segment["t_start"] < 0.6:
            continue  # the last instance, cut short by the end of the motion, has not converged
        k = frame_at(simulation, segment["t_end"])
        for record in segment["tasks"]:
            if record["held"]:
                continue
            error = float(np.linalg.norm(task_error(record, q[k])))
            assert error < tolerance, (
                f"{case} seed {case[1]}: {record['name']} is {error:.4g} from its target at the "
                f"end of segment {segment['label']!r} ({segment['t_end']:.3f} s)"
            )
            checked += 1
    assert checked >= 1


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-{s}" for n, s in CASES])
def test_task_errors_are_exponential(simulations, case) -> None:
    """Every task's error follows e(t) = e(t0) exp(−λ (t − t0)) over its segment."""
    simulation = simulations[case]
    q = simulation.motion.q
    for segment in simulation.motion.truth["segments"]:
        k0, k1 = frame_at(simulation, segment["t_start"]), frame_at(simulation, segment["t_end"])
        for record in segment["tasks"]:
            if record["held"]:
                continue
            e0 = task_error(record, q[k0])
            for k in (k0 + (k1 - k0) // 4, (k0 + k1) // 2, k1):
                predicted = e0 * np.exp(-record["gain"] * (k - k0) * DT)
                deviation = np.linalg.norm(task_error(record, q[k]) - predicted)
                assert deviation < 1e-4 + 1e-3 * np.linalg.norm(e0), (
                    f"{case}: {record['name']} in {segment['label']!r} at frame {k} deviates "
                    f"{deviation:.3g} from the exponential (|e0| = {np.linalg.norm(e0):.3g})"
                )


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-{s}" for n, s in CASES])
def test_held_constraints(simulations, case) -> None:
    simulation = simulations[case]
    motion = simulation.motion
    assert motion.contacts == HELD_FEET[case[0]]
    for foot in HELD_FEET[case[0]]:
        pose = track(foot, motion.q)
        drift = np.abs(pose - pose[0]).max()
        assert drift < 1e-6, f"{case}: {foot} drifts by {drift:.3g}"
    held_com = False
    for segment in motion.truth["segments"]:
        k0, k1 = frame_at(simulation, segment["t_start"]), frame_at(simulation, segment["t_end"])
        held = {r["name"]: r for r in segment["tasks"] if r["held"]}
        assert set(HELD_FEET[case[0]]) <= set(held)
        if "com" in held:
            held_com = True
            com = track("com", motion.q[k0 : k1 + 1])
            distance = np.linalg.norm(com - np.array(held["com"]["target"]), axis=1).max()
            assert distance < 1e-5, f"{case}: held CoM moves by {distance:.3g} m"
    assert held_com == (case[0] != "scale")


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-{s}" for n, s in CASES])
def test_joint_limits_respected(simulations, case) -> None:
    simulation = simulations[case]
    model = ROBOT.model
    q = simulation.motion.q[:, ROBOT.root_nq :]
    lower = model.lowerPositionLimit[ROBOT.root_nq :]
    upper = model.upperPositionLimit[ROBOT.root_nq :]
    assert np.all(q >= lower), f"{case}: below limits at {np.argwhere(q < lower)[:5]}"
    assert np.all(q <= upper), f"{case}: above limits at {np.argwhere(q > upper)[:5]}"
    assert not simulation.saturated.any()
    norms = np.linalg.norm(simulation.motion.q[:, 3:7], axis=1)
    assert np.abs(norms - 1).max() < 1e-9


# --------------------------------------------------------------------------- reach


@pytest.mark.parametrize("seed", REACH_SEEDS)
def test_reach_task_pairs_with_reach_no_task(simulations, seed) -> None:
    no_task = simulations[("reach-no-task", seed)].motion
    task = simulations[("reach-task", seed)].motion
    (segment_a,) = no_task.truth["segments"]
    (segment_b,) = task.truth["segments"]
    tasks_a = {r["name"]: r for r in segment_a["tasks"] if not r["held"]}
    tasks_b = {r["name"]: r for r in segment_b["tasks"] if not r["held"]}
    assert set(tasks_a) == {"right_hand"}, f"seed {seed}"
    assert set(tasks_b) == {"right_hand", "left_hand"}, f"seed {seed}"
    assert tasks_a["right_hand"]["target"] == tasks_b["right_hand"]["target"]
    assert tasks_a["right_hand"]["gain"] == tasks_b["right_hand"]["gain"]
    assert 2.0 <= tasks_a["right_hand"]["gain"] <= 4.0
    assert tasks_b["left_hand"]["priority"] > tasks_b["right_hand"]["priority"]
    offset = np.array(tasks_a["right_hand"]["target"]) - track("right_hand", no_task.q[:1])[0]
    assert np.all(np.abs(offset - [0.33, 0.0, 0.12]) <= 0.04 + 1e-12), f"seed {seed}: {offset}"

    left_a, left_b = track("left_hand", no_task.q), track("left_hand", task.q)
    np.testing.assert_allclose(
        tasks_b["left_hand"]["target"], left_a[-1], atol=1e-12, err_msg=f"seed {seed}"
    )
    distance = np.linalg.norm(left_a - left_b, axis=1).max()
    assert no_task.truth["left_hand_max_distance"] == pytest.approx(distance, rel=1e-9, abs=1e-12)
    assert task.truth["left_hand_max_distance"] == no_task.truth["left_hand_max_distance"]
    assert distance > 0
    # the reach drags the untasked left hand along (what makes the two motions look alike)
    moved = np.linalg.norm(left_a[-1] - left_a[0])
    assert moved > 0.02, f"seed {seed}: left hand moves only {moved:.3g} m"
    np.testing.assert_array_equal(no_task.q[0], task.q[0])


# --------------------------------------------------------------------------- scale


def test_scale_moves_every_task(simulations) -> None:
    motion = simulations[("scale", 0)].motion
    (segment,) = motion.truth["segments"]
    names = [r["name"] for r in segment["tasks"] if not r["held"]]
    assert names == ["com_xy", "feet_distance", "right_hand", "left_hand", "gaze"]
    assert [r["name"] for r in segment["tasks"] if r["held"]] == ["left_foot"]
    for name in names:
        start, end = track(name, motion.q[[0, -1]])
        moved = float(np.linalg.norm(end - start))
        threshold = 0.05 if name == "gaze" else 0.02
        assert moved > threshold, f"scale: {name} moves by only {moved:.3g}"
    right_foot = track("right_foot", motion.q[[0, -1]])
    assert np.linalg.norm(right_foot[1][:3] - right_foot[0][:3]) > 0.02


# --------------------------------------------------------------------------- boxing


def test_boxing_labels(simulations) -> None:
    simulation = simulations[("boxing", 0)]
    truth = simulation.motion.truth
    labels = [s["label"] for s in truth["segments"]]
    assert truth["labels"] == list(BOXING_LABELS)
    np.testing.assert_array_equal(np.array(truth["transitions"]), BOXING_TRANSITIONS)
    assert set(labels) <= set(BOXING_LABELS)
    assert len(labels) >= 6
    assert labels[0] == "guard"
    assert np.all(np.diag(BOXING_TRANSITIONS) == 0)
    np.testing.assert_allclose(BOXING_TRANSITIONS.sum(axis=1), 1.0, atol=1e-12)
    index = {label: i for i, label in enumerate(BOXING_LABELS)}
    for before, after in pairwise(labels):
        assert before != after, f"self-transition {before!r} in {labels}"
        assert BOXING_TRANSITIONS[index[before], index[after]] > 0
    assert 6.0 <= simulation.motion.duration <= 10.0 + DT
    durations = [s["t_end"] - s["t_start"] for s in truth["segments"]]
    assert all(0.6 - DT <= d <= 1.0 + DT for d in durations[:-1]), durations
    assert durations[-1] >= 0.3 - DT


def test_boxing_guard_targets(simulations) -> None:
    """The hand that does not punch keeps the guard (its position at the start)."""
    motion = simulations[("boxing", 0)].motion
    guard = {name: track(name, motion.q[:1])[0] for name in ("right_hand", "left_hand")}
    punching = {
        "guard": set(),
        "left_jab": {"left_hand"},
        "left_uppercut": {"left_hand"},
        "right_jab": {"right_hand"},
        "right_uppercut": {"right_hand"},
        "hook": {"right_hand"},
    }
    assert set(punching) == set(BOXING_LABELS)
    for segment in motion.truth["segments"]:
        tasks = {r["name"]: r for r in segment["tasks"] if not r["held"]}
        assert set(tasks) == {"right_hand", "left_hand"}
        for name, record in tasks.items():
            distance = np.linalg.norm(np.array(record["target"]) - guard[name])
            if name in punching[segment["label"]]:
                assert distance > 0.1, f"{segment['label']}: {name} target at the guard"
            else:
                assert distance < 1e-12, f"{segment['label']}: {name} leaves the guard"
            assert 5.0 <= record["gain"] <= 8.0


# --------------------------------------------------------------------------- determinism, noise


def test_same_seed_same_motion(simulations) -> None:
    again = generate("reach-no-task", 0)
    np.testing.assert_array_equal(again.motion.q, simulations[("reach-no-task", 0)].motion.q)
    assert again.motion.truth == simulations[("reach-no-task", 0)].motion.truth


def test_different_seeds_differ(simulations) -> None:
    for name in ("reach-no-task", "reach-task"):
        a = simulations[(name, 0)].motion.q
        for seed in REACH_SEEDS[1:]:
            b = simulations[(name, seed)].motion.q
            assert np.abs(a[-1] - b[-1]).max() > 1e-3, f"{name}: seeds 0 and {seed} alike"


def test_noise(simulations, noisy) -> None:
    clean = simulations[("scale", 0)].motion
    residual = noisy.motion.q - clean.q
    root = ROBOT.root_nq
    np.testing.assert_array_equal(residual[:, :root], 0.0)
    joints = residual[:, root:]
    assert joints.std() == pytest.approx(NOISE, rel=0.05)
    assert abs(joints.mean()) < 1e-4
    per_column = joints.std(axis=0)
    assert np.all((per_column > 0.8 * NOISE) & (per_column < 1.2 * NOISE)), per_column
    assert noisy.motion.truth["noise"] == NOISE
    assert "noise" not in clean.truth
    assert noisy.motion.truth["segments"] == clean.truth["segments"]
    np.testing.assert_array_equal(generate("scale", 0, noise=0.0).motion.q, clean.q)


def test_noise_is_seeded(noisy) -> None:
    np.testing.assert_array_equal(generate("scale", 0, noise=NOISE).motion.q, noisy.motion.q)


# --------------------------------------------------------------------------- errors


def test_unknown_scenario() -> None:
    with pytest.raises(UnknownScenarioError) as caught:
        generate("no-such-scenario")
    for name in SCENARIOS:
        assert name in str(caught.value)


def test_negative_noise() -> None:
    with pytest.raises(ScenarioError, match="noise"):
        generate("scale", 0, noise=-1e-3)


@pytest.mark.parametrize("noise", [float("nan"), float("inf")])
def test_non_finite_noise(noise: float) -> None:
    with pytest.raises(ScenarioError):
        generate("scale", 0, noise=noise)


def test_bad_settings() -> None:
    with pytest.raises(ScenarioError):
        generate("reach-no-task", 0, duration=0.0)
    with pytest.raises(ScenarioError):
        generate("reach-no-task", 0, duration=-1.0)
    with pytest.raises(ScenarioError, match="talos"):
        generate("reach-no-task", 0, robot="romeo")
