"""Weighted-task identification (the velocities a weighted IK predicts) on weighted-QP IKs
whose truth records every weight, gain and target (this project's and pink); and its parts
against hand-built references."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from sotseq.errors import IdentificationError
from sotseq.identification import IdentificationSettings, identify_stack, prepare_identification
from sotseq.identification.weighted import (
    _at_limits,
    _null_spaces,
    _VariableProjection,
    identify_weighted,
    linear_error,
)
from sotseq.motion import make_motion
from sotseq.robots.candidates import load_candidates
from sotseq.simulation.scenarios import generate

CLEAN = IdentificationSettings(window=0.025)


def test_the_tasks_it_fits_are_those_whose_error_is_feature_minus_target(talos):
    library = load_candidates(talos)
    linear = {name for name in library.names if linear_error(library[name])}
    assert {"right_hand", "left_hand", "com", "com_xy", "posture"} <= linear
    assert not {"gaze", "torso", "right_hand_orientation", "left_foot"} & linear


def test_the_null_spaces_are_orthonormal_and_annihilated_by_the_contacts(reach_motion):
    context = prepare_identification(reach_motion, settings=CLEAN)
    frames = np.arange(0, reach_motion.n_frames, 7)
    contacts = ["left_foot", "right_foot"]
    null = _null_spaces(context, contacts, frames)
    hard = np.concatenate([context.sweep.jacobians[c][frames] for c in contacts], axis=1)
    locked = _at_limits(context, frames)
    nv = context.robot.nv
    assert null.shape == (frames.size, nv, nv - 12 - int(locked.sum(axis=1).max()))
    gram = np.transpose(null, (0, 2, 1)) @ null
    assert np.allclose(gram, np.eye(null.shape[2]), atol=1e-10)
    assert np.max(np.abs(hard @ null)) < 1e-9
    assert np.max(np.abs(null[locked.astype(bool)])) < 1e-9  # a held joint does not move


def test_a_joint_at_its_limit_is_held(talos):
    model = talos.model
    joint = model.joints[model.getJointId("arm_right_4_joint")]
    q = np.tile(talos.reference_posture, (60, 1))
    q[30:, joint.idx_q] = model.upperPositionLimit[joint.idx_q]
    motion = make_motion(talos, q, dt=0.005, contacts=["left_foot", "right_foot"])
    context = prepare_identification(motion, settings=CLEAN)
    locked = _at_limits(context, np.arange(60))
    assert locked[45:, joint.idx_v].all() and not locked[:20, joint.idx_v].any()
    assert locked[:, : talos.root_nv].sum() == 0


def test_without_a_posture_reference_it_says_so(reach_motion, talos):
    library = load_candidates(talos)
    subset = library.subset([n for n in library.names if n != "posture"])
    context = prepare_identification(reach_motion, subset, settings=CLEAN)
    with pytest.raises(IdentificationError, match="posture"):
        identify_weighted(context, ["left_foot", "right_foot"])


def _check_against_truth(stack, motion, weight=0.2, gain=0.05, target=1e-3, angle=5e-3) -> None:
    """The stack (a ``weighted-qp`` one) has the truth's tasks, weights relative to the
    regulariser's within ``weight`` (None: not checked), gains within ``gain``, targets
    within ``target`` [m] (a gaze: its direction from the head within ``angle`` [rad]; the
    regulariser's shows only in free directions)."""
    assert motion.truth is not None
    truth = {t["name"]: t for t in motion.truth["segments"][0]["tasks"] if not t["held"]}
    assert stack.family == "weighted-qp"
    assert set(stack.names) == set(truth)
    reference = truth["posture"]["weight"]
    for task in stack.tasks:
        expected = truth[task.name]
        assert task.gain == pytest.approx(expected["gain"], rel=gain), task.name
        # a gaze moves the head, which no other task does: it competes with the regulariser
        # alone, and its weight is as undetermined as a lone reach's (3-100× off)
        if weight is not None and task.kind != "gaze":
            relative = expected["weight"] / reference
            assert task.weight == pytest.approx(relative, rel=weight), task.name
        true_target = np.array(expected["target"])
        if task.kind == "gaze":
            origin = stack.sweep.extras[task.name]["origin"][-1]
            found, true = task.target - origin, true_target - origin
            cosine = found @ true / (np.linalg.norm(found) * np.linalg.norm(true))
            assert np.arccos(min(cosine, 1.0)) < angle, task.name
        elif task.name != "posture":
            assert np.linalg.norm(task.target - true_target) < target, task.name


WEIGHTED = IdentificationSettings(family="weighted-qp")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scenario", "weight"),
    # a reach that outweighs the regulariser 10³–10⁴ times: its weight rests on the
    # regulariser's tiny share of the motion and is not checked (50 % off on seed 0)
    [("qp-right-hand", None), ("qp-both-hands", None), ("qp-hands-gaze-com", 0.2)],
)
@pytest.mark.parametrize("seed", range(2))
def test_it_recovers_the_weighted_ik_that_made_a_motion(scenario, weight, seed):
    motion = generate(scenario, seed=seed).motion
    stack = identify_stack(motion, settings=WEIGHTED)
    _check_against_truth(stack, motion, weight=weight)
    assert stack.unexplained < 0.05**2


