"""Other controllers (second-order stack, weighted IK, minimum jerk) and their scenarios.

Every numeric check is against an independent reference: closed-form error dynamics, pinocchio's
classical accelerations or a second difference of the error along the flow for J̇q̇, a KKT
system solved by numpy for the weighted IK, the quintic written out here for minimum jerk.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from sotseq.errors import ControllerError
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import load_robot
from sotseq.simulation.controller import StackEntry, stack_velocity
from sotseq.simulation.generators import (
    AccelerationStackController,
    GeneratedSimulation,
    MinimumJerkController,
    MinimumJerkEntry,
    Phase,
    SecondOrderEntry,
    WeightedEntry,
    WeightedIKController,
    jacobian_drifts,
    posture_regulariser,
    solve_strict_priority,
)
from sotseq.simulation.scenarios import SCENARIOS, generate
from sotseq.tasks import KinematicState, PostureTask

DT = 0.005
ROBOT = load_robot("talos")
LIBRARY = load_candidates(ROBOT)
FEET = ("left_foot", "right_foot")
REACH = np.array([0.25, 0.0, 0.05])  # [m] from the right hand at the reference posture
NOISE = 1e-3
NEW_SCENARIOS = ("pd-reach", "qp-right-hand", "qp-both-hands", "qp-hands-gaze-com", "minjerk-reach")


def track(name: str, q: np.ndarray) -> np.ndarray:
    """The feature of candidate ``name`` at every frame of ``q`` ``(T, nq)``."""
    state = KinematicState(ROBOT)
    task = LIBRARY[name]
    return np.array([task.feature(state.update(row)) for row in q])


def max_drift(name: str, q: np.ndarray) -> float:
    pose = track(name, q)
    return float(np.abs(pose - pose[0]).max())


def reach_target() -> np.ndarray:
    return LIBRARY["right_hand"].feature(KinematicState(ROBOT)) + REACH


def perturbed_posture(seed: int, scale: float = 0.3) -> np.ndarray:
    """The reference posture with the arms offset (within limits), as the qp scenarios start."""
    q = ROBOT.reference_posture.copy()
    rng = np.random.default_rng(seed)
    model = ROBOT.model
    for side in ("left", "right"):
        for i in (1, 2, 3, 4):
            k = model.joints[model.getJointId(f"arm_{side}_{i}_joint")].idx_q
            low, high = model.lowerPositionLimit[k] + 0.05, model.upperPositionLimit[k] - 0.05
            q[k] = np.clip(q[k] + rng.uniform(-scale, scale), low, high)
    return q


# --------------------------------------------------------------------------- shared pieces


@pytest.mark.parametrize("seed", range(3))
def test_strict_priority_recursion_is_stack_velocity(seed: int) -> None:
    q = perturbed_posture(seed)
    state = KinematicState(ROBOT).update(q)
    tasks = [LIBRARY[n] for n in ("left_foot", "com", "right_hand", "gaze")]
    rng = np.random.default_rng(seed)
    targets = [t.feature(state) for t in tasks[:3]] + [np.array([2.0, 0.3, 1.0])]
    targets[2] = targets[2] + rng.uniform(-0.1, 0.1, 3)
    gains = rng.uniform(1.0, 5.0, len(tasks))
    jacobians = [t.jacobian(state, s) for t, s in zip(tasks, targets, strict=True)]
    references = [-g * t.error(state, s) for t, s, g in zip(tasks, targets, gains, strict=True)]
    ours = solve_strict_priority(jacobians, references, np.eye(ROBOT.nv), np.zeros(ROBOT.nv))
    expected = stack_velocity(state, tasks, targets, gains)
    np.testing.assert_allclose(ours, expected, atol=1e-12, err_msg=f"seed {seed}")


@pytest.mark.parametrize("seed", range(3))
def test_drift_matches_pinocchio_and_second_difference(seed: int) -> None:
    """J̇q̇ = d²e/dt² along q(t) = q ⊕ t q̇ (constant q̇), which involves no Jacobian at all."""
    rng = np.random.default_rng(seed)
    model = ROBOT.model
    q = perturbed_posture(seed)
    velocity = rng.normal(0.0, 0.5, ROBOT.nv)
    state = KinematicState(ROBOT).update(q)
    names = ("right_hand", "com", "left_foot", "gaze", "feet_distance", "torso")
    tasks = [LIBRARY[n] for n in names]
    targets = [
        np.array([2.0, 0.2, 1.0]) if t.kind == "gaze" else t.feature(state) + 0.05 for t in tasks
    ]
    drifts = jacobian_drifts(tasks, targets, state, velocity)
    h = 1e-4
    around = [
        KinematicState(ROBOT).update(pin.integrate(model, q, s * h * velocity)) for s in (-1, 1)
    ]
    for task, target, drift in zip(tasks, targets, drifts, strict=True):
        before, after = (task.error(x, target) for x in around)
        second = (after - 2.0 * task.error(state, target) + before) / h**2
        scale = max(float(np.linalg.norm(second)), 1e-3)
        deviation = float(np.linalg.norm(drift - second)) / scale
        assert deviation < 1e-4, f"seed {seed}, {task.name}: relative deviation {deviation:.3g}"
    # frames and the CoM also against pinocchio's classical accelerations (q̈ = 0)
    data = model.createData()
    pin.forwardKinematics(model, data, q, velocity, np.zeros(ROBOT.nv))
    pin.updateFramePlacements(model, data)
    frame = ROBOT.frame_id(LIBRARY["right_hand"].frame)
    hand = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
    np.testing.assert_allclose(drifts[0], hand, rtol=1e-4, atol=1e-6)
    pin.centerOfMass(model, data, q, velocity, np.zeros(ROBOT.nv))
    np.testing.assert_allclose(drifts[1], data.acom[0], rtol=1e-4, atol=1e-6)
    assert all(not d.any() for d in jacobian_drifts(tasks, targets, state, np.zeros(ROBOT.nv)))


# --------------------------------------------------------------------------- second order


def second_order_error(e0: np.ndarray, kp: float, kd: float, t: np.ndarray) -> np.ndarray:
    """e(t) of ë + k_d ė + k_p e = 0 from e(0) = e0 at rest: ``(T, dim)``."""
    omega = np.sqrt(kp)
    zeta = kd / (2 * omega)
    if np.isclose(zeta, 1.0):
        shape = (1 + omega * t) * np.exp(-omega * t)
    else:  # under-damped
        omega_d = omega * np.sqrt(1 - zeta**2)
        shape = np.exp(-zeta * omega * t) * (
            np.cos(omega_d * t) + zeta * omega / omega_d * np.sin(omega_d * t)
        )
    return shape[:, None] * e0


@pytest.mark.parametrize(("kp", "kd"), [(25.0, 10.0), (36.0, 6.0)], ids=["critical", "zeta-0.5"])
def test_second_order_follows_closed_form(kp: float, kd: float) -> None:
    target = reach_target()
    held = tuple(SecondOrderEntry.critically_damped(LIBRARY[n], 20.0, held=True) for n in FEET)
    phases = [Phase(0.0, (*held, SecondOrderEntry(LIBRARY["right_hand"], kp, kd, target)))]
    simulation = AccelerationStackController(ROBOT).simulate(phases, 1.5, DT, contacts=FEET)
    assert not simulation.saturated.any()
    error = track("right_hand", simulation.motion.q) - target
    expected = second_order_error(error[0], kp, kd, simulation.motion.times)
    deviation = np.linalg.norm(error - expected, axis=1).max() / np.linalg.norm(error[0])
    assert deviation < 0.02, f"|e − e_closed| / |e0| = {deviation:.3g}"
    # the under-damped one overshoots: the error changes sign along e0
    along = error @ error[0]
    assert (along.min() < 0) == (kd < 2 * np.sqrt(kp))
    for foot in FEET:
        drift = max_drift(foot, simulation.motion.q)
        assert drift < 1e-5, f"{foot} drifts by {drift:.3g}"
    record = simulation.motion.truth["segments"][0]["tasks"][-1]
    assert record["model"] == "second-order" and record["name"] == "right_hand"
    assert (record["kp"], record["kd"]) == (kp, kd)
    assert record["gain"] == pytest.approx(np.sqrt(kp))
    assert record["damping_ratio"] == pytest.approx(kd / (2 * np.sqrt(kp)))
    assert record["target"] == pytest.approx(list(target))


def test_second_order_saturates_at_joint_limit() -> None:
    elbow = PostureTask(ROBOT, "elbow", ["arm_right_4_joint"])  # upper limit 0 rad
    k = elbow.idx_q[0]
    upper = ROBOT.model.upperPositionLimit[k]
    phases = [Phase(0.0, (SecondOrderEntry.critically_damped(elbow, 6.0, np.array([0.5])),))]
    simulation = AccelerationStackController(ROBOT).simulate(phases, 1.0, DT)
    assert simulation.saturated.any()
    assert simulation.motion.q[:, k].max() <= upper
    assert simulation.motion.q[-1, k] > upper - 0.01  # it got there and stayed


def test_second_order_rejects_bad_entries() -> None:
    with pytest.raises(ControllerError, match="kp"):
        SecondOrderEntry(LIBRARY["right_hand"], 0.0, 1.0)
    with pytest.raises(ControllerError, match="target"):
        SecondOrderEntry(LIBRARY["gaze"], 1.0, 1.0)  # a gaze cannot hold its feature
    with pytest.raises(ControllerError, match="takes SecondOrderEntry"):
        AccelerationStackController(ROBOT).simulate(
            [Phase(0.0, (StackEntry(LIBRARY["com"], 1.0),))], 0.1, DT
        )


# --------------------------------------------------------------------------- weighted IK


def test_weighted_single_task_is_exponential() -> None:
    target, gain = reach_target(), 3.0
    held = tuple(WeightedEntry(LIBRARY[n], 50.0, held=True) for n in FEET)
    entries = (
        *held,
        WeightedEntry(LIBRARY["right_hand"], gain, 1.0, target),
        posture_regulariser(LIBRARY["posture"], gain=1.0, weight=1e-9),
    )
    simulation = WeightedIKController(ROBOT).simulate([Phase(0.0, entries)], 1.5, DT)
    assert not (simulation.saturated.any() or simulation.velocity_saturated.any())
    error = track("right_hand", simulation.motion.q) - target
    expected = error[0] * np.exp(-gain * simulation.motion.times)[:, None]
    deviation = np.linalg.norm(error - expected, axis=1).max() / np.linalg.norm(error[0])
    assert deviation < 0.02, f"|e − e0 exp(−λt)| / |e0| = {deviation:.3g}"
    for foot in FEET:
        drift = max_drift(foot, simulation.motion.q)
        assert drift < 1e-5, f"{foot} drifts by {drift:.3g}"


def test_weighted_velocity_is_the_constrained_least_squares() -> None:
    """Against the KKT system of min ‖A q̇ − b‖² + δ‖q̇‖² s.t. J_c q̇ = r_c, solved by lstsq."""
    q = perturbed_posture(7, scale=0.1)
    state = KinematicState(ROBOT).update(q)
    damping = 1e-4  # large enough to matter in the comparison
    rng = np.random.default_rng(7)
    specs = [
        ("right_hand", 3.0, 2.0, np.array([0.05, -0.02, 0.03])),
        ("com", 2.0, 5.0, np.array([0.01, 0.0, 0.0])),
        ("torso", 4.0, 1.5, np.array([0.02, 0.0, 0.05])),
    ]
    entries = [WeightedEntry(LIBRARY[n], 50.0, held=True) for n in FEET]
    entries += [
        WeightedEntry(LIBRARY[n], g, w, LIBRARY[n].feature(state) + d) for n, g, w, d in specs
    ]
    entries.append(WeightedEntry(LIBRARY["gaze"], 2.5, 3.0, np.array([2.0, 0.2, 1.0])))
    entries.append(posture_regulariser(LIBRARY["posture"], gain=1.5, weight=1e-2))
    feet_targets = [LIBRARY[n].feature(state) + rng.uniform(-1e-3, 1e-3, 6) for n in FEET]
    targets = feet_targets + [e.target for e in entries[2:]]
    controller = WeightedIKController(ROBOT, damping=damping)
    qdot, limited, fast = controller.velocity(state, tuple(entries), targets, step=1e-6)
    assert not (limited or fast)

    rows = [(e, s) for e, s in zip(entries, targets, strict=True)]
    a = np.vstack([np.sqrt(e.weight) * e.task.jacobian(state, s) for e, s in rows if not e.held])
    b = np.concatenate(
        [-np.sqrt(e.weight) * e.gain * e.task.error(state, s) for e, s in rows if not e.held]
    )
    jc = np.vstack([e.task.jacobian(state, s) for e, s in rows if e.held])
    rc = np.concatenate([-e.gain * e.task.error(state, s) for e, s in rows if e.held])
    moving = controller.limits.controlled > 0  # the grippers are locked
    a, jc = a[:, moving], jc[:, moving]
    n, m = int(moving.sum()), len(rc)
    kkt = np.block([[a.T @ a + damping * np.eye(n), jc.T], [jc, np.zeros((m, m))]])
    solution = np.linalg.lstsq(kkt, np.concatenate([a.T @ b, rc]), rcond=None)[0]
    np.testing.assert_allclose(qdot[moving], solution[:n], atol=1e-9)
    np.testing.assert_array_equal(qdot[~moving], 0.0)
    np.testing.assert_allclose(jc @ qdot[moving], rc, atol=1e-10)


def test_posture_regulariser_pulls_toward_reference() -> None:
    """With the hand held still, the posture weight alone decides whether the arms move."""
    q0 = perturbed_posture(3)
    hand = LIBRARY["right_hand"].feature(KinematicState(ROBOT).update(q0))
    held = tuple(WeightedEntry(LIBRARY[n], 50.0, held=True) for n in FEET)
    reference = ROBOT.reference_posture[ROBOT.root_nq :]
    distances = {}
    for weight in (1e-2, 1e-9):
        entries = (
            *held,
            WeightedEntry(LIBRARY["right_hand"], 3.0, 1.0, hand),
            posture_regulariser(LIBRARY["posture"], gain=2.0, weight=weight),
        )
        simulation = WeightedIKController(ROBOT).simulate([Phase(0.0, entries)], 1.0, DT, q0=q0)
        distances[weight] = np.linalg.norm(
            simulation.motion.q[:, ROBOT.root_nq :] - reference, axis=1
        )
        record = simulation.motion.truth["segments"][0]["tasks"][-1]
        assert record == {
            "name": "posture",
            "kind": "posture",
            "frame": None,
            "target": list(reference),
            "gain": 2.0,
            "priority": 3,
            "held": False,
            "model": "weighted",
            "weight": weight,
        }
    pulled, free = distances[1e-2], distances[1e-9]
    assert np.all(np.diff(pulled) <= 1e-12), "the distance to q_ref must decrease"
    assert pulled[-1] < 0.6 * pulled[0], f"{pulled[0]:.3f} → {pulled[-1]:.3f} rad"
    assert abs(free[-1] - free[0]) < 0.01 * free[0], "a negligible weight must not move the arms"


def test_weighted_saturates_velocity_limits() -> None:
    """A posture far away at a high gain: joints run at their velocity limit, not beyond."""
    q0 = perturbed_posture(5, scale=0.5)
    entries = (posture_regulariser(LIBRARY["posture"], gain=40.0, weight=1.0),)
    controller = WeightedIKController(ROBOT)
    simulation = controller.simulate([Phase(0.0, entries)], 0.2, DT, q0=q0)
    assert simulation.velocity_saturated[1:5].all()
    joints = ROBOT.root_nq + np.arange(ROBOT.nv - ROBOT.root_nv)
    speed = np.abs(np.diff(simulation.motion.q[:, joints], axis=0)) / DT
    limit = controller.limits.velocity[ROBOT.root_nv :]
    assert np.all(speed <= limit * (1 + 1e-9))
    assert np.isclose(speed[0], limit, rtol=1e-6).sum() >= 2


# --------------------------------------------------------------------------- minimum jerk


def test_minimum_jerk_tracks_the_quintic() -> None:
    start = LIBRARY["right_hand"].feature(KinematicState(ROBOT))
    target, t0, length = reach_target(), 0.3, 1.2
    held = tuple(StackEntry(LIBRARY[n], 50.0, held=True) for n in (*FEET, "com"))
    entry = MinimumJerkEntry(LIBRARY["right_hand"], target, t0=t0, duration=length)
    simulation = MinimumJerkController(ROBOT).simulate(
        [Phase(0.0, (*held, entry), "reach")], 2.0, DT, contacts=FEET
    )
    assert not simulation.saturated.any()
    times = simulation.motion.times
    tau = np.clip((times - t0) / length, 0.0, 1.0)
    reference = start + np.outer(10 * tau**3 - 15 * tau**4 + 6 * tau**5, target - start)
    hand = track("right_hand", simulation.motion.q)
    deviation = np.linalg.norm(hand - reference, axis=1).max()
    assert deviation < 1e-3, f"hand {deviation * 1e3:.3f} mm from the reference"
    speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) / DT
    peak = 15 / 8 * np.linalg.norm(target - start) / length  # u'(1/2) = 15/8
    assert speed.max() == pytest.approx(peak, rel=0.01)
    begin, end = round(t0 / DT), round((t0 + length) / DT)
    assert speed[: begin - 1].max() < 1e-3 * peak, "the hand must rest before t0"
    assert speed[end + 1 :].max() < 1e-3 * peak, "the hand must rest after t0 + D"
    assert speed[begin] < 1e-2 * peak and speed[end - 1] < 1e-2 * peak  # smooth start and stop
    for foot in FEET:
        assert max_drift(foot, simulation.motion.q) < 1e-5
    record = simulation.motion.truth["segments"][0]["tasks"][-1]
    assert record["model"] == "minimum-jerk" and record["gain"] == 0.0
    assert (record["t0"], record["duration"], record["tracking_gain"]) == (t0, length, 20.0)
    np.testing.assert_allclose(record["start"], start)
    np.testing.assert_allclose(record["target"], target)
    assert simulation.motion.truth["segments"][0]["tasks"][0]["model"] == "first-order"


def test_minimum_jerk_rejects_a_gaze() -> None:
    with pytest.raises(ControllerError, match="minimum-jerk"):
        MinimumJerkEntry(LIBRARY["gaze"], np.array([2.0, 0.0, 1.0]), t0=0.0, duration=1.0)
    with pytest.raises(ControllerError, match="duration"):
        MinimumJerkEntry(LIBRARY["right_hand"], reach_target(), t0=0.0, duration=0.0)


# --------------------------------------------------------------------------- scenarios


@pytest.fixture(scope="module")
def generated() -> dict[str, tuple[GeneratedSimulation, GeneratedSimulation]]:
    """Per new scenario, seed 0: (noiseless, noisy σ = NOISE)."""
    runs = {}
    for name in NEW_SCENARIOS:
        clean, noisy = generate(name, 0), generate(name, 0, noise=NOISE)
        assert isinstance(clean, GeneratedSimulation) and isinstance(noisy, GeneratedSimulation)
        runs[name] = (clean, noisy)
    return runs


EXPECTED_TASKS = {
    "pd-reach": ["right_hand", "left_hand", "posture"],  # posture: the null-space damping
    "qp-right-hand": ["right_hand", "posture"],
    "qp-both-hands": ["right_hand", "left_hand", "posture"],
    "qp-hands-gaze-com": ["right_hand", "left_hand", "gaze", "com_xy", "posture"],
    "minjerk-reach": ["right_hand"],
}
CONTRACT = {"name", "kind", "frame", "target", "gain", "priority", "held", "model"}


def test_new_scenarios_are_registered() -> None:
    assert set(NEW_SCENARIOS) <= set(SCENARIOS)
    assert set(EXPECTED_TASKS) == set(NEW_SCENARIOS)


@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_scenario_truth(generated, name: str) -> None:
    clean, _ = generated[name]
    motion = clean.motion
    truth = motion.truth
    json.dumps(truth, allow_nan=False)  # writable as strict JSON
    assert (truth["scenario"], truth["seed"]) == (name, 0)
    assert motion.n_frames == 601 and motion.dt == DT and motion.contacts == FEET
    (segment,) = truth["segments"]
    assert (segment["t_start"], segment["t_end"]) == (0.0, pytest.approx(3.0))
    records = segment["tasks"]
    assert [r["priority"] for r in records] == list(range(len(records)))
    assert all(set(r) >= CONTRACT for r in records)
    assert [r["name"] for r in records if not r["held"]] == EXPECTED_TASKS[name]
    held = {r["name"] for r in records if r["held"]}
    assert held == ({*FEET, "com"} if name in ("pd-reach", "minjerk-reach") else set(FEET))
    tasks = {r["name"]: r for r in records if not r["held"]}
    if name == "pd-reach":
        assert truth["controller"] == "acceleration-stack"
        damping = records[-1]  # the last level: q̈ = −k_v q̇ where the tasks leave room
        assert damping["name"] == "posture" and damping["model"] == "regulariser"
        assert (damping["kp"], damping["kd"], damping["target"]) == (0.0, 10.0, None)
        for r in records[:-1]:
            assert r["model"] == "second-order"
            assert r["gain"] == pytest.approx(np.sqrt(r["kp"]))
            zeta = r["kd"] / (2 * np.sqrt(r["kp"]))
            assert r["damping_ratio"] == pytest.approx(zeta)
            if r["held"]:
                assert (r["kp"], r["kd"]) == (400.0, 40.0)
            else:
                assert 16.0 <= r["kp"] <= 49.0 and 0.7 <= zeta <= 1.3
    elif name == "minjerk-reach":
        assert truth["controller"] == "minimum-jerk-stack"
        hand = tasks["right_hand"]
        assert hand["model"] == "minimum-jerk" and hand["gain"] == 0.0
        assert 0.2 <= hand["t0"] <= 0.5 and 1.0 <= hand["duration"] <= 1.8
        np.testing.assert_allclose(hand["start"], track("right_hand", motion.q[:1])[0])
    else:
        assert truth["controller"] == "weighted-ik"
        assert all(r["model"] == "weighted" for r in records)
        assert all(r["weight"] is None for r in records if r["held"])
        posture = tasks["posture"]
        assert posture["kind"] == "posture" and posture["frame"] is None
        assert posture["priority"] == len(records) - 1
        assert posture["target"] == list(ROBOT.reference_posture[ROBOT.root_nq :])
        assert 1e-3 <= posture["weight"] <= 1e-2 and 1.0 <= posture["gain"] <= 2.0
        for r in tasks.values():
            if r["name"] != "posture":
                assert 1.0 <= r["weight"] <= 10.0 and 2.0 <= r["gain"] <= 4.0


@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_scenario_motion(generated, name: str) -> None:
    """Limits respected, contacts kept, every task visibly moving (something to recognise)."""
    clean, _ = generated[name]
    q = clean.motion.q
    assert not clean.saturated.any() and not clean.velocity_saturated.any()
    joints = q[:, ROBOT.root_nq :]
    assert np.all(joints >= ROBOT.model.lowerPositionLimit[ROBOT.root_nq :])
    assert np.all(joints <= ROBOT.model.upperPositionLimit[ROBOT.root_nq :])
    for foot in FEET:
        assert max_drift(foot, q) < 1e-5, f"{name}: {foot} drifts"
    (segment,) = clean.motion.truth["segments"]
    for record in segment["tasks"]:
        if record["held"] or record["name"] == "posture":
            continue
        start, end = track(record["name"], q[[0, -1]])
        threshold = 0.01 if record["name"] in ("com", "com_xy") else 0.05
        moved = float(np.linalg.norm(end - start))
        assert moved > threshold, f"{name}: {record['name']} moves by only {moved:.3g}"
    if name in ("pd-reach", "minjerk-reach"):  # strict priorities: the hands get there
        for record in segment["tasks"]:
            if not record["held"] and record["target"] is not None:  # the damping has none
                error = np.linalg.norm(track(record["name"], q[-1:])[0] - record["target"])
                assert error < 5e-3, f"{name}: {record['name']} {error:.3g} m from its target"


@pytest.mark.parametrize("name", [n for n in NEW_SCENARIOS if n.startswith("qp-")])
def test_scenario_posture_regulariser_is_visible(generated, name: str) -> None:
    """The same draw with a negligible posture weight ends visibly farther from q_ref."""
    clean, _ = generated[name]
    (phase,) = clean.phases
    entries = tuple(
        replace(e, weight=1e-9) if e.task.name == "posture" else e for e in phase.entries
    )
    without = WeightedIKController(ROBOT).simulate(
        [Phase(0.0, entries)], 3.0, DT, q0=clean.motion.q[0]
    )
    reference = ROBOT.reference_posture[ROBOT.root_nq :]
    with_end, without_end = (
        float(np.linalg.norm(s.motion.q[-1, ROBOT.root_nq :] - reference)) for s in (clean, without)
    )
    assert with_end < without_end - 0.05, f"{name}: {with_end:.3f} vs {without_end:.3f} rad"
    moved = np.abs(clean.motion.q[-1] - without.motion.q[-1]).max()
    assert moved > 0.1, f"{name}: the regulariser moves no joint by more than {moved:.3f} rad"


@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_scenario_is_seeded_and_noisy(generated, name: str) -> None:
    clean, noisy = generated[name]
    again = generate(name, 0, noise=NOISE)
    np.testing.assert_array_equal(again.motion.q, noisy.motion.q)
    assert again.motion.truth == noisy.motion.truth
    residual = noisy.motion.q - clean.motion.q
    np.testing.assert_array_equal(residual[:, : ROBOT.root_nq], 0.0)
    assert residual[:, ROBOT.root_nq :].std() == pytest.approx(NOISE, rel=0.05)
    assert noisy.motion.truth["noise"] == NOISE and "noise" not in clean.motion.truth
    assert noisy.motion.truth["segments"] == clean.motion.truth["segments"]


def test_scenario_seeds_differ(generated) -> None:
    other = generate("qp-right-hand", 1).motion.truth["segments"][0]["tasks"]
    first = generated["qp-right-hand"][0].motion.truth["segments"][0]["tasks"]
    assert other[2]["target"] != first[2]["target"] and other[2]["weight"] != first[2]["weight"]
