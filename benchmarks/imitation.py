"""Imitation figures (issue 16): robot to robot on reach-task, scale and boxing, seeds 0…n−1.

For each teacher → imitator pair and scenario, each seed's teacher motion is recognised by the
project (``recognise``: the stack, or the segments when there are several), imitated
(``imitate``, default mapping) and reported (``imitation_report``); then the imitator's motion
is recognised again (the round trip). The scenarios are Talos's; a G1 teacher's motion is the
Talos scenario run on G1 from its ground truth (the truth's stacks as a segments document,
imitated), so that its stacks are known too.

Figures per row:

- ``reached``: share of the tasks the teacher itself brought within 2 cm, measured on the
  imitator's body (its error at the segment's end times the mapping's arm or stature ratio,
  ``teacher_error_scaled``: a teacher 1.8 cm short, carried 1.5× larger, is 2.7 cm short on
  the imitator), that the imitator reached within 2 cm or reported clipped;
- ``rates``: share of the tasks whose convergence rate (ln 2 over the error's half time) is
  within 10 % of the teacher's, among those where both could be measured;
- ``limit frames``: frames beyond a joint position limit, over all motions (the bar: 0);
- ``balance``: motions whose CoM stayed over the soles on the ground on every frame;
- ``errors``: motions the imitation refused or could not run (each one's message in the
  JSON);
- ``round trip``: share of segments whose recognised task set on the imitator equals the
  teacher's (segments matched by their overlap in time), and the edit score of the two
  sequences of task sets (boxing: the label sequence, robot-agnostic).

    python benchmarks/imitation.py [--n 20] [--pairs talos:g1 talos:romeo g1:talos]
        [--scenarios reach-task scale boxing] [--workers 2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from sotseq.errors import SotseqError
from sotseq.identification import Stack
from sotseq.imitation import imitate, imitation_report, recognise
from sotseq.imitation.plan import truth_document
from sotseq.motion import Motion
from sotseq.reports.evaluation import edit_score
from sotseq.sequences.segmentation import Segmentation
from sotseq.simulation.scenarios import generate
from sotseq.threads import single_blas_thread

PAIRS = ("talos:g1", "talos:romeo", "g1:talos")
SCENARIOS = ("reach-task", "scale", "boxing")
TEACHER_REACHED = 0.02  # [m or rad] a task the teacher itself brought this close


def teacher_motion(robot: str, scenario: str, seed: int) -> Motion:
    """The scenario's motion on ``robot`` (Talos's own, or imitated from its truth)."""
    motion = generate(scenario, seed=seed).motion
    if robot == "talos":
        return motion
    return imitate(truth_document(motion), motion, robot).motion


def _windows(source: Stack | Segmentation) -> list[tuple[float, float, frozenset[str]]]:
    stacks = source.segments if isinstance(source, Segmentation) else None
    if stacks is None:
        assert isinstance(source, Stack)
        return [(source.t_start, source.t_end, frozenset(source.names))]
    return [(s.t_start, s.t_end, frozenset(s.stack.names)) for s in stacks]


def _matched_sets(
    teacher: list[tuple[float, float, frozenset[str]]],
    imitator: list[tuple[float, float, frozenset[str]]],
) -> list[bool]:
    """Per teacher segment, whether the imitator's segment overlapping it most has its set."""
    matches = []
    for start, end, names in teacher:
        overlaps = [min(end, b) - max(start, a) for a, b, _ in imitator]
        best = int(np.argmax(overlaps))
        matches.append(imitator[best][2] == names)
    return matches


def run_case(pair: str, scenario: str, seed: int) -> dict[str, Any]:
    """One seed's figures, or the error that stopped it (counted as a failure)."""
    try:
        return _case(pair, scenario, seed)
    except SotseqError as exc:
        return {"pair": pair, "scenario": scenario, "seed": seed, "error": str(exc)}


