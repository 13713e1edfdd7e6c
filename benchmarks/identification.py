"""Identification speed against the kinematics floor, as ratios measured in one run (DESIGN §5).

The floor is written here, independent of the library: a plain pinocchio loop over the frames
computing what every candidate of the library needs — ``computeJointJacobians``,
``updateFramePlacements``, the CoM and its Jacobian, one ``getFrameJacobian`` per frame the
library names. For each motion length (the ``scale`` test at 200 Hz, σ = 1e-3 rad: its tasks
converge in the first seconds, then the robot stands still) it reports, measured in the same
run, medians of ``--repeat`` calls:

- sweep / floor: ``sweep_kinematics`` over the library (features, Jacobians, extras);
- identification / floor and the real-time factor, per model family: the strict-priority
  stack (``auto``, which keeps the exponential stack when it explains the motion), the
  second-order and minimum-jerk stacks, and the weighted-QP identifier;
- where the strict identification's time goes (velocity estimate; all the preparation:
  velocity, sweep and noise draws; selection and fits on the identified span);
- time per frame, and the peak memory per frame of the strict identification (tracemalloc,
  a separate call: numpy reports its buffers to it), with the recognised tasks.

    python benchmarks/identification.py [--frames 1000 10000] [--repeat 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from timing import median_seconds

import sotseq
from sotseq.identification import IdentificationSettings, identify_weighted
from sotseq.identification.context import prepare_identification
from sotseq.identification.identify import identify_window
from sotseq.identification.velocity import estimate_velocity
from sotseq.robots.candidates import load_candidates
from sotseq.robots.kinematics import sweep_kinematics

RATE = 200.0  # [Hz]
FAMILIES = ("strict", "second-order", "minimum-jerk", "weighted")


def plain_pinocchio_loop(robot: Any, q: np.ndarray, frames: list[int]) -> None:
    """The floor: what every candidate needs, computed by pinocchio frame by frame."""
    model, data = robot.model, robot.model.createData()
    world = pin.LOCAL_WORLD_ALIGNED
    for configuration in q:
        pin.computeJointJacobians(model, data, configuration)
        pin.updateFramePlacements(model, data)
        pin.jacobianCenterOfMass(model, data, configuration, False)
        for frame in frames:
            pin.getFrameJacobian(model, data, frame, world)


def _identifier(family: str, motion: sotseq.Motion) -> Callable[[], object]:
    if family == "weighted":
        return lambda: identify_weighted(prepare_identification(motion), motion.contacts)
    model = {"strict": "auto"}.get(family, family)
    settings = IdentificationSettings(model=model)
    return lambda: sotseq.identify_stack(motion, settings=settings)


def peak_bytes(function: Callable[[], object]) -> tuple[int, object]:
    """Peak traced memory [B] above what was allocated before, and the result."""
    tracemalloc.start()
    try:
        result = function()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak, result


def measure(n_frames: int, repeat: int, families: list[str]) -> dict[str, Any]:
    motion = sotseq.generate("scale", seed=0, noise=1e-3, duration=n_frames / RATE).motion
    robot = sotseq.load_robot(motion.robot)
    library = load_candidates(robot)
    frames = sorted({f for task in library for f in task.frames})
    floor = median_seconds(lambda: plain_pinocchio_loop(robot, motion.q, frames), repeat)
    sweep = median_seconds(lambda: sweep_kinematics(robot, motion, library), repeat)
    row: dict[str, Any] = {
        "frames": motion.n_frames,
        "duration_s": motion.duration,
        "floor_s": floor,
        "sweep_s": sweep,
        "sweep_over_floor": sweep / floor,
    }
    for family in families:
        seconds = median_seconds(_identifier(family, motion), repeat)
        row[family] = {
            "identify_s": seconds,
            "over_floor": seconds / floor,
            "real_time_factor": motion.duration / seconds,
            "ms_per_frame": 1e3 * seconds / motion.n_frames,
        }
    context = prepare_identification(motion, moving_only=True)
    span = context.span
    row["stages_s"] = {
        "velocity": median_seconds(lambda: estimate_velocity(robot, motion), repeat),
        "prepare (velocity, noise draws, sweep of the moving span)": median_seconds(
            lambda: prepare_identification(motion, moving_only=True), repeat
        ),
        "selection and fits (strict)": median_seconds(
            lambda: identify_window(context, *span, contacts=motion.contacts), repeat
        ),
    }
    row["span_frames"] = span[1] - span[0]
    peak, stack = peak_bytes(_identifier("strict", motion))
    row["strict_peak_bytes_per_frame"] = peak / motion.n_frames
    row["strict_recognised"] = list(stack.names)  # type: ignore[attr-defined]
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[1000, 10000])
    parser.add_argument("--repeat", type=int, default=5, help="calls per median (1 above 20 k)")
    parser.add_argument("--families", nargs="+", choices=FAMILIES, default=list(FAMILIES))
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    for n_frames in args.frames:
        repeat = args.repeat if n_frames <= 20_000 else 1
        row = measure(n_frames, repeat, args.families)
        rows.append(row)
        print(
            f"{row['frames']} frames ({row['duration_s']:.0f} s): floor {row['floor_s']:.4f} s, "
            f"sweep {row['sweep_s']:.4f} s ({row['sweep_over_floor']:.2f}× floor); "
            f"strict peak {row['strict_peak_bytes_per_frame'] / 1024:.1f} KiB/frame, "
            f"recognised {row['strict_recognised']}"
        )
        print(f"  identified span: {row['span_frames']} frames; stages:")
        for stage, seconds in row["stages_s"].items():
            print(f"    {stage}: {seconds:.4f} s")
        for family in args.families:
            f = row[family]
            print(
                f"  {family:>13}: {f['identify_s']:.4f} s = {f['over_floor']:.2f}× floor, "
                f"{f['real_time_factor']:.0f}× real time, {f['ms_per_frame']:.4f} ms/frame"
            )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(rows, handle, indent=2)


if __name__ == "__main__":
    main()
