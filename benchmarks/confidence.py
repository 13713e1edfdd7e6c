"""Does a stack's confidence mean something? (issue 13's bar, measured over every row.)

Identifies seeds 0…n−1 of each scenario at each noise level (``sotseq evaluate``'s runs, no
replay) and pools the stacks:

- of the stacks with confidence ≥ 0.9, the share whose task set is exact (bar: ≥ 0.9);
- of the stacks whose set is wrong, the share with confidence < 0.5 (bar: ≥ 0.8);

with the same two figures per row, so one can see where confidence lies.

    python benchmarks/confidence.py [--n 20] [--scenarios reach-task pink-right-hand ...]
"""

from __future__ import annotations

import argparse
import importlib.util

import numpy as np

from sotseq.reports.evaluation import MotionResult, evaluate_identification

STRICT = ["reach-no-task", "reach-task", "scale", "minjerk-reach", "pd-reach"]
WEIGHTED = ["qp-right-hand", "qp-both-hands", "qp-hands-gaze-com"]
PINK = ["pink-right-hand", "pink-both-hands", "pink-hands-gaze-com"]
NOISES = (0.0, 1e-3)
CONFIDENT, DOUBTFUL = 0.9, 0.5


def calibration(results: list[MotionResult]) -> tuple[float, int, float, int]:
    """(share exact among confident, confident count, share doubtful among wrong, wrong count);
    nan where a count is 0."""
    confident = [r for r in results if r.confidence >= CONFIDENT]
    wrong = [r for r in results if not r.exact]
    exact_share = float(np.mean([r.exact for r in confident])) if confident else float("nan")
    doubtful = float(np.mean([r.confidence < DOUBTFUL for r in wrong])) if wrong else float("nan")
    return exact_share, len(confident), doubtful, len(wrong)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20, help="seeds per scenario and noise")
    parser.add_argument("--scenarios", nargs="*", default=None)
    args = parser.parse_args()
    scenarios = args.scenarios or [
        *STRICT, *WEIGHTED, *(PINK if importlib.util.find_spec("pink") else [])
    ]  # fmt: skip
    pooled: list[MotionResult] = []
    print("| scenario | σ [rad] | exact | confident: exact share (n) | wrong: doubtful share (n) |")
    print("|---|---|---|---|---|")
    for scenario in scenarios:
        for noise in NOISES:
            report = evaluate_identification(scenario, count=args.n, noise=noise, replay=False)
            results = list(report.results)
            pooled.extend(results)
            exact_share, confident, doubtful, wrong = calibration(results)
            print(
                f"| {scenario} | {noise:g} | {report.exact_accuracy:.2f} | "
                f"{exact_share:.2f} ({confident}) | {doubtful:.2f} ({wrong}) |",
                flush=True,
            )
    exact_share, confident, doubtful, wrong = calibration(pooled)
    print(
        f"| all | | {np.mean([r.exact for r in pooled]):.2f} | {exact_share:.2f} ({confident}) "
        f"| {doubtful:.2f} ({wrong}) |"
    )


if __name__ == "__main__":
    main()
