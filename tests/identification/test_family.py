"""Which controller family made a window (issue 13, item 4): a strict-priority stack stays
one, a weighted QP of comparable weights is reported as one, on the same velocities."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sotseq.errors import SotseqError
from sotseq.identification import IdentificationSettings, identify_stack, stack_to_json
from sotseq.identification.replay import replay_stack
from sotseq.simulation.scenarios import generate


def _truth(motion) -> dict:
    return {t["name"]: t for t in motion.truth["segments"][0]["tasks"] if not t["held"]}


def test_an_unknown_family_is_refused(reach_motion) -> None:
    with pytest.raises(SotseqError, match="family"):
        identify_stack(reach_motion, settings=IdentificationSettings(family="soft"))


def test_a_strict_stack_stays_strict() -> None:
    """This project's strict stack (no regulariser, confident): no weighted QP is fitted,
    and the document says the family."""
    motion = generate("reach-task", seed=0).motion
    stack = identify_stack(motion)
    assert stack.family == "strict-priority" and stack.damping is None
    assert set(stack.names) == set(_truth(motion))
    document = stack_to_json(stack)
    assert document["family"] == "strict-priority"
    assert all(task["weight"] is None for task in document["tasks"])


@pytest.mark.slow
def test_pinks_comparable_weights_make_a_weighted_qp() -> None:
    """pink's hands, gaze and CoM (seed 0, noiseless): the strict stack carries orientation
    side effects; the weighted QP explains the velocities better and is reported, with its
    weights relative to the regulariser's — each weight it reports within 20 % (the gaze's,
    3× off, it reports undetermined) — and its replay with the weighted IK reaches the same
    points."""
    motion = generate("pink-hands-gaze-com", seed=0).motion
    truth = _truth(motion)
    strict = identify_stack(motion, settings=IdentificationSettings(family="strict-priority"))
    assert set(strict.names) != set(truth)  # the case in question
    stack = identify_stack(motion)
    assert stack.family == "weighted-qp"
    assert set(stack.names) == set(truth)
    assert stack.names[-1] == "posture" and stack.task("posture").weight == 1.0
    weights = [t.weight for t in stack.tasks]
    assert weights == sorted(weights, reverse=True)  # listed by decreasing weight
    reference = truth["posture"]["weight"]
    reported = [t for t in stack.tasks[:-1] if "weight" not in t.unidentifiable]
    assert len(reported) >= 3
    for task in reported:
        expected = truth[task.name]["weight"] / reference
        assert task.weight == pytest.approx(expected, rel=0.2), task.name
    document = json.loads(json.dumps(stack_to_json(stack), allow_nan=False))
    assert document["family"] == "weighted-qp" and document["damping"] > 0
    written = {t["name"]: t for t in document["tasks"]}
    for task in stack.tasks:
        if task in reported:
            assert written[task.name]["weight"] == pytest.approx(task.weight)
        elif task.name != "posture":
            assert written[task.name]["weight"] is None
    assert written["right_hand"]["error_convention"] == "body-log"
    assert stack.confidence > 0.9
    replay = replay_stack(stack, motion)
    # within 1 cm over the whole path: the replay drives a body-log hand by the world-aligned
    # error to the same point, straight where pink's path bows (5 mm RMS on this seed)
    for name in ("right_hand", "left_hand", "com"):
        assert replay.feature_rms[name] < 1e-2, name


@pytest.mark.slow
def test_an_undetermined_weight_is_written_null() -> None:
    """At σ = 1e-3 rad the weights of pink's tasks are not determined within 20 %: the
    stack says so for each (JSON null and the reason) rather than print a number."""
    motion = generate("pink-hands-gaze-com", seed=2, noise=1e-3).motion
    stack = identify_stack(motion)
    assert stack.family == "weighted-qp"
    unknown = [t for t in stack.tasks if "weight" in t.unidentifiable]
    assert unknown
    written = {t["name"]: t for t in stack_to_json(stack)["tasks"]}
    for task in unknown:
        assert written[task.name]["weight"] is None
        assert "factor" in written[task.name]["unidentifiable"]["weight"]
        assert np.isfinite(task.weight)  # the fit's number stays in the library object


@pytest.mark.slow
def test_a_close_call_on_a_left_out_candidate_makes_the_set_doubtful() -> None:
    """Noisy pink hands + gaze + CoM, seed 6: forward selection takes the horizontal CoM,
    and backward elimination drops it by a BIC margin of ≈ 3.5 (the CoM task is the truth).
    A set is no surer than its closest call either way: a set without the CoM is doubtful
    (< 0.5). The weighted fit names the candidate left out by the smallest margin."""
    from sotseq.identification.context import prepare_identification
    from sotseq.identification.weighted import identify_weighted

    motion = generate("pink-hands-gaze-com", seed=6, noise=1e-3).motion
    stack = identify_stack(motion)
    assert stack.family == "weighted-qp"
    if not {"com", "com_xy"} & set(stack.names):
        assert stack.confidence < 0.5
    weighted = identify_weighted(prepare_identification(motion), motion.contacts)
    assert weighted.rival is not None and weighted.rival not in weighted.names
    assert 0.0 <= weighted.rival_margin < np.inf


@pytest.mark.slow
def test_a_strict_stack_that_is_not_sure_is_tried_as_a_weighted_qp() -> None:
    """Noiseless weighted-IK hands + gaze + com_xy, seed 7: its velocity-level strict stack
    (the four tasks, no regulariser) leaves 29 % of the motion unexplained, at confidence
    0.71 — not sure, so the weighted QP is fitted too, and gives the exact set with the
    regulariser."""
    motion = generate("qp-hands-gaze-com", seed=7).motion
    strict = identify_stack(motion, settings=IdentificationSettings(family="strict-priority"))
    assert strict.confidence < 0.9 and "posture" not in strict.names
    stack = identify_stack(motion)
    assert stack.family == "weighted-qp"
    assert set(stack.names) == set(_truth(motion))
