"""Weighted-task identification (the velocities a weighted IK predicts) against the truth of
weighted-IK scenarios.

For each scenario and noise level, seeds 0…n−1: exact-set accuracy, median relative errors of
the weights (relative to the posture regulariser's; those the stack reports, their count in
brackets) and gains, median target error, and the time of the weighted identification over
the strict-priority identification of the same window (issue 13's bar: at most 2×), both
through ``identify_window`` on a context prepared once with the default settings (0.1 s
velocity window), ``family="weighted-qp"`` against ``family="strict-priority"``. The
weighted fit starts from the strict stack's tasks, so its time includes the strict
identification. A gaze's target error is the angle [rad] between the directions from the
head to the recognised and the true points (its distance is weakly determined), the others'
a distance [m].

    python benchmarks/weighted_identification.py [--n 20] [--scenarios qp-right-hand ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from sotseq.identification import identify_window, prepare_identification
from sotseq.simulation.scenarios import generate

SCENARIOS = [
    "qp-right-hand",
    "qp-both-hands",
    "qp-hands-gaze-com",
    "pink-right-hand",
    "pink-both-hands",
    "pink-hands-gaze-com",
]


def measure(scenario: str, noise: float, seeds: range) -> dict[str, float]:
    exact, weights, gains, targets, angles, ratios = [], [], [], [], [], []
    for seed in seeds:
        motion = generate(scenario, seed=seed, noise=noise).motion
        assert motion.truth is not None
        truth = {t["name"]: t for t in motion.truth["segments"][0]["tasks"] if not t["held"]}
        context = prepare_identification(motion)
        timed = {}
        for family in ("weighted-qp", "strict-priority"):
            settings = dataclasses.replace(context.settings, family=family)
            start = time.perf_counter()
            timed[family] = identify_window(
                dataclasses.replace(context, settings=settings), contacts=motion.contacts
            )
            timed[family + " s"] = time.perf_counter() - start
        stack = timed["weighted-qp"]
        ratios.append(timed["weighted-qp s"] / timed["strict-priority s"])
        exact.append(set(stack.names) == set(truth))
        reference = truth["posture"]["weight"]
        for task in stack.tasks:
            if task.name not in truth:
                continue
            expected = truth[task.name]
            gains.append(abs(task.gain / expected["gain"] - 1.0))
            if task.name != "posture" and "weight" not in task.unidentifiable:
                weights.append(abs(task.weight / (expected["weight"] / reference) - 1.0))
            if task.name != "posture":
                truth_target = np.array(expected["target"])
                if task.kind == "gaze":
                    origin = context.sweep.extras[task.name]["origin"][-1]
                    angles.append(_angle(task.target - origin, truth_target - origin))
                else:
                    targets.append(float(np.linalg.norm(task.target - truth_target)))
    median = lambda values: float(np.median(values)) if values else float("nan")  # noqa: E731
    return {
        "exact": float(np.mean(exact)),
        "weight": median(weights),
        "weights": len(weights),
        "gain": median(gains),
        "target": median(targets),
        "gaze": median(angles),
        "time": median(ratios),
    }


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    cosine = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.arccos(np.clip(cosine, -1.0, 1.0)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--scenarios", nargs="+", default=SCENARIOS)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 1e-3])
    args = parser.parse_args()
    print(
        "| scenario | σ [rad] | exact set | median weight error | median gain error "
        "| median target error [m] | median gaze error [rad] | time / strict |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for scenario in args.scenarios:
        for noise in args.noise:
            row = measure(scenario, noise, range(args.n))
            print(
                f"| {scenario} | {noise:g} | {row['exact']:.2f} "
                f"| {row['weight']:.2g} ({row['weights']}) | {row['gain']:.2g} "
                f"| {row['target']:.2g} | {row['gaze']:.2g} "
                f"| {row['time']:.2f}× |"
            )


if __name__ == "__main__":
    main()
