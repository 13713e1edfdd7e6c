"""Weighted-task identification (inverse KKT) on the project's weighted-QP IK, whose truth
records every weight, gain and target; and its parts against hand-built references."""

from __future__ import annotations

import numpy as np
import pytest

from sotseq.errors import IdentificationError
from sotseq.identification import IdentificationSettings, prepare_identification
from sotseq.identification.weighted import (
    _at_limits,
    _null_spaces,
    identify_weighted,
    linear_error,
)
from sotseq.motion import make_motion
from sotseq.robots.candidates import load_candidates
from sotseq.simulation.scenarios import generate

# the weights rest on the small residual of high-weight tasks: they need an exact velocity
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


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["qp-right-hand", "qp-both-hands"])
@pytest.mark.parametrize("seed", range(2))
def test_it_recovers_the_weighted_ik_that_made_a_motion(scenario, seed):
    motion = generate(scenario, seed=seed).motion
    assert motion.truth is not None
    truth = {t["name"]: t for t in motion.truth["segments"][0]["tasks"] if not t["held"]}
    stack = identify_weighted(prepare_identification(motion, settings=CLEAN), motion.contacts)
    assert set(stack.names) == set(truth)
    reference = truth["posture"]["weight"]
    for task in stack.tasks:
        expected = truth[task.name]
        assert task.gain == pytest.approx(expected["gain"], rel=0.05), task.name
        assert task.weight == pytest.approx(expected["weight"] / reference, rel=0.2), task.name
        if task.name != "posture":  # the regulariser's shows only in the free directions
            assert np.linalg.norm(task.target - np.array(expected["target"])) < 1e-3
    assert stack.relative_residual < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1])
def test_it_recovers_pinks_weights_through_its_body_frame_error(seed):
    """pink, a QP per sample, integrated forward, whose position-only FrameTask error is the
    translation of a body-frame SE(3) log: the forward-step, body-convention hypothesis."""
    motion = generate("pink-right-hand", seed=seed).motion
    assert motion.truth is not None
    truth = {t["name"]: t for t in motion.truth["segments"][0]["tasks"] if not t["held"]}
    stack = identify_weighted(prepare_identification(motion, settings=CLEAN), motion.contacts)
    assert set(stack.names) == set(truth) and stack.velocity == "forward"
    hand = stack.task("right_hand")
    assert hand.convention == "body-log6"
    reference = truth["posture"]["weight"]
    assert hand.weight == pytest.approx(truth["right_hand"]["weight"] / reference, rel=0.01)
    assert hand.gain == pytest.approx(truth["right_hand"]["gain"], rel=0.01)
    assert np.linalg.norm(hand.target - np.array(truth["right_hand"]["target"])) < 1e-4
    assert stack.relative_residual < 1e-6  # pink's stationarity holds to its solver's precision
