"""Sequence figures on the boxing scenario (DESIGN §5), measured in one run.

Trains on ``--train`` demonstrations (seeds 1000…, σ = 1e-3 rad, 6–10 s) supervised and
unsupervised, tests on ``--test`` held-out motions (seeds 0…), and reports frame accuracy,
segmental edit score, boundary F1 (±0.1 s), F1 at IoU 0.5, the learned transition matrices'
max error against the generator's (states matched by the Hungarian method for the
unsupervised model), the same error for the matrix counted from the *true* labels of the
training demonstrations (the sampling limit of the data), the training time, and the
segmentation real-time factor, and the online figures: each segment labelled by the forward
filter from its first 0.2 s (latency of the decision after each true boundary, frame accuracy
of the online labels), and the particle filter's per-frame labels (frame accuracy, latency
until the MAP label is the new instance's).

    python benchmarks/sequences.py [--train 50] [--test 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time

import numpy as np

from sotseq.identification import prepare_identification
from sotseq.reports.evaluation import (
    boundary_f1,
    edit_score,
    f1_at_iou,
    frame_accuracy,
    match_states,
    matched_transition_error,
    online_figures,
    truth_frame_labels,
)
from sotseq.sequences.particle_filter import InstanceParticleFilter
from sotseq.sequences.segmentation import online_decisions, segment_motion
from sotseq.sequences.sequence_model import train_supervised, train_unsupervised, truth_labels
from sotseq.simulation.scenarios import BOXING_LABELS, BOXING_TRANSITIONS, generate


def frame_truth(motion) -> list[str | None]:
    return truth_frame_labels(motion.truth["segments"], motion.n_frames, motion.dt)


def counted_truth_matrix(motions) -> np.ndarray:
    index = {label: i for i, label in enumerate(BOXING_LABELS)}
    counts = np.zeros((len(BOXING_LABELS),) * 2)
    for motion in motions:
        labels = [s["label"] for s in motion.truth["segments"]]
        for a, b in itertools.pairwise(labels):
            counts[index[a], index[b]] += 1
    return counts / np.maximum(counts.sum(axis=1, keepdims=True), 1)


def scores(model, tests, mapping=None) -> dict[str, float]:
    rename = (lambda x: mapping.get(x, x)) if mapping else (lambda x: x)
    out: dict[str, list[float]] = {"frame": [], "edit": [], "boundary": [], "iou": []}
    for motion, segmentation in tests:
        decoded = model.decode(segmentation)
        truth = motion.truth["segments"]
        out["frame"].append(
            frame_accuracy([rename(x) for x in decoded.frame_labels()], frame_truth(motion))
        )
        out["edit"].append(
            edit_score([rename(s.label) for s in decoded.segments], [s["label"] for s in truth])
        )
        out["boundary"].append(
            boundary_f1(decoded.boundaries, [s["t_start"] for s in truth[1:]], 0.1)
        )
        out["iou"].append(
            f1_at_iou(
                [(s.t_start, s.t_end, rename(s.label)) for s in decoded.segments],
                [(s["t_start"], s["t_end"], s["label"]) for s in truth],
            )
        )
    return {key: float(np.mean(values)) for key, values in out.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=int, default=50)
    parser.add_argument("--test", type=int, default=20)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()

    train_motions = [generate("boxing", 1000 + i, noise=1e-3).motion for i in range(args.train)]
    test_motions = [generate("boxing", i, noise=1e-3).motion for i in range(args.test)]
    start = time.perf_counter()
    train = [segment_motion(m) for m in train_motions]
    labels = [truth_labels(g, m.truth) for g, m in zip(train, train_motions, strict=True)]
    supervised = train_supervised(train, labels, BOXING_LABELS)
    train_seconds = time.perf_counter() - start
    start = time.perf_counter()
    unsupervised = train_unsupervised(train, len(BOXING_LABELS), seed=0)
    unsupervised_seconds = time.perf_counter() - start
    start = time.perf_counter()
    tests = [(m, segment_motion(m)) for m in test_motions]
    segment_seconds = time.perf_counter() - start
    duration = sum(m.duration for m in test_motions)

    latencies, online_accuracy = [], []
    start = time.perf_counter()
    for motion in test_motions:
        decisions = online_decisions(supervised, motion)
        found, accuracy = online_figures(
            decisions, motion.truth["segments"], motion.n_frames, motion.dt
        )
        latencies += found
        online_accuracy.append(accuracy)
    online_seconds = time.perf_counter() - start
    tracked_accuracy, tracked_latency = [], []
    start = time.perf_counter()
    for motion, _ in tests:
        context = prepare_identification(motion)
        tracked = InstanceParticleFilter(supervised, seed=0).track(context).map_labels()
        tracked_accuracy.append(frame_accuracy(tracked, frame_truth(motion)))
        for segment in motion.truth["segments"][1:]:
            first = round(segment["t_start"] / motion.dt)
            hit = next(
                (k for k in range(first, motion.n_frames) if tracked[k] == segment["label"]), None
            )
            tracked_latency.append((hit - first) * motion.dt if hit is not None else np.inf)
    tracking_seconds = time.perf_counter() - start
    decoded = [s.label for g in train for s in unsupervised.decode(g).segments]
    flat = [x for sequence in labels for x in sequence]
    mapping = match_states(decoded, flat, unsupervised.labels, BOXING_LABELS)
    figures = {
        "train_demonstrations": args.train,
        "test_motions": args.test,
        "supervised": scores(supervised, tests),
        "unsupervised": scores(unsupervised, tests, mapping),
        "transition_error_supervised": matched_transition_error(
            supervised.transmat, BOXING_TRANSITIONS, supervised.labels, BOXING_LABELS
        ),
        "transition_error_unsupervised": matched_transition_error(
            unsupervised.transmat, BOXING_TRANSITIONS, unsupervised.labels, BOXING_LABELS, mapping
        ),
        "transition_error_of_true_label_counts": float(
            np.max(np.abs(counted_truth_matrix(train_motions) - BOXING_TRANSITIONS))
        ),
        "supervised_training_s (segment + count)": train_seconds,
        "unsupervised_em_s": unsupervised_seconds,
        "segmentation_real_time_factor": duration / segment_seconds,
        "online_median_latency_s": float(np.median(latencies)),
        "online_share_decided_within_0.3s": float(np.mean(np.array(latencies) <= 0.3)),
        "online_frame_accuracy": float(np.mean(online_accuracy)),
        "online_real_time_factor": duration / online_seconds,
        "particle_filter_frame_accuracy": float(np.mean(tracked_accuracy)),
        "particle_filter_median_latency_s": float(np.median(tracked_latency)),
        "particle_filter_share_within_0.3s": float(np.mean(np.array(tracked_latency) <= 0.3)),
        "particle_filter_real_time_factor (with its sweep)": duration / tracking_seconds,
    }
    print(json.dumps(figures, indent=2))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(figures, handle, indent=2)


if __name__ == "__main__":
    main()
