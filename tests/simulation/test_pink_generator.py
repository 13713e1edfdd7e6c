"""The pink peer controller: its gaze task, the motions it generates and their ground truth."""

from __future__ import annotations

import importlib
import itertools

import numpy as np
import pinocchio as pin
import pytest

pink = pytest.importorskip("pink")

from sotseq.errors import ControllerError, OptionalDependencyError, ScenarioError  # noqa: E402
from sotseq.robots.candidates import load_candidates  # noqa: E402
from sotseq.robots.model import load_robot  # noqa: E402
from sotseq.simulation import pink_controller  # noqa: E402
from sotseq.simulation.generators import Phase  # noqa: E402
from sotseq.simulation.pink_controller import (  # noqa: E402
    PinkController,
    PinkEntry,
    axis_gaze_error,
    gaze_task_class,
    require_pink,
)
from sotseq.simulation.scenarios import DT, SCENARIOS, generate  # noqa: E402
from sotseq.tasks import KinematicState  # noqa: E402

PINK_SCENARIOS = ("pink-right-hand", "pink-both-hands", "pink-hands-gaze-com", "pink-sequence")
CONTRACT = ("name", "kind", "frame", "target", "gain", "priority", "held")
SEED = 0


@pytest.fixture(scope="module")
def motions():
    """Seed 0 of every pink scenario on Talos (generated once: ~1 s each)."""
    print(f"seed {SEED}")
    return {name: generate(name, SEED) for name in PINK_SCENARIOS}


def _random_configuration(robot, rng: np.random.Generator) -> np.ndarray:
    q = robot.reference_posture.copy()
    q[robot.root_nq :] += rng.uniform(-0.3, 0.3, robot.nq - robot.root_nq)
    return pin.integrate(
        robot.model, q, np.concatenate([rng.normal(0, 0.1, 6), np.zeros(robot.nv - 6)])
    )


# --------------------------------------------------------------------------- gaze task


@pytest.mark.parametrize("robot_name", ["talos", "g1"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gaze_jacobian_matches_finite_differences(robot_name: str, seed: int) -> None:
    print(f"seed {seed}")
    robot = load_robot(robot_name)
    model = pin.Model(robot.model)
    rng = np.random.default_rng(seed)
    q = _random_configuration(robot, rng)
    configuration = pink.Configuration(model, model.createData(), q)
    task = gaze_task_class()("gaze", cost=1.0)
    origin = configuration.get_transform_frame_to_world("gaze").translation
    task.set_target(origin + np.array([2.0, 0.0, 0.0]) + rng.uniform(-0.8, 0.8, 3))
    error, jacobian = task.compute_error(configuration), task.compute_jacobian(configuration)
    assert jacobian.shape == (3, model.nv)
    step = 1e-7
    numeric = np.empty_like(jacobian)
    for i in range(model.nv):
        # central differences along the manifold (q ⊕ ±ε eᵢ)
        shifted = []
        for sign in (1.0, -1.0):
            dv = np.zeros(model.nv)
            dv[i] = sign * step
            moved = pink.Configuration(model, model.createData(), pin.integrate(model, q, dv))
            shifted.append(task.compute_error(moved))
        numeric[:, i] = (shifted[0] - shifted[1]) / (2 * step)
    np.testing.assert_allclose(jacobian, numeric, atol=1e-6)
    assert np.linalg.norm(error) > 1e-3  # the test point is not already aligned


def test_gaze_error_vanishes_on_the_axis() -> None:
    placement = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.1, 0.2, 1.4]))
    target = placement.translation + 1.7 * placement.rotation[:, 0]
    error, jacobian = axis_gaze_error(placement, np.eye(6), target)
    np.testing.assert_allclose(error, 0.0, atol=1e-12)
    # turning the frame about its own axis leaves the gaze as it is (rank 2)
    np.testing.assert_allclose(jacobian[:, 3], 0.0, atol=1e-12)
    assert np.linalg.matrix_rank(jacobian[:, 3:], tol=1e-9) == 2


# --------------------------------------------------------------------------- motions


def _feature_track(robot, name: str, q: np.ndarray) -> np.ndarray:
    library = load_candidates(robot)
    state = KinematicState(robot)
    return np.array([library[name].feature(state.update(row)) for row in q])


def test_right_hand_reaches_its_target(motions) -> None:
    motion = motions["pink-right-hand"].motion
    robot = load_robot("talos")
    tasks = {t["name"]: t for t in motion.truth["segments"][0]["tasks"]}
    track = _feature_track(robot, "right_hand", motion.q)
    distance = np.linalg.norm(track - np.array(tasks["right_hand"]["target"]), axis=1)
    assert distance[0] > 0.2  # [m] a real reach
    assert distance[-1] < 0.02 * distance[0]
    # the error decays: every half second it is smaller than before
    samples = distance[:: round(0.5 / DT)]
    assert np.all(np.diff(samples) < 0)


