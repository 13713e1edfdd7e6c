"""The strict-priority stack-of-tasks controller: pseudo-inverse, convergence, priority, limits."""

from __future__ import annotations

import numpy as np
import pytest

from sotseq.errors import ControllerError
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import load_robot
from sotseq.simulation.controller import (
    LIMIT_MARGIN,
    SINGULAR_THRESHOLD,
    Simulation,
    StackEntry,
    StackOfTasksController,
    StackPhase,
    pseudo_inverse,
    stack_velocity,
)
from sotseq.tasks import KinematicState, build_task

DT = 0.005
GAIN = 3.0
CONTACT_GAIN = 50.0
REACH_OFFSET = np.array([0.33, 0.0, 0.12])
ROBOT = load_robot("talos")
LIBRARY = load_candidates(ROBOT)


# --------------------------------------------------------------------------- helpers


def held_entries() -> tuple[StackEntry, ...]:
    return tuple(
        StackEntry(LIBRARY[name], CONTACT_GAIN, held=True)
        for name in ("left_foot", "right_foot", "com")
    )


def features(name: str, simulation: Simulation) -> np.ndarray:
    state = KinematicState(ROBOT)
    task = LIBRARY[name]
    return np.array([task.feature(state.update(q)) for q in simulation.motion.q])


def right_hand_start() -> np.ndarray:
    return LIBRARY["right_hand"].feature(KinematicState(ROBOT))


def joint_limits() -> tuple[np.ndarray, np.ndarray]:
    model = ROBOT.model
    return (
        np.array(model.lowerPositionLimit[ROBOT.root_nq :]),
        np.array(model.upperPositionLimit[ROBOT.root_nq :]),
    )


# --------------------------------------------------------------------------- pseudo-inverse


@pytest.mark.parametrize("shape", [(3, 38), (6, 6), (38, 5), (1, 7)])
@pytest.mark.parametrize("seed", range(5))
def test_pseudo_inverse_full_rank(shape: tuple[int, int], seed: int) -> None:
    matrix = np.random.default_rng(seed).standard_normal(shape)
    assert np.linalg.svd(matrix, compute_uv=False).min() > 10 * SINGULAR_THRESHOLD
    np.testing.assert_allclose(
        pseudo_inverse(matrix), np.linalg.pinv(matrix), atol=1e-10, err_msg=f"seed {seed}"
    )


@pytest.mark.parametrize("seed", range(5))
def test_pseudo_inverse_rank_deficient(seed: int) -> None:
    rng = np.random.default_rng(seed)
    matrix = rng.standard_normal((7, 3)) @ rng.standard_normal((3, 12))  # rank 3
    smax = np.linalg.svd(matrix, compute_uv=False).max()
    inverse = pseudo_inverse(matrix)
    np.testing.assert_allclose(
        inverse, np.linalg.pinv(matrix, rcond=1e-8), atol=1e-10, err_msg=f"seed {seed}"
    )
    np.testing.assert_allclose(inverse, np.linalg.pinv(matrix, rcond=SINGULAR_THRESHOLD / smax))
    # Moore–Penrose conditions
    np.testing.assert_allclose(matrix @ inverse @ matrix, matrix, atol=1e-10)
    np.testing.assert_allclose(inverse @ matrix @ inverse, inverse, atol=1e-10)
    assert np.linalg.matrix_rank(inverse) == 3


def test_pseudo_inverse_truncates_small_singular_values() -> None:
    rng = np.random.default_rng(0)
    u, _ = np.linalg.qr(rng.standard_normal((4, 3)))
    v, _ = np.linalg.qr(rng.standard_normal((9, 3)))
    singular = np.array([2.0, 0.5, 5e-5])  # the last below SINGULAR_THRESHOLD = 1e-4
    matrix = u @ np.diag(singular) @ v.T
    expected = v @ np.diag([0.5, 2.0, 0.0]) @ u.T
    np.testing.assert_allclose(pseudo_inverse(matrix), expected, atol=1e-9)
    # np.linalg.pinv keeps it (1/5e-5 = 2e4): the truncation is what differs
    assert np.abs(np.linalg.pinv(matrix) - expected).max() > 1e3
    untruncated = v @ np.diag(1.0 / singular) @ u.T
    np.testing.assert_allclose(pseudo_inverse(matrix, threshold=1e-6), untruncated, rtol=1e-6)
    np.testing.assert_allclose(pseudo_inverse(matrix, threshold=1.0), v[:, :1] @ u[:, :1].T / 2)
    np.testing.assert_array_equal(pseudo_inverse(np.zeros((3, 5))), np.zeros((5, 3)))


