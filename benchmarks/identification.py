"""Identification speed, as ratios measured in one run (DESIGN §5).

A 5 s, 200 Hz scale-test motion (σ = 1e-3 rad) is identified ``--repeat`` times; so is the bare
kinematics sweep of the same motion (features and Jacobians of every candidate at every frame:
the floor no implementation avoids). Reported: median times, their ratio, the real-time factor
(motion duration / identification time), and where the identification time goes.

    python benchmarks/identification.py [--repeat 7] [--duration 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json

from timing import median_seconds

import sotseq
from sotseq.identification import identify_window, prepare_identification
from sotseq.identification.velocity import estimate_velocity
from sotseq.robots.candidates import load_candidates
from sotseq.robots.kinematics import sweep_kinematics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--duration", type=float, default=5.0, help="[s]")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()

    motion = sotseq.generate("scale", seed=0, noise=1e-3, duration=args.duration).motion
    robot = sotseq.load_robot(motion.robot)
    library = load_candidates(robot)
    contacts = motion.contacts

    sweep = median_seconds(lambda: sweep_kinematics(robot, motion, library), args.repeat)
    identify = median_seconds(lambda: sotseq.identify_stack(motion), args.repeat)
    velocity = median_seconds(lambda: estimate_velocity(robot, motion), args.repeat)
    context = prepare_identification(motion)
    selection = median_seconds(lambda: identify_window(context, contacts=contacts), args.repeat)
    stack = identify_window(context, contacts=contacts)

    figures = {
        "frames": motion.n_frames,
        "duration_s": motion.duration,
        "candidates": len(library),
        "recognised": stack.names,
        "sweep_s": sweep,
        "identify_s": identify,
        "identify_over_sweep": identify / sweep,
        "real_time_factor": motion.duration / identify,
        "velocity_estimate_s": velocity,
        "selection_and_fitting_s": selection,
    }
    for key, value in figures.items():
        print(f"{key:>26}: {value:.4g}" if isinstance(value, float) else f"{key:>26}: {value}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(figures, handle, indent=2)


if __name__ == "__main__":
    main()