def test_soles_stay_where_they_are(motions) -> None:
    robot = load_robot("talos")
    for name, simulation in motions.items():
        for foot in ("left_foot", "right_foot"):
            track = _feature_track(robot, foot, simulation.motion.q[::20])
            drift = np.abs(track - track[0]).max()
            # explicit Euler on the linearised equality J Δq = −α e: O(‖Δq‖²) per step, corrected
            assert drift < 1e-5, f"{name}: {foot} drifts by {drift}"


def test_hands_gaze_com_reach_their_targets(motions) -> None:
    simulation = motions["pink-hands-gaze-com"]
    robot = load_robot("talos")
    library = load_candidates(robot)
    state = KinematicState(robot)
    first, last = simulation.motion.q[0], simulation.motion.q[-1]
    for record in simulation.motion.truth["segments"][0]["tasks"]:
        if record["held"] or record["name"] == "posture":
            continue
        task, target = library[record["name"]], np.array(record["target"])
        start = np.linalg.norm(task.error(state.update(first), target))
        end = np.linalg.norm(task.error(state.update(last), target))
        # soft tasks trade off in a weighted QP: the CoM, pulled against the hands' lean, stops
        # short by up to ~20 % of its start error on this seed (the others by < 3 %)
        assert end < 0.25 * start, f"{record['name']}: error {start} → {end}"


def test_limits_are_respected(motions) -> None:
    robot = load_robot("talos")
    model = robot.model
    for name, simulation in motions.items():
        assert not simulation.saturated.any() and not simulation.velocity_saturated.any()
        q = simulation.motion.q[:, robot.root_nq :]
        lower, upper = (
            model.lowerPositionLimit[robot.root_nq :],
            model.upperPositionLimit[robot.root_nq :],
        )
        assert np.all(q >= lower - 1e-9) and np.all(q <= upper + 1e-9), name
        speed = np.abs(np.diff(q, axis=0)) / DT
        assert np.all(speed <= model.velocityLimit[robot.root_nv :] * (1 + 1e-6)), name


def test_g1_reach() -> None:
    simulation = generate("pink-right-hand", SEED, robot="g1", duration=2.0)
    robot = load_robot("g1")
    assert simulation.motion.robot == "g1"
    target = next(
        t["target"]
        for t in simulation.motion.truth["segments"][0]["tasks"]
        if t["name"] == "right_hand"
    )
    distance = np.linalg.norm(
        _feature_track(robot, "right_hand", simulation.motion.q) - target, axis=1
    )
    assert distance[-1] < 0.05 * distance[0]


def test_soles_as_high_cost_tasks() -> None:
    robot = load_robot("talos")
    library = load_candidates(robot)
    state = KinematicState(robot)
    q0 = robot.reference_posture
    target = library["right_hand"].feature(state.update(q0)) + np.array([0.2, 0.0, 0.0])
    entries = (
        PinkEntry(library["left_foot"], 50.0, held=True),
        PinkEntry(library["right_foot"], 50.0, held=True),
        PinkEntry(library["right_hand"], 3.0, cost=2.0, target=target),
        PinkEntry(library["posture"], 1.0, cost=0.05, target=q0[library["posture"].idx_q]),
    )
    simulation = PinkController(robot, hard_contacts=False).simulate(
        [Phase(0.0, entries)], 1.0, DT, q0=q0
    )
    records = simulation.motion.truth["segments"][0]["tasks"]
    assert simulation.motion.truth["contacts"] == "costs"
    assert [r["contact"] for r in records if r["held"]] == ["cost", "cost"]
    assert all(r["weight"] > 1e3 for r in records if r["held"])
    foot = _feature_track(robot, "left_foot", simulation.motion.q)
    assert 0 < np.abs(foot - foot[0]).max() < 1e-3  # soft, but stiff: under a millimetre


def test_sequence_has_several_stacks(motions) -> None:
    segments = motions["pink-sequence"].motion.truth["segments"]
    assert len(segments) >= 3
    starts = [s["t_start"] for s in segments]
    assert starts[0] == 0.0 and all(b > a for a, b in itertools.pairwise(starts))
    for before, after in itertools.pairwise(segments):
        assert before["label"] != after["label"]
        assert before["t_end"] == after["t_start"]
    for segment in segments:
        soft = [t["name"] for t in segment["tasks"] if not t["held"] and t["name"] != "posture"]
        assert "+".join(soft) == segment["label"]


# --------------------------------------------------------------------------- truth