def test_stack_velocity_single_task_is_pseudo_inverse_solution() -> None:
    state = KinematicState(ROBOT)
    task = LIBRARY["right_hand"]
    target = right_hand_start() + REACH_OFFSET
    qdot = stack_velocity(state, [task], [target], np.array([GAIN]))
    jacobian = task.jacobian(state, target)
    np.testing.assert_allclose(jacobian @ qdot, -GAIN * task.error(state, target), atol=1e-10)
    np.testing.assert_allclose(qdot, np.linalg.pinv(jacobian) @ (GAIN * REACH_OFFSET), atol=1e-10)


# --------------------------------------------------------------------------- convergence


@pytest.fixture(scope="module")
def reach() -> tuple[Simulation, np.ndarray]:
    target = right_hand_start() + REACH_OFFSET
    phases = [StackPhase(0.0, (*held_entries(), StackEntry(LIBRARY["right_hand"], GAIN, target)))]
    simulation = StackOfTasksController(ROBOT).simulate(
        phases, 3.0, DT, contacts=("left_foot", "right_foot")
    )
    return simulation, target


def test_reach_converges(reach: tuple[Simulation, np.ndarray]) -> None:
    simulation, target = reach
    assert simulation.motion.n_frames == 601
    assert not simulation.saturated.any()
    hand = features("right_hand", simulation)
    np.testing.assert_allclose(hand[0], right_hand_start(), atol=1e-12)
    error = np.linalg.norm(hand[-1] - target)
    assert error < 1e-3, f"right hand {error * 1e3:.3f} mm from target after 3 s"
    np.testing.assert_allclose(simulation.targets[0][-1], target)


def test_reach_error_is_exponential(reach: tuple[Simulation, np.ndarray]) -> None:
    simulation, target = reach
    error = features("right_hand", simulation) - target
    times = simulation.motion.times
    e0 = error[0]
    for t in (0.1, 0.3, 0.6, 1.0, 1.5):
        k = round(t / DT)
        predicted = e0 * np.exp(-GAIN * times[k])
        deviation = np.linalg.norm(error[k] - predicted) / np.linalg.norm(predicted)
        assert deviation < 0.02, f"t = {t} s: |e - e0 exp(-λt)| / |e0 exp(-λt)| = {deviation:.3g}"
    # the direction of the error never changes (a straight line to the target)
    cosines = error[:400] @ e0 / (np.linalg.norm(error[:400], axis=1) * np.linalg.norm(e0))
    assert cosines.min() > 0.999


def test_reach_keeps_contacts_and_com(reach: tuple[Simulation, np.ndarray]) -> None:
    simulation, _ = reach
    for foot in ("left_foot", "right_foot"):
        pose = features(foot, simulation)
        drift = np.abs(pose - pose[0]).max()
        assert drift < 1e-6, f"{foot} drifts by {drift:.3g}"
    com = features("com", simulation)
    assert np.linalg.norm(com - com[0], axis=1).max() < 1e-5
    quaternion = simulation.motion.q[:, 3:7]
    assert np.abs(np.linalg.norm(quaternion, axis=1) - 1.0).max() < 1e-9
    # the root did move (the robot bends), so the checks above are not vacuous
    assert np.linalg.norm(simulation.motion.q[-1, :3] - simulation.motion.q[0, :3]) > 1e-3
    left_hand = features("left_hand", simulation)
    assert np.linalg.norm(left_hand[-1] - left_hand[0]) > 0.02


def test_reach_truth(reach: tuple[Simulation, np.ndarray]) -> None:
    simulation, target = reach
    truth = simulation.motion.truth
    assert truth is not None and len(truth["segments"]) == 1
    segment = truth["segments"][0]
    assert (segment["t_start"], segment["t_end"]) == (0.0, 3.0)
    names = [t["name"] for t in segment["tasks"]]
    assert names == ["left_foot", "right_foot", "com", "right_hand"]
    assert [t["priority"] for t in segment["tasks"]] == [0, 1, 2, 3]
    assert [t["held"] for t in segment["tasks"]] == [True, True, True, False]
    np.testing.assert_allclose(segment["tasks"][3]["target"], target)
    assert segment["tasks"][3]["gain"] == GAIN
    start = KinematicState(ROBOT)
    np.testing.assert_allclose(segment["tasks"][0]["target"], LIBRARY["left_foot"].feature(start))