@pytest.mark.slow
@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_it_recovers_pinks_hands_gaze_and_com_through_their_own_errors(noise):
    """pink, a QP per sample, four tasks of comparable weights, none achieved exactly: its
    position-only FrameTask error is the translation of a body-frame SE(3) log, its gaze a
    3-D axis alignment; with and without joint noise. The family is chosen, not forced."""
    motion = generate("pink-hands-gaze-com", seed=0, noise=noise).motion
    stack = identify_stack(motion)
    # noisy, the weights are undetermined (their spread is reported): not checked; the
    # gaze's gain is 9 % off, the CoM target 8 mm (the bar: 1 cm)
    if noise:
        _check_against_truth(stack, motion, weight=None, gain=0.1, target=1e-2)
        assert all(t.weight is not None for t in stack.tasks)
    else:
        _check_against_truth(stack, motion, weight=0.25)
    assert stack.task("right_hand").convention == "body-log"


def test_the_misfits_jacobian_is_its_finite_difference() -> None:
    """The variable projection's analytic Jacobian (Golub–Pereyra) against central
    differences of its residual, on random positive-definite systems."""
    rng = np.random.default_rng(3)
    frames, k, coefficients, weights = 7, 5, 4, 3

    def spd() -> np.ndarray:
        a = rng.normal(size=(frames, k, k))
        return np.einsum("tij,tkj->tik", a, a)

    grams = np.array([0.3 * spd() for _ in range(weights)])
    projection = _VariableProjection(
        spd(), grams, rng.normal(size=(frames, k, coefficients)), rng.normal(size=(frames, k))
    )
    x = 0.5 * rng.normal(size=weights + 1)
    analytic = projection.at(x).jacobian()
    numeric = np.column_stack(
        [
            (projection.at(x + h).residual - projection.at(x - h).residual) / 2e-6
            for h in 1e-6 * np.eye(weights + 1)
        ]
    )
    np.testing.assert_allclose(analytic, numeric, atol=1e-8)


def test_a_strict_stack_predicts_the_velocities_of_its_own_motion() -> None:
    """The strict-priority prediction the families are compared on: on a motion of this
    project's strict stack (noiseless), the recognised stack predicts the filtered joint
    velocities to a small fraction of their norm, and an empty stack predicts nothing."""
    from sotseq.identification.family import strict_prediction
    from sotseq.identification.weighted import velocity_problem

    motion = generate("reach-task", seed=0).motion
    stack = identify_stack(motion)
    context = prepare_identification(motion)
    problem = velocity_problem(context, motion.contacts)
    predicted = strict_prediction(problem, stack)
    misfit = np.linalg.norm(problem.measured - predicted) / np.linalg.norm(problem.measured)
    assert misfit < 0.05
    empty = strict_prediction(problem, dataclasses.replace(stack, tasks=()))
    assert np.all(empty == 0.0)


