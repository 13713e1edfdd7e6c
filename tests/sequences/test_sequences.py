"""Segmentation, sequence models (HMM) and their metrics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sotseq.errors import MotionError
from sotseq.identification import prepare_identification
from sotseq.identification.limits import position_limit_onsets
from sotseq.imitation import imitate
from sotseq.imitation.plan import truth_document
from sotseq.motion import make_motion
from sotseq.reports.evaluation import (
    boundary_f1,
    edit_score,
    f1_at_iou,
    frame_accuracy,
    match_states,
    matched_transition_error,
    truth_frame_labels,
)
from sotseq.sequences.segmentation import detect_boundaries, segment_motion, segmentation_to_json
from sotseq.sequences.sequence_model import (
    ModelFileError,
    ModelMismatchError,
    SequenceModel,
    load_model,
    resolve_model,
    train_supervised,
    train_unsupervised,
    truth_labels,
)
from sotseq.simulation.scenarios import BOXING_LABELS, BOXING_TRANSITIONS, generate

TEST_SEEDS = (0, 1, 2)
TRAIN_SEEDS = tuple(range(1000, 1010))


@pytest.fixture(scope="module")
def boxing() -> dict[int, tuple]:
    """Noisy boxing motions and their segmentations, train and test seeds."""
    out = {}
    for seed in (*TEST_SEEDS, *TRAIN_SEEDS):
        motion = generate("boxing", seed=seed, noise=1e-3).motion
        out[seed] = (motion, segment_motion(motion))
    return out


def true_boundaries(motion) -> list[float]:
    return [s["t_start"] for s in motion.truth["segments"][1:]]


@pytest.mark.parametrize("seed", TEST_SEEDS)
def test_boundaries_found_within_a_frame(boxing, seed: int) -> None:
    motion, segmentation = boxing[seed]
    found, truth = segmentation.boundaries, true_boundaries(motion)
    print(f"seed {seed}: found {np.round(found, 3)} truth {np.round(truth, 3)}")
    assert len(found) == len(truth)
    np.testing.assert_allclose(found, truth, atol=2 * motion.dt)


def test_noiseless_boundaries_and_no_boundary_in_a_reach(boxing) -> None:
    motion = generate("boxing", seed=0).motion
    found = detect_boundaries(prepare_identification(motion)) * motion.dt
    np.testing.assert_allclose(found, true_boundaries(motion), atol=2 * motion.dt)
    reach = generate("reach-task", seed=0, noise=1e-3).motion
    assert len(detect_boundaries(prepare_identification(reach))) == 0


@pytest.mark.parametrize("seed", [3, 6, 11])
def test_a_joint_meeting_its_limit_does_not_hide_the_next_stack_switch(seed: int) -> None:
    """G1 running Talos's ``scale`` stacks: its ankle rolls meet their limits as the CoM
    shifts, and the other joints lurch (a speed rise larger than the stack switch's); the
    switch, when the foot starts 0.1–0.17 s later, is the one boundary."""
    talos = generate("scale", seed=seed).motion
    g1 = imitate(truth_document(talos), talos, "g1").motion
    context = prepare_identification(g1)
    switch = g1.truth["segments"][1]["t_start"]
    onsets = position_limit_onsets(context.robot, context.velocity.q) * g1.dt
    assert np.any((onsets < switch - 0.09) & (onsets > switch - 0.3))  # the case in question
    found = detect_boundaries(context) * g1.dt
    assert len(found) == 1
    assert abs(found[0] - switch) <= 0.03


def test_segments_carry_stacks_and_body_frame_features(boxing) -> None:
    motion, segmentation = boxing[0]
    labels = truth_labels(segmentation, motion.truth)
    for segment, label in zip(segmentation.segments, labels, strict=True):
        assert segment.features.shape == (6,)
        names = set(segment.stack.names)
        if label == "left_jab":
            assert "left_hand" in names
            assert segment.features[3] > 0.5  # left hand forward [m, root frame]
        if label == "right_jab":
            assert "right_hand" in names and segment.features[0] > 0.5
    document = segmentation_to_json(segmentation)
    assert document["schema"] == "sotseq/segments/v1"
    assert len(document["segments"]) == len(segmentation.segments)
    json.dumps(document)


def test_noiseless_segments_fit_the_exponential_of_their_own_stack() -> None:
    """Each segment of a strict-priority motion is fitted on its own frames, not on those its
    velocity filter blends with a neighbouring segment's: the exponential fits it exactly
    (the second-order model used to win by absorbing the blended corner), targets and gains
    are the generator's, and a still segment is explained by no task."""
    motion = generate("boxing", seed=0).motion
    segmentation = segment_motion(motion)
    assert len(segmentation.segments) == len(motion.truth["segments"])
    for segment, truth in zip(segmentation.segments, motion.truth["segments"], strict=True):
        stack, expected = segment.stack, {t["name"]: t for t in truth["tasks"]}
        assert stack.explained and stack.confidence > 0.95, (truth["label"], stack.confidence)
        assert abs(stack.t_start - truth["t_start"]) <= 2 * motion.dt
        for task in stack.tasks:
            assert task.model == "exponential", (truth["label"], task.name, task.model)
            assert task.residual_rms < 1e-5, (truth["label"], task.name, task.residual_rms)
            target = np.array(expected[task.name]["target"])
            assert np.linalg.norm(task.target - target) < 1e-4, (truth["label"], task.name)
            assert task.gain == pytest.approx(expected[task.name]["gain"], rel=0.01)
    assert segmentation.segments[0].stack.names == []  # the guard it starts in: still


def test_too_short_motion_is_an_error(talos) -> None:
    motion = generate("boxing", seed=0).motion
    short = make_motion(talos, motion.q[:40], dt=motion.dt)
    with pytest.raises(MotionError, match="segmentation needs"):
        segment_motion(short)


@pytest.fixture(scope="module")
def supervised(boxing) -> SequenceModel:
    segmentations = [boxing[s][1] for s in TRAIN_SEEDS]
    labels = [truth_labels(boxing[s][1], boxing[s][0].truth) for s in TRAIN_SEEDS]
    return train_supervised(segmentations, labels, BOXING_LABELS, metadata={"name": "test"})


def frame_truth(motion) -> list[str | None]:
    return truth_frame_labels(motion.truth["segments"], motion.n_frames, motion.dt)


@pytest.mark.parametrize("seed", TEST_SEEDS)
def test_supervised_decoding_of_held_out_motions(boxing, supervised, seed: int) -> None:
    motion, segmentation = boxing[seed]
    decoded = supervised.decode(segmentation)
    accuracy = frame_accuracy(decoded.frame_labels(), frame_truth(motion))
    edit = edit_score(
        [s.label for s in decoded.segments], [s["label"] for s in motion.truth["segments"]]
    )
    print(f"seed {seed}: frame accuracy {accuracy:.3f}, edit {edit:.1f}")
    # ten demonstrations hold 2–5 examples of the rare instances (hook, uppercuts), so this
    # small model may confuse one segment; the bar is checked on the shipped
    # 50-demonstration model below
    assert accuracy >= 0.85 and edit >= 85
    assert all(0.0 <= s.probability <= 1.0 for s in decoded.segments)


def test_unsupervised_states_match_the_labels(boxing) -> None:
    segmentations = [boxing[s][1] for s in TRAIN_SEEDS]
    model = train_unsupervised(segmentations, 6, seed=0)
    decoded = [s.label for g in segmentations for s in model.decode(g).segments]
    truth = [x for s in TRAIN_SEEDS for x in truth_labels(boxing[s][1], boxing[s][0].truth)]
    assignment = match_states(decoded, truth, model.labels, BOXING_LABELS)
    agreement = np.mean([assignment[a] == b for a, b in zip(decoded, truth, strict=True)])
    print(f"unsupervised agreement with labels after matching: {agreement:.3f}")
    assert agreement >= 0.8
    np.testing.assert_allclose(model.transmat.sum(axis=1), 1.0)


def test_hand_built_hmm_filter_and_viterbi() -> None:
    model = SequenceModel(
        robot="talos",
        effectors=("right_hand",),
        labels=("a", "b"),
        startprob=np.array([1.0, 0.0]),
        transmat=np.array([[0.0, 1.0], [0.5, 0.5]]),
        means=np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        covariances=np.tile(0.25 * np.eye(3), (2, 1, 1)),
        supervised=True,
    )
    x = np.array([[0.1, 0, 0], [0.6, 0, 0], [0.4, 0, 0]])
    # hand-computed forward recursion
    like = np.exp(model.log_emissions(x))
    alpha = np.array([1.0, 0.0]) * like[0]
    alphas = [alpha / alpha.sum()]
    for row in like[1:]:
        alpha = (alphas[-1] @ model.transmat) * row
        alphas.append(alpha / alpha.sum())
    np.testing.assert_allclose(model.filter(x), np.array(alphas), atol=1e-12)
    # a → a is impossible, so the second segment must be b whatever its emission says
    assert model.filter(x)[1, 1] == pytest.approx(1.0)
    hmm = model._hmm()
    _, states = hmm.decode(x)
    assert states.tolist()[:2] == [0, 1]


def test_model_round_trip_and_corruption(tmp_path: Path, supervised) -> None:
    path = supervised.save(tmp_path / "m.json")
    back = load_model(path)
    np.testing.assert_array_equal(back.transmat, supervised.transmat)
    assert back.labels == supervised.labels
    document = json.loads(path.read_text())
    cases = {
        "schema": ({**document, "schema": "sotseq/sequence-model/v0"}, "unsupported"),
        "rows": (
            {**document, "transmat": (np.array(document["transmat"]) * 2).tolist()},
            "sum to 1",
        ),
        "shape": ({**document, "means": document["means"][:-1]}, "shape"),
        "nan": ({**document, "covariances": [[[float("nan")] * 6] * 6] * 6}, "NaN"),
        "not definite": ({**document, "covariances": [[[0.0] * 6] * 6] * 6}, "positive definite"),
        "missing": ({k: v for k, v in document.items() if k != "labels"}, "malformed"),
    }
    for name, (bad, message) in cases.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(bad))
        with pytest.raises(ModelFileError, match=message):
            load_model(tmp_path / f"{name}.json")
    (tmp_path / "garbage.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="cannot read"):
        load_model(tmp_path / "garbage.json")
    with pytest.raises(ModelFileError, match="does not exist"):
        load_model(tmp_path / "absent.json")
    with pytest.raises(ModelFileError, match="invalid model name"):
        resolve_model("..")
    with pytest.raises(ModelFileError, match=r"unknown model 'nope'; known: .*boxing-talos"):
        resolve_model("nope")


def test_model_for_another_robot_is_refused(boxing, supervised) -> None:
    from dataclasses import replace

    other = replace(supervised, robot="romeo")
    with pytest.raises(ModelMismatchError, match="romeo"):
        other.decode(boxing[0][1])


def test_shipped_model_loads_and_decodes(boxing) -> None:
    model = load_model(resolve_model("boxing-talos"))
    assert model.supervised and set(model.labels) == set(BOXING_LABELS)
    motion, segmentation = boxing[0]
    accuracy = frame_accuracy(model.decode(segmentation).frame_labels(), frame_truth(motion))
    assert accuracy >= 0.95


def test_metrics_against_hand_computed_values() -> None:
    assert frame_accuracy(["a", "a", "b", "b"], ["a", "b", "b", "b"]) == 0.75
    assert edit_score(["a", "b", "c"], ["a", "c"]) == pytest.approx(100 * (1 - 1 / 3))
    assert edit_score(["a", "b"], ["a", "b"]) == 100.0
    assert boundary_f1([1.0, 2.05], [1.02, 3.0], 0.1) == pytest.approx(0.5)
    assert boundary_f1([], []) == 1.0
    assert f1_at_iou([(0, 1, "a"), (1, 2, "b")], [(0, 1.1, "a"), (1.1, 2, "a")]) == pytest.approx(
        0.5
    )
    true = np.array([[0.2, 0.8], [0.6, 0.4]])
    learned = np.array([[0.4, 0.6], [0.75, 0.25]])  # states swapped: s0 is "y"
    assignment = match_states(["s0", "s1", "s0"], ["y", "x", "y"], ["s0", "s1"], ["x", "y"])
    assert assignment == {"s0": "y", "s1": "x"}
    error = matched_transition_error(learned, true, ["s0", "s1"], ["x", "y"], assignment)
    assert error == pytest.approx(
        max(abs(0.25 - 0.2), abs(0.75 - 0.8), abs(0.6 - 0.6), abs(0.4 - 0.4))
    )


@pytest.mark.slow
def test_shipped_model_on_20_held_out_motions() -> None:
    """The issue's bar: frame accuracy ≥ 95 %, edit ≥ 95, boundary F1 (±0.1 s) ≥ 0.9."""
    model = load_model(resolve_model("boxing-talos"))
    accuracies, edits, f1s = [], [], []
    for seed in range(20):
        motion = generate("boxing", seed=seed, noise=1e-3).motion
        decoded = model.decode(segment_motion(motion))
        accuracies.append(frame_accuracy(decoded.frame_labels(), frame_truth(motion)))
        edits.append(
            edit_score(
                [s.label for s in decoded.segments], [s["label"] for s in motion.truth["segments"]]
            )
        )
        f1s.append(boundary_f1(decoded.boundaries, true_boundaries(motion)))
    error = matched_transition_error(
        model.transmat, BOXING_TRANSITIONS, model.labels, BOXING_LABELS
    )
    print(
        f"frame accuracy {np.mean(accuracies):.4f}, edit {np.mean(edits):.2f}, "
        f"boundary F1 {np.mean(f1s):.4f}, max |P - P_true| {error:.3f}"
    )
    assert np.mean(accuracies) >= 0.95 and np.mean(edits) >= 95 and np.mean(f1s) >= 0.9


@pytest.mark.parametrize("seed", TEST_SEEDS)
def test_online_labels_are_decided_within_0_3_s(boxing, seed: int) -> None:
    from sotseq.reports.evaluation import online_figures
    from sotseq.sequences.segmentation import online_decisions

    motion, _ = boxing[seed]
    model = load_model(resolve_model("boxing-talos"))
    decisions = online_decisions(model, motion)
    latencies, accuracy = online_figures(
        decisions, motion.truth["segments"], motion.n_frames, motion.dt
    )
    print(f"seed {seed}: latencies {np.round(latencies, 3)}, online frame accuracy {accuracy:.3f}")
    assert np.mean(np.array(latencies) <= 0.3) >= 0.9
    assert accuracy >= 0.9
    assert all(d.decided_at > d.t_start for d in decisions)


def test_causal_boundaries_match_offline_ones(boxing) -> None:
    motion, _ = boxing[1]
    context = prepare_identification(motion)
    offline = detect_boundaries(context)
    online = detect_boundaries(context, causal=True)
    np.testing.assert_array_equal(online, offline)


def test_particle_filter_tracks_instances(boxing) -> None:
    from sotseq.sequences.particle_filter import InstanceParticleFilter

    motion, _ = boxing[1]
    model = load_model(resolve_model("boxing-talos"))
    context = prepare_identification(motion)
    result = InstanceParticleFilter(model, seed=0).track(context)
    again = InstanceParticleFilter(model, seed=0).track(context)
    np.testing.assert_array_equal(result.posteriors, again.posteriors)  # seeded
    np.testing.assert_allclose(result.posteriors.sum(axis=1), 1.0)
    labels = result.map_labels()
    expected = frame_truth(motion)
    accuracy = frame_accuracy(labels, expected)
    latencies = []
    for segment in motion.truth["segments"][1:]:
        first = round(segment["t_start"] / motion.dt)
        hit = next(
            (k for k in range(first, motion.n_frames) if labels[k] == segment["label"]), None
        )
        latencies.append(np.inf if hit is None else (hit - first) * motion.dt)
    print(f"particle filter: frame accuracy {accuracy:.3f}, latencies {np.round(latencies, 3)}")
    # every new instance is picked up fast; holding it is the filter's weak point (README)
    assert np.mean(np.array(latencies) <= 0.3) >= 0.9
    assert accuracy >= 0.7
