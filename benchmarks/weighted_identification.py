"""Weighted-task identification (the velocities a weighted IK predicts) against the truth of
weighted-IK scenarios.

For each scenario and noise level, seeds 0…n−1: exact-set accuracy, median relative errors of
the weights (relative to the posture regulariser's) and gains, median target error, and the
time of the weighted identification over the strict-priority identification of the same
motion (issue 13's bar: at most 2×), both on a context prepared once with the default
settings (0.1 s velocity window). A gaze's target error is the angle [rad] between the
directions from the head to the recognised and the true points (its distance is weakly
determined), the others' a distance [m].

    python benchmarks/weighted_identification.py [--n 20] [--scenarios qp-right-hand ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sotseq.identification import identify_window, prepare_identification
from sotseq.identification.weighted import identify_weighted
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
        start = time.perf_counter()
        stack = identify_weighted(context, motion.contacts)
        weighted = time.perf_counter() - start
        start = time.perf_counter()
        identify_window(context, contacts=motion.contacts)
        ratios.append(weighted / (time.perf_counter() - start))
        exact.append(set(stack.names) == set(truth))
        reference = truth["posture"]["weight"]
        for task in stack.tasks:
            if task.name not in truth:
                continue
            expected = truth[task.name]
            gains.append(abs(task.gain / expected["gain"] - 1.0))
            if task.name != "posture":
                weights.append(abs(task.weight / (expected["weight"] / reference) - 1.0))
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
                f"| {scenario} | {noise:g} | {row['exact']:.2f} | {row['weight']:.2g} "
                f"| {row['gain']:.2g} | {row['target']:.2g} | {row['gaze']:.2g} "
                f"| {row['time']:.2f}× |"
            )


if __name__ == "__main__":
    main()