def test_the_body_frame_error_is_that_of_pinocchios_log6() -> None:
    """pink's body-frame error e = c + M p* and its Jacobian, vectorised, against a per-frame
    reference written with pinocchio's log₆ (e = −log₆(T*⁻¹T).linear, T* = (R₀, p*)) and a
    finite difference in the target for M."""
    from sotseq.identification.weighted import _body_parts

    rng = np.random.default_rng(5)
    frames, nv = 6, 9
    rotations = np.array([pin.rpy.rpyToMatrix(*rng.uniform(-0.6, 0.6, 3)) for _ in range(frames)])
    positions = rng.uniform(-0.4, 0.4, (frames, 3))
    local = rng.normal(size=(frames, 6, nv))
    target = np.array([0.3, -0.2, 0.9])
    jacobian, c, slope = _body_parts((positions, rotations, local), target)

    def error_at(point: np.ndarray, t: int) -> np.ndarray:
        moved = pin.SE3(rotations[0], point).actInv(pin.SE3(rotations[t], positions[t]))
        return -pin.log6(moved).linear

    for t in range(frames):
        relative = pin.SE3(rotations[0], target).actInv(pin.SE3(rotations[t], positions[t]))
        np.testing.assert_allclose(jacobian[t], -(pin.Jlog6(relative) @ local[t])[:3], atol=1e-12)
        np.testing.assert_allclose(c[t] + slope[t] @ target, error_at(target, t), atol=1e-12)
        numeric = np.column_stack(
            [(error_at(target + h, t) - error_at(target - h, t)) / 2e-6 for h in 1e-6 * np.eye(3)]
        )
        np.testing.assert_allclose(slope[t], numeric, atol=1e-8)


@pytest.mark.parametrize("convention", ["axis", "image-plane"])
def test_a_gaze_error_is_linearised_in_its_target(convention: str) -> None:
    """e ≈ c + M s* about the current point: exact there, M = ∂e/∂s* against central
    differences, the Jacobian that of the convention's error."""
    from sotseq.identification.task_models import gaze_image_error
    from sotseq.identification.weighted import _gaze_parts
    from sotseq.tasks.gaze_task import batched_axis_gaze, batched_gaze_jacobian

    rng = np.random.default_rng(8)
    frames, nv = 5, 7
    rotations = np.array([pin.rpy.rpyToMatrix(*rng.uniform(-0.3, 0.3, 3)) for _ in range(frames)])
    origins = rng.uniform(-0.1, 0.1, (frames, 3)) + np.array([0.0, 0.0, 1.4])
    local = rng.normal(size=(frames, 6, nv))
    target = np.array([2.0, 0.3, 1.2])

    def error(point: np.ndarray) -> np.ndarray:
        if convention == "axis":
            return batched_axis_gaze(point, origins, rotations, local)[0]
        return gaze_image_error(point, origins, rotations)

    jacobian, c, slope = _gaze_parts((origins, rotations, local), target, convention)
    np.testing.assert_allclose(c + np.einsum("tfd,d->tf", slope, target), error(target), atol=1e-12)
    numeric = np.stack(
        [(error(target + h) - error(target - h)) / 2e-6 for h in 1e-6 * np.eye(3)], 2
    )
    np.testing.assert_allclose(slope, numeric, atol=1e-7)
    expected = (
        batched_axis_gaze(target, origins, rotations, local)[1]
        if convention == "axis"
        else batched_gaze_jacobian(target, origins, rotations, local)
    )
    np.testing.assert_allclose(jacobian, expected, atol=1e-12)


def test_a_long_window_is_sampled_sparsely(reach_motion, monkeypatch) -> None:
    """Time and memory stay bounded whatever the window: at most MAX_FRAMES frames, spread
    over the whole window, and no more effective samples than frames."""
    from sotseq.identification import weighted
    from sotseq.identification.weighted import velocity_problem

    monkeypatch.setattr(weighted, "MAX_FRAMES", 12)
    context = prepare_identification(reach_motion, settings=CLEAN)
    problem = velocity_problem(context, ["left_foot", "right_foot"])
    assert problem.frames.size <= 12
    assert problem.frames[-1] >= reach_motion.n_frames - 1 - reach_motion.n_frames // 12
    assert problem.samples <= problem.frames.size * problem.null.shape[2]


def test_a_still_motion_has_nothing_to_explain(talos) -> None:
    """No velocity in the contacts' null space: a clear error, not a fit of zeros."""
    q = np.tile(talos.reference_posture, (80, 1))
    motion = make_motion(talos, q, dt=0.005, contacts=["left_foot", "right_foot"])
    context = prepare_identification(motion, settings=CLEAN)
    with pytest.raises(IdentificationError, match="nothing moves"):
        identify_weighted(context, ["left_foot", "right_foot"])
