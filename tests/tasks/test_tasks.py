"""Task kinds: analytic Jacobians against finite differences, closed-form features, errors.

Every kind of :data:`sotseq.tasks.TASK_KINDS` is exercised through the Talos default candidate
library; a kind that the library or :data:`TARGET_SAMPLERS` lacks makes
:func:`test_every_task_kind_is_covered` fail.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest

from sotseq.errors import (
    CandidateLibraryError,
    SotseqError,
    UnknownFrameError,
    UnknownJointError,
    UnknownRobotError,
    UnknownTaskError,
    UnknownTaskKindError,
)
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import RobotModel, known_robots, load_robot
from sotseq.tasks import (
    TASK_KINDS,
    ComTask,
    FramePositionTask,
    GazeTask,
    KinematicState,
    RelativePositionTask,
    Task,
    build_task,
)

SEEDS = range(10)
FD_STEP = 1e-6
FD_TOLERANCE = 1e-5  # relative to the Jacobian's norm

TALOS = load_robot("talos")
LIBRARY = load_candidates(TALOS)
CANDIDATE_NAMES = LIBRARY.names


# --------------------------------------------------------------------------- helpers


def random_configuration(robot: RobotModel, seed: int, scale: float = 0.3) -> np.ndarray:
    """The reference posture moved along a seeded random tangent vector (stays on the manifold)."""
    rng = np.random.default_rng(seed)
    tangent = scale * rng.standard_normal(robot.nv)
    return pin.integrate(robot.model, robot.reference_posture, tangent)


def numerical_jacobian(
    robot: RobotModel, function: Callable[[KinematicState], np.ndarray], q: np.ndarray
) -> np.ndarray:
    """Central differences of ``function`` along every tangent direction e_k (on the manifold)."""
    state = KinematicState(robot)
    columns = []
    for k in range(robot.nv):
        step = np.zeros(robot.nv)
        step[k] = FD_STEP
        plus = np.array(function(state.update(pin.integrate(robot.model, q, step))))
        minus = np.array(function(state.update(pin.integrate(robot.model, q, -step))))
        columns.append((plus - minus) / (2 * FD_STEP))
    return np.array(columns).T


def assert_jacobian_close(analytic: np.ndarray, numeric: np.ndarray, what: str) -> None:
    assert analytic.shape == numeric.shape, f"{what}: shape {analytic.shape} vs {numeric.shape}"
    scale = max(float(np.linalg.norm(analytic)), 1.0)
    deviation = float(np.max(np.abs(analytic - numeric)))
    assert deviation <= FD_TOLERANCE * scale, (
        f"{what}: max |J - J_fd| = {deviation:.3e} > {FD_TOLERANCE:.0e} x {scale:.3g}"
    )


def _vector_target(task: Task, state: KinematicState, rng: np.random.Generator) -> np.ndarray:
    return task.feature(state) + rng.normal(0.0, 0.1, task.target_dim)


def _orientation_target(task: Task, state: KinematicState, rng: np.random.Generator) -> np.ndarray:
    return task.feature(state) + rng.normal(0.0, 0.2, 3)  # a small random rotation vector


def _pose_target(task: Task, state: KinematicState, rng: np.random.Generator) -> np.ndarray:
    return task.feature(state) + np.concatenate([rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.2, 3)])


def _gaze_target(task: Task, state: KinematicState, rng: np.random.Generator) -> np.ndarray:
    assert isinstance(task, GazeTask)
    placement = task.placement(state)
    in_frame = np.array([rng.uniform(1.5, 3.0), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)])
    return placement.translation + placement.rotation @ in_frame


# One target sampler per kind: a new kind without one fails test_every_task_kind_is_covered.
TARGET_SAMPLERS: dict[str, Callable[[Task, KinematicState, np.random.Generator], np.ndarray]] = {
    "frame_position": _vector_target,
    "frame_orientation": _orientation_target,
    "frame_pose": _pose_target,
    "gaze": _gaze_target,
    "com": _vector_target,
    "relative_position": _vector_target,
    "posture": _vector_target,
}


def sample_target(task: Task, state: KinematicState, seed: int) -> np.ndarray:
    rng = np.random.default_rng([seed, 7])
    target = np.asarray(TARGET_SAMPLERS[task.kind](task, state, rng), dtype=float)
    assert target.shape == (task.target_dim,)
    return target


def independent_data(robot: RobotModel, q: np.ndarray) -> pin.Data:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data


# --------------------------------------------------------------------------- coverage


def test_every_task_kind_is_covered() -> None:
    library_kinds = {task.kind for task in LIBRARY}
    assert library_kinds == set(TASK_KINDS), (
        f"the Talos library lacks kinds {sorted(set(TASK_KINDS) - library_kinds)}"
    )
    assert set(TARGET_SAMPLERS) == set(TASK_KINDS), (
        f"no target sampler for kinds {sorted(set(TASK_KINDS) - set(TARGET_SAMPLERS))}"
    )
    for kind, cls in TASK_KINDS.items():
        assert cls.kind == kind


@pytest.mark.parametrize("name", CANDIDATE_NAMES)
def test_dimensions(name: str) -> None:
    task = LIBRARY[name]
    state = KinematicState(TALOS).update(random_configuration(TALOS, 0))
    target = sample_target(task, state, 0)
    assert task.feature(state).shape == (task.feature_dim,)
    assert task.feature_jacobian(state).shape == (task.feature_dim, TALOS.nv)
    assert task.error(state, target).shape == (task.dim,)
    assert task.jacobian(state, target).shape == (task.dim, TALOS.nv)


# --------------------------------------------------------------------------- Jacobians


@pytest.mark.parametrize("name", CANDIDATE_NAMES)
def test_feature_jacobian_matches_finite_differences(name: str) -> None:
    task = LIBRARY[name]
    for seed in SEEDS:
        q = random_configuration(TALOS, seed)
        analytic = task.feature_jacobian(KinematicState(TALOS).update(q))
        numeric = numerical_jacobian(TALOS, task.feature, q)
        assert_jacobian_close(analytic, numeric, f"{name} ({task.kind}) ds/dq, seed {seed}")


@pytest.mark.parametrize("name", CANDIDATE_NAMES)
def test_error_jacobian_matches_finite_differences(name: str) -> None:
    task = LIBRARY[name]
    for seed in SEEDS:
        q = random_configuration(TALOS, seed)
        state = KinematicState(TALOS).update(q)
        target = sample_target(task, state, seed)
        if isinstance(task, GazeTask):
            assert task.target_in_frame(state, target)[0] > 1.0, f"seed {seed}: c_x <= 0"
        analytic = task.jacobian(state, target)
        numeric = numerical_jacobian(TALOS, lambda s, t=target: task.error(s, t), q)
        assert_jacobian_close(analytic, numeric, f"{name} ({task.kind}) de/dq, seed {seed}")


def test_gaze_jacobian_consistent_with_clipped_error() -> None:
    task = LIBRARY["gaze"]
    q = random_configuration(TALOS, 0)
    state = KinematicState(TALOS).update(q)
    placement = task.placement(state)
    target = placement.translation + placement.rotation @ np.array([-2.0, 0.3, 0.2])
    assert task.target_in_frame(state, target)[0] < 0
    analytic = task.jacobian(state, target)
    numeric = numerical_jacobian(TALOS, lambda s: task.error(s, target), q)
    assert_jacobian_close(analytic, numeric, "gaze de/dq, target behind the frame")


# --------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("seed", SEEDS)
def test_frame_position_equals_oMf_translation(seed: int) -> None:
    q = random_configuration(TALOS, seed)
    data = independent_data(TALOS, q)
    state = KinematicState(TALOS).update(q)
    tasks = [t for t in LIBRARY if isinstance(t, FramePositionTask)]
    assert tasks
    for task in tasks:
        expected = data.oMf[TALOS.model.getFrameId(task.frame)].translation
        np.testing.assert_allclose(
            task.feature(state), expected, atol=1e-12, err_msg=f"{task.name}, seed {seed}"
        )


@pytest.mark.parametrize("seed", SEEDS)
def test_com_equals_pinocchio_center_of_mass(seed: int) -> None:
    q = random_configuration(TALOS, seed)
    expected = pin.centerOfMass(TALOS.model, TALOS.model.createData(), q)
    state = KinematicState(TALOS).update(q)
    com, com_xy = LIBRARY["com"], LIBRARY["com_xy"]
    assert isinstance(com, ComTask) and isinstance(com_xy, ComTask)
    assert (com.dim, com_xy.dim) == (3, 2)
    assert com_xy.feature_jacobian(state).shape == (2, TALOS.nv)
    np.testing.assert_allclose(com.feature(state), expected, atol=1e-12, err_msg=f"seed {seed}")
    np.testing.assert_allclose(
        com_xy.feature(state), expected[:2], atol=1e-12, err_msg=f"seed {seed}"
    )


def test_horizontal_com_dimension() -> None:
    task = build_task(TALOS, {"name": "c", "kind": "com", "horizontal": True})
    state = KinematicState(TALOS)
    assert task.dim == task.feature_dim == task.target_dim == 2
    assert task.feature(state).shape == (2,)
    assert task.error(state, np.zeros(2)).shape == (2,)


@pytest.mark.parametrize("seed", SEEDS)
def test_gaze_error_closed_form(seed: int) -> None:
    task = LIBRARY["gaze"]
    state = KinematicState(TALOS).update(random_configuration(TALOS, seed))
    placement = task.placement(state)
    axis = placement.rotation[:, 0]
    np.testing.assert_allclose(np.linalg.norm(task.feature(state)), 1.0, atol=1e-12)
    np.testing.assert_allclose(task.feature(state), axis, atol=1e-12)
    on_axis = placement.translation + 2.2 * axis
    np.testing.assert_allclose(
        task.error(state, on_axis), np.zeros(2), atol=1e-12, err_msg=f"seed {seed}"
    )
    off_axis = placement.translation + placement.rotation @ np.array([2.0, 0.2, -0.1])
    np.testing.assert_allclose(
        task.error(state, off_axis), [0.1, -0.05], atol=1e-12, err_msg=f"seed {seed}"
    )


@pytest.mark.parametrize("name", ["right_hand_orientation", "left_hand_orientation", "torso"])
def test_orientation_error_zero_at_feature(name: str) -> None:
    task = LIBRARY[name]
    assert task.kind == "frame_orientation"
    np.testing.assert_allclose(task.feature(KinematicState(TALOS)), np.zeros(3), atol=1e-9)
    for seed in SEEDS:
        state = KinematicState(TALOS).update(random_configuration(TALOS, seed))
        feature = task.feature(state)
        assert np.linalg.norm(feature) > 1e-3, f"seed {seed}: orientation did not move"
        np.testing.assert_allclose(
            task.error(state, feature), np.zeros(3), atol=1e-9, err_msg=f"{name}, seed {seed}"
        )
        # a rotation δ about the target's own axes gives the error δ back
        delta = np.array([0.05, -0.03, 0.02])
        rotation = task.placement(state).rotation
        desired = task.chart.reference @ pin.exp3(feature)
        np.testing.assert_allclose(desired, rotation, atol=1e-9)
        target = pin.log3(task.chart.reference.T @ rotation @ pin.exp3(-delta))
        np.testing.assert_allclose(
            task.error(state, target), delta, atol=1e-9, err_msg=f"{name}, seed {seed}"
        )


@pytest.mark.parametrize("name", ["left_foot", "right_foot"])
def test_pose_error_zero_at_feature(name: str) -> None:
    task = LIBRARY[name]
    for seed in SEEDS:
        state = KinematicState(TALOS).update(random_configuration(TALOS, seed))
        feature = task.feature(state)
        np.testing.assert_allclose(
            feature[:3], task.placement(state).translation, atol=1e-12, err_msg=f"seed {seed}"
        )
        np.testing.assert_allclose(
            task.error(state, feature), np.zeros(6), atol=1e-9, err_msg=f"seed {seed}"
        )


def test_feet_distance_half_sitting() -> None:
    task = LIBRARY["feet_distance"]
    assert isinstance(task, RelativePositionTask)
    np.testing.assert_allclose(task.feature(KinematicState(TALOS)), [0.0, -0.17, 0.0], atol=1e-3)


@pytest.mark.parametrize("seed", SEEDS)
def test_relative_position_closed_form(seed: int) -> None:
    task = LIBRARY["feet_distance"]
    assert isinstance(task, RelativePositionTask)
    q = random_configuration(TALOS, seed)
    data = independent_data(TALOS, q)
    a = data.oMf[TALOS.model.getFrameId(task.frame)]
    b = data.oMf[TALOS.model.getFrameId(task.other_frame)]
    np.testing.assert_allclose(
        task.feature(KinematicState(TALOS).update(q)),
        a.rotation.T @ (b.translation - a.translation),
        atol=1e-12,
        err_msg=f"seed {seed}",
    )


def test_posture_feature_selects_joint_coordinates() -> None:
    joints = ["arm_right_4_joint", "head_1_joint", "leg_left_3_joint"]
    task = build_task(TALOS, {"name": "p", "kind": "posture", "joints": joints})
    q = random_configuration(TALOS, 3)
    model = TALOS.model
    expected = [q[model.joints[model.getJointId(j)].idx_q] for j in joints]
    state = KinematicState(TALOS).update(q)
    np.testing.assert_allclose(task.feature(state), expected, atol=0)
    jacobian = task.feature_jacobian(state)
    for row, joint in enumerate(joints):
        idx_v = model.joints[model.getJointId(joint)].idx_v
        assert jacobian[row, idx_v] == 1.0
        assert np.count_nonzero(jacobian[row]) == 1
    assert LIBRARY["posture"].dim == TALOS.nq - TALOS.root_nq


@pytest.mark.parametrize("name", CANDIDATE_NAMES)
def test_spec_round_trip(name: str) -> None:
    task = LIBRARY[name]
    rebuilt = build_task(TALOS, task.spec())
    assert type(rebuilt) is type(task) and rebuilt.name == task.name
    state = KinematicState(TALOS).update(random_configuration(TALOS, 5))
    np.testing.assert_allclose(rebuilt.feature(state), task.feature(state), atol=0)
    again = CandidateLibrary.from_json(TALOS, LIBRARY.to_json())
    assert again.names == LIBRARY.names


# --------------------------------------------------------------------------- errors


def test_unknown_frame_error_lists_known_frames() -> None:
    with pytest.raises(UnknownFrameError) as caught:
        build_task(TALOS, {"name": "x", "kind": "frame_position", "frame": "no_such_frame"})
    message = str(caught.value)
    assert "no_such_frame" in message and "known:" in message
    assert sorted(TALOS.frame_names)[0] in message
    assert caught.value.known == sorted(TALOS.frame_names)
    with pytest.raises(UnknownFrameError):
        build_task(
            TALOS,
            {
                "name": "x",
                "kind": "relative_position",
                "frame": "left_sole_link",
                "other_frame": "nope",
            },
        )
    with pytest.raises(UnknownFrameError):
        TALOS.frame_id("nope")


def test_unknown_task_kind() -> None:
    with pytest.raises(UnknownTaskKindError) as caught:
        build_task(TALOS, {"name": "x", "kind": "teleport", "frame": "gaze"})
    assert "teleport" in str(caught.value) and "frame_position" in str(caught.value)
    assert isinstance(caught.value, SotseqError)


@pytest.mark.parametrize(
    "spec",
    [
        {"name": "x", "kind": "frame_position", "frame": "gaze", "gain": 3},  # unexpected field
        {"name": "x", "kind": "com", "frame": "gaze"},  # com takes no frame
        {"name": "x", "kind": "frame_position"},  # missing frame
        {"kind": "com"},  # no name
        ["not", "a", "dict"],
    ],
)
def test_bad_candidate_spec(spec: object) -> None:
    with pytest.raises(CandidateLibraryError):
        build_task(TALOS, spec)  # type: ignore[arg-type]


def test_unexpected_field_message_names_field() -> None:
    with pytest.raises(CandidateLibraryError, match="gain"):
        build_task(TALOS, {"name": "x", "kind": "frame_position", "frame": "gaze", "gain": 3})


def test_posture_unknown_joint() -> None:
    with pytest.raises(UnknownJointError):
        build_task(TALOS, {"name": "p", "kind": "posture", "joints": ["no_joint"]})
    with pytest.raises(CandidateLibraryError):
        build_task(TALOS, {"name": "p", "kind": "posture", "joints": []})


def test_bad_library_documents() -> None:
    with pytest.raises(CandidateLibraryError):
        CandidateLibrary.from_json(TALOS, {"schema": "other/v9", "candidates": []})
    with pytest.raises(CandidateLibraryError):
        CandidateLibrary.from_json(TALOS, {"candidates": "nope"})
    duplicated = [{"name": "a", "kind": "com"}, {"name": "a", "kind": "com", "horizontal": True}]
    with pytest.raises(CandidateLibraryError, match="twice"):
        CandidateLibrary.from_json(TALOS, {"candidates": duplicated})
    with pytest.raises(UnknownTaskError):
        LIBRARY["no_such_task"]


def test_unknown_robot() -> None:
    with pytest.raises(UnknownRobotError) as caught:
        load_robot("no_such_robot")
    assert "talos" in str(caught.value)


@pytest.mark.parametrize("robot_name", known_robots())
def test_known_robot_loads_and_library_builds(robot_name: str) -> None:
    robot = load_robot(robot_name)
    assert robot.name == robot_name and robot.has_free_flyer
    assert robot.nq == robot.nv + 1 == robot.model.nq
    assert robot.reference_posture.shape == (robot.nq,)
    np.testing.assert_allclose(np.linalg.norm(robot.reference_posture[3:7]), 1.0, atol=1e-9)
    library = load_candidates(robot)
    assert len(library) > 0
    q = random_configuration(robot, 0, scale=0.1)
    state = KinematicState(robot).update(q)
    for task in library:
        feature = task.feature(state)
        assert feature.shape == (task.feature_dim,) and np.all(np.isfinite(feature))
        target = sample_target(task, state, 0)
        jacobian = task.jacobian(state, target)
        assert jacobian.shape == (task.dim, robot.nv) and np.all(np.isfinite(jacobian))
        numeric = numerical_jacobian(robot, lambda s, t=task, g=target: t.error(s, g), q)
        assert_jacobian_close(jacobian, numeric, f"{robot_name}/{task.name} de/dq")


def test_the_batched_axis_gaze_is_the_per_frame_one_of_the_pink_peer() -> None:
    """Error and Jacobian of the 3-D axis alignment over a motion, against the pink peer's
    per-frame function (checked against finite differences in the pink generator's tests)."""
    from sotseq.simulation.pink_controller import axis_gaze_error
    from sotseq.tasks.gaze_task import batched_axis_gaze

    rng = np.random.default_rng(3)
    placements = [
        pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-0.5, 0.5, 3)), rng.uniform(-0.3, 0.3, 3))
        for _ in range(7)
    ]
    local = rng.normal(size=(7, 6, 11))
    target = np.array([1.8, 0.3, 0.4])
    origins = np.array([p.translation for p in placements])
    rotations = np.array([p.rotation for p in placements])
    error, jacobian = batched_axis_gaze(target, origins, rotations, local)
    for k, placement in enumerate(placements):
        expected_error, expected_jacobian = axis_gaze_error(placement, local[k], target)
        np.testing.assert_allclose(error[k], expected_error, atol=1e-12)
        np.testing.assert_allclose(jacobian[k], expected_jacobian, atol=1e-12)