@single_blas_thread
def _case(pair: str, scenario: str, seed: int) -> dict[str, Any]:
    teacher_robot, imitator_robot = pair.split(":")
    started = time.perf_counter()
    teacher = teacher_motion(teacher_robot, scenario, seed)
    source = recognise(teacher)
    imitation = imitate(source, teacher, imitator_robot)
    report = imitation_report(imitation)
    again = recognise(imitation.motion, "segments" if isinstance(source, Segmentation) else "stack")
    tasks = [t for s in report["segments"] for t in s["tasks"]]
    shown = [t for t in tasks if t["teacher_error_scaled"] <= TEACHER_REACHED]
    ratios = [t["rate_ratio"] for t in tasks if t["rate_ratio"] is not None]
    theirs, ours = _windows(source), _windows(again)
    sequence = [",".join(sorted(w[2])) for w in theirs]
    imitated = [",".join(sorted(w[2])) for w in ours]
    return {
        "pair": pair,
        "scenario": scenario,
        "seed": seed,
        "shown": len(shown),
        "reached": sum(t["reached"] or t["clipped"] > 0 for t in shown),
        "clipped": sum(t["clipped"] > 0 for t in tasks),
        "rates": len(ratios),
        "rates_within": sum(abs(r - 1.0) <= 0.1 for r in ratios),
        "limit_frames": report["limits"]["position_violations"],
        "velocity_frames": report["limits"]["velocity_limited_frames"],
        "balance": bool(report["balance"].get("kept", False)),
        "sets": _matched_sets(theirs, ours),
        "edit": edit_score(imitated, sequence),
        "seconds": time.perf_counter() - started,
    }


def _row(every: list[dict[str, Any]]) -> dict[str, Any]:
    cases = [c for c in every if "error" not in c]
    if not cases:
        return {"motions": len(every), "errors": len(every)}
    shown = sum(c["shown"] for c in cases)
    rates = sum(c["rates"] for c in cases)
    sets = [m for c in cases for m in c["sets"]]
    return {
        "motions": len(every),
        "errors": len(every) - len(cases),
        "reached": sum(c["reached"] for c in cases) / shown if shown else float("nan"),
        "clipped": sum(c["clipped"] for c in cases),
        "rates": sum(c["rates_within"] for c in cases) / rates if rates else float("nan"),
        "limit_frames": sum(c["limit_frames"] for c in cases),
        "velocity_frames": sum(c["velocity_frames"] for c in cases),
        "balance": sum(c["balance"] for c in cases) / len(cases),
        "round_trip_sets": float(np.mean(sets)),
        "round_trip_edit": float(np.mean([c["edit"] for c in cases])),
        "seconds_per_motion": float(np.mean([c["seconds"] for c in cases])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=20, help="seeds 0…n−1")
    parser.add_argument("--pairs", nargs="+", default=list(PAIRS))
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    jobs = [(p, s, seed) for p in args.pairs for s in args.scenarios for seed in range(args.n)]
    with ProcessPoolExecutor(args.workers) as pool:
        cases = list(pool.map(run_case, *zip(*jobs, strict=True)))
    rows = {}
    print(
        f"{'pair':<12} {'scenario':<11} {'reached':>8} {'clipped':>7} {'rates':>6} "
        f"{'limits':>6} {'balance':>7} {'sets':>6} {'edit':>6} {'s/motion':>8} {'errors':>6}"
    )
    for pair in args.pairs:
        for scenario in args.scenarios:
            row = _row([c for c in cases if c["pair"] == pair and c["scenario"] == scenario])
            rows[f"{pair} {scenario}"] = row
            if "reached" not in row:
                print(f"{pair:<12} {scenario:<11} every motion failed ({row['errors']})")
                continue
            print(
                f"{pair:<12} {scenario:<11} {row['reached']:>8.3f} {row['clipped']:>7d} "
                f"{row['rates']:>6.3f} {row['limit_frames']:>6d} {row['balance']:>7.2f} "
                f"{row['round_trip_sets']:>6.3f} {row['round_trip_edit']:>6.1f} "
                f"{row['seconds_per_motion']:>8.1f} {row['errors']:>6d}"
            )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"rows": rows, "cases": cases}, handle, indent=1)


if __name__ == "__main__":
    main()