def test_held_target_resolved_at_phase_start() -> None:
    """A held entry (target None) of a later phase holds the feature it has when it starts."""
    target = right_hand_start() + np.array([0.15, 0.0, 0.1])
    reach_entry = StackEntry(LIBRARY["right_hand"], 5.0, target)
    hold_hand = StackEntry(LIBRARY["right_hand"], CONTACT_GAIN, held=True)
    phases = [
        StackPhase(0.0, (*held_entries(), reach_entry), "reach"),
        StackPhase(0.5, (*held_entries(), hold_hand), "hold"),
    ]
    simulation = StackOfTasksController(ROBOT).simulate(phases, 1.0, DT)
    hand = features("right_hand", simulation)
    k = round(0.5 / DT)
    np.testing.assert_allclose(simulation.targets[1][-1], hand[k], atol=1e-12)
    assert np.linalg.norm(hand[-1] - hand[k]) < 1e-5
    assert np.linalg.norm(hand[k] - hand[0]) > 0.1
    segments = simulation.motion.truth["segments"]
    assert [(s["t_start"], s["t_end"], s["label"]) for s in segments] == [
        (0.0, 0.5, "reach"),
        (0.5, 1.0, "hold"),
    ]


# --------------------------------------------------------------------------- priority


def _priority_run(first: np.ndarray, second: np.ndarray) -> Simulation:
    spec = {"name": "right_hand_b", "kind": "frame_position", "frame": "gripper_right_base_link"}
    other = build_task(ROBOT, spec)
    entries = (
        *held_entries(),
        StackEntry(LIBRARY["right_hand"], GAIN, first),
        StackEntry(other, GAIN, second),
    )
    return StackOfTasksController(ROBOT).simulate([StackPhase(0.0, entries)], 3.0, DT)


def test_higher_priority_task_unaffected_by_conflicting_lower_one() -> None:
    start = right_hand_start()
    target_a = start + REACH_OFFSET
    target_b = start + np.array([0.1, 0.2, -0.15])
    simulation = _priority_run(target_a, target_b)
    hand = features("right_hand", simulation)
    error = np.linalg.norm(hand[-1] - target_a)
    assert error < 1e-3, f"top-priority hand {error * 1e3:.3f} mm from A"
    # not even transiently disturbed: it follows the same exponential as alone
    e0 = hand[0] - target_a
    k = round(0.5 / DT)
    predicted = e0 * np.exp(-GAIN * 0.5)
    deviation = np.linalg.norm(hand[k] - target_a - predicted) / np.linalg.norm(predicted)
    assert deviation < 0.02, f"top-priority error deviates {deviation:.3g} from the exponential"
    # the priority order matters: swapped, the hand goes to B
    swapped = features("right_hand", _priority_run(target_b, target_a))
    assert np.linalg.norm(swapped[-1] - target_b) < 1e-3


def test_lower_priority_task_uses_remaining_freedom() -> None:
    """A compatible lower task (left hand) is achieved together with the higher one."""
    state = KinematicState(ROBOT)
    target_r = right_hand_start() + np.array([0.15, 0.0, 0.1])
    target_l = LIBRARY["left_hand"].feature(state) + np.array([0.1, 0.05, 0.1])
    entries = (
        *held_entries(),
        StackEntry(LIBRARY["right_hand"], GAIN, target_r),
        StackEntry(LIBRARY["left_hand"], GAIN, target_l),
    )
    simulation = StackOfTasksController(ROBOT).simulate([StackPhase(0.0, entries)], 3.0, DT)
    assert np.linalg.norm(features("right_hand", simulation)[-1] - target_r) < 1e-3
    assert np.linalg.norm(features("left_hand", simulation)[-1] - target_l) < 1e-3


# --------------------------------------------------------------------------- joint limits


def test_joint_limit_saturation() -> None:
    joint = "arm_right_4_joint"  # elbow, range [-2.356, 0]
    elbow = build_task(ROBOT, {"name": "elbow", "kind": "posture", "joints": [joint]})
    entries = (*held_entries(), StackEntry(elbow, GAIN, np.array([0.5])))  # beyond the limit
    simulation = StackOfTasksController(ROBOT).simulate([StackPhase(0.0, entries)], 2.0, DT)
    lower, upper = joint_limits()
    q = simulation.motion.q[:, ROBOT.root_nq :]
    below = np.argwhere(q < lower)
    above = np.argwhere(q > upper)
    assert below.size == 0 and above.size == 0, f"limits crossed at (frame, joint) {below} {above}"
    assert simulation.saturated.any()
    assert not simulation.saturated[0]
    index = ROBOT.joint_names.index(joint)
    final = q[-1, index]
    assert upper[index] - 0.01 < final <= upper[index] - LIMIT_MARGIN + 1e-9, final
    # before the limit is met the joint follows the exponential, then saturation keeps it
    first = int(np.argmax(simulation.saturated))
    assert first > 10
    assert simulation.saturated[first:].all()
    # the contacts still hold while the limit is active
    pose = features("left_foot", simulation)
    assert np.abs(pose - pose[0]).max() < 1e-6