def test_truth_records_are_in_the_contract(motions) -> None:
    robot = load_robot("talos")
    library = load_candidates(robot)
    for name, simulation in motions.items():
        truth = simulation.motion.truth
        assert truth["controller"] == "pink" and truth["solver"] == "daqp"
        assert truth["scenario"] == name and truth["seed"] == SEED
        for segment in truth["segments"]:
            for record in segment["tasks"]:
                assert all(key in record for key in CONTRACT), record
                assert record["name"] in library
                assert record["kind"] == library[record["name"]].kind
                assert len(record["target"]) == library[record["name"]].target_dim
                assert record["model"] == "weighted-qp"
                assert record["pink_gain"] == pytest.approx(record["gain"] * DT)
                if record["held"]:
                    assert record["weight"] is None and record["contact"] == "constraint"
                else:
                    assert record["weight"] == pytest.approx(record["cost"] ** 2)
            weights = {r["name"]: r["weight"] for r in segment["tasks"] if not r["held"]}
            assert 1e-3 <= weights.pop("posture") <= 1e-2
            assert all(1.0 <= w <= 10.0 for w in weights.values())
            held = sorted(r["name"] for r in segment["tasks"] if r["held"])
            assert held == ["left_foot", "right_foot"]


def test_position_only_frame_task_records_its_pose(motions) -> None:
    records = motions["pink-right-hand"].motion.truth["segments"][0]["tasks"]
    hand = next(r for r in records if r["name"] == "right_hand")
    assert hand["pink_task"] == "FrameTask" and hand["orientation_cost"] == 0.0
    rotation = np.array(hand["target_rotation"])
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)


@pytest.mark.slow
def test_evaluation_reads_the_truth() -> None:
    """Identification runs on pink motions and returns per-task figures (accuracy not asserted:
    the identifier is not built for weighted QPs yet; issue 13)."""
    from sotseq.reports.evaluation import evaluate_identification

    report = evaluate_identification("pink-right-hand", count=2, noise=0.0, replay=False)
    assert len(report.results) == 2
    for result in report.results:
        assert result.truth == ("posture", "right_hand")
        assert result.recognised
    summary = report.summary()
    assert 0.0 <= summary["f1"] <= 1.0 and 0.0 <= summary["exact_set_accuracy"] <= 1.0


# --------------------------------------------------------------------------- determinism, noise


def test_deterministic_per_seed(motions) -> None:
    again = generate("pink-both-hands", SEED)
    np.testing.assert_array_equal(again.motion.q, motions["pink-both-hands"].motion.q)
    assert again.motion.truth == motions["pink-both-hands"].motion.truth
    other = generate("pink-both-hands", SEED + 1)
    assert not np.allclose(other.motion.q[-1], again.motion.q[-1])


def test_noise(motions) -> None:
    sigma = 1e-3
    noisy = generate("pink-right-hand", SEED, noise=sigma)
    clean = motions["pink-right-hand"].motion
    difference = noisy.motion.q - clean.q
    np.testing.assert_array_equal(difference[:, :7], 0.0)  # the root is left as it is
    assert np.std(difference[:, 7:]) == pytest.approx(sigma, rel=0.05)
    assert noisy.motion.truth["noise"] == sigma
    np.testing.assert_array_equal(
        generate("pink-right-hand", SEED, noise=sigma).motion.q, noisy.motion.q
    )


# --------------------------------------------------------------------------- errors


def test_scenarios_are_registered() -> None:
    assert set(PINK_SCENARIOS) <= set(SCENARIOS)


def test_other_robots_are_refused() -> None:
    with pytest.raises(ScenarioError, match="talos and g1"):
        generate("pink-right-hand", 0, robot="romeo")


def test_missing_pink_is_a_clear_error(monkeypatch) -> None:
    real = importlib.import_module

    def without_pink(name: str, *args, **kwargs):
        if name == "pink" or name.startswith("pink."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(pink_controller.importlib, "import_module", without_pink)
    with pytest.raises(OptionalDependencyError, match="pin-pink") as caught:
        require_pink()
    assert caught.value.package == "pin-pink"
    with pytest.raises(OptionalDependencyError):
        PinkController(load_robot("talos"))


def test_missing_solver_is_a_clear_error() -> None:
    with pytest.raises(OptionalDependencyError, match="no-such-solver"):
        require_pink("no-such-solver")


def test_entry_validation() -> None:
    robot = load_robot("talos")
    library = load_candidates(robot)
    with pytest.raises(ControllerError, match="relative_position"):
        PinkEntry(library["feet_distance"], 2.0, target=np.zeros(3))
    with pytest.raises(ControllerError, match="gain"):
        PinkEntry(library["right_hand"], -1.0, target=np.zeros(3))
    with pytest.raises(ControllerError, match="needs a target"):
        PinkEntry(library["gaze"], 2.0)
    with pytest.raises(ControllerError, match="target"):
        PinkEntry(library["right_hand"], 2.0, target=np.zeros(2))
    controller = PinkController(robot)
    too_fast = PinkEntry(library["right_hand"], 300.0, target=np.zeros(3))
    with pytest.raises(ControllerError, match="1/dt"):
        controller.simulate([Phase(0.0, (too_fast,))], 0.02, DT)