def test_no_saturation_flags_without_limits(reach: tuple[Simulation, np.ndarray]) -> None:
    simulation, _ = reach
    assert simulation.saturated.shape == (simulation.motion.n_frames,)
    assert simulation.saturated.dtype == bool
    lower, upper = joint_limits()
    q = simulation.motion.q[:, ROBOT.root_nq :]
    assert np.all(q >= lower) and np.all(q <= upper)


# --------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("gain", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_gain(gain: float) -> None:
    with pytest.raises(ControllerError, match="gain"):
        StackEntry(LIBRARY["right_hand"], gain, np.zeros(3))


@pytest.mark.parametrize("target", [np.zeros(2), np.zeros(4), np.zeros((3, 1)), np.zeros(0)])
def test_bad_target_shape(target: np.ndarray) -> None:
    with pytest.raises(ControllerError, match="3 values"):
        StackEntry(LIBRARY["right_hand"], GAIN, target)


def test_gaze_with_point_target_accepted() -> None:
    entry = StackEntry(LIBRARY["gaze"], GAIN, np.array([2.0, 0.0, 1.0]))
    assert entry.target.shape == (3,)


def test_held_gaze_is_rejected_or_keeps_the_gaze_still() -> None:
    gaze = LIBRARY["gaze"]
    try:
        entry = StackEntry(gaze, CONTACT_GAIN, held=True)
    except ControllerError:
        return  # rejecting it, as for any kind whose target is not its feature, is fine too
    simulation = StackOfTasksController(ROBOT).simulate(
        [StackPhase(0.0, (*held_entries(), entry))], 0.5, DT
    )
    direction = features("gaze", simulation)
    change = np.linalg.norm(direction - direction[0], axis=1).max()
    assert change < 1e-4, f"held gaze direction changes by {change:.3g}"


def test_non_finite_target_rejected() -> None:
    with pytest.raises(ControllerError):
        entry = StackEntry(LIBRARY["right_hand"], GAIN, np.array([np.nan, 0.0, 1.0]))
        StackOfTasksController(ROBOT).simulate([StackPhase(0.0, (entry,))], 0.05, DT)


def test_bad_phases() -> None:
    controller = StackOfTasksController(ROBOT)
    entries = held_entries()
    with pytest.raises(ControllerError):
        controller.simulate([], 1.0, DT)
    with pytest.raises(ControllerError, match="begin at 0"):
        controller.simulate([StackPhase(0.1, entries)], 1.0, DT)
    with pytest.raises(ControllerError):
        controller.simulate([StackPhase(0.0, entries), StackPhase(0.0, entries)], 1.0, DT)
    with pytest.raises(ControllerError):
        unordered = [StackPhase(0.0, entries), StackPhase(0.5, entries), StackPhase(0.3, entries)]
        controller.simulate(unordered, 1.0, DT)
    with pytest.raises(ControllerError):
        controller.simulate([StackPhase(0.0, entries)], 1.0, 0.0)
    with pytest.raises(ControllerError):
        controller.simulate([StackPhase(0.0, entries)], -1.0, DT)
    with pytest.raises(ControllerError):
        StackOfTasksController(ROBOT, substeps=0)


def test_phase_after_the_end_is_dropped() -> None:
    entries = held_entries()
    simulation = StackOfTasksController(ROBOT).simulate(
        [StackPhase(0.0, entries, "a"), StackPhase(0.5, entries, "b")], 0.2, DT
    )
    segments = simulation.motion.truth["segments"]
    assert [(s["t_start"], s["t_end"], s["label"]) for s in segments] == [(0.0, 0.2, "a")]


def test_phase_starting_in_last_sample_interval() -> None:
    entries = held_entries()
    simulation = StackOfTasksController(ROBOT).simulate(
        [StackPhase(0.0, entries, "a"), StackPhase(0.2, entries, "b")], 0.2, DT
    )
    labels = [s["label"] for s in simulation.motion.truth["segments"]]
    assert labels[0] == "a"
