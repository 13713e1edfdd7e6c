"""The ``sotseq`` command line: a thin layer over the library.

Library errors (:class:`~sotseq.errors.SotseqError`) become one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from rich.console import Console
from rich.table import Table

from sotseq import __version__
from sotseq.candidates import load_candidates
from sotseq.errors import CandidateLibraryError, SotseqError
from sotseq.kinematics import sweep_kinematics
from sotseq.motion_io import read_motion, write_motion
from sotseq.plotting import plot_task_trajectories
from sotseq.robots import known_robots, load_robot
from sotseq.scenarios import DEFAULT_NOISE, SCENARIOS, generate

EXIT_ERROR = 2
console = Console()


def _cmd_robots(args: argparse.Namespace) -> int:
    table = Table(title="robots")
    for column in ("name", "nq", "nv", "contacts", "candidates"):
        table.add_column(column)
    for name in known_robots():
        robot = load_robot(name)
        try:
            candidates = ", ".join(load_candidates(robot).names)
        except CandidateLibraryError:
            candidates = "-"
        table.add_row(
            name, str(robot.nq), str(robot.nv), ", ".join(robot.default_contacts), candidates
        )
    console.print(table)
    return 0


def _numbered(path: Path, index: int, count: int) -> Path:
    if count == 1:
        return path
    return path.with_name(f"{path.stem}_{index:03d}{path.suffix}")


def _cmd_simulate(args: argparse.Namespace) -> int:
    noise = DEFAULT_NOISE if args.noisy and args.noise is None else (args.noise or 0.0)
    if args.count < 1:
        raise SotseqError(f"--count must be ≥ 1, got {args.count}")
    output = Path(args.output)
    for i in range(args.count):
        seed = args.seed + i
        simulation = generate(
            args.scenario, seed=seed, noise=noise, robot=args.robot, duration=args.duration
        )
        path = write_motion(simulation.motion, _numbered(output, i, args.count))
        truth = simulation.motion.truth or {}
        labels = [s["label"] for s in truth.get("segments", [])]
        tasks = sorted(
            {t["name"] for s in truth.get("segments", []) for t in s["tasks"] if not t["held"]}
        )
        extra = ""
        if "left_hand_max_distance" in truth:
            extra = f", left hand within {truth['left_hand_max_distance'] * 100:.1f} cm of the twin"
        console.print(
            f"{path}: {args.scenario} seed {seed}, {simulation.motion.n_frames} frames "
            f"({simulation.motion.duration:.2f} s), noise σ={noise:g} rad, tasks {tasks}"
            + (f", {len(labels)} segments" if len(labels) > 1 else "")
            + extra,
            highlight=False,
        )
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    motion = read_motion(args.motion, robot=args.robot)
    robot = load_robot(motion.robot)
    library = load_candidates(robot, args.candidates)
    names = args.tasks.split(",") if args.tasks else [n for n in library.names if n != "posture"]
    sweep = sweep_kinematics(robot, motion, library.subset(names), jacobians=False)
    segments = (motion.truth or {}).get("segments")
    path = plot_task_trajectories(sweep, args.output, title=str(args.motion), segments=segments)
    console.print(f"wrote {path}", highlight=False)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sotseq", description="Recognise the stack of tasks behind humanoid motions."
    )
    parser.add_argument("--version", action="version", version=f"sotseq {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    commands = parser.add_subparsers(dest="command", required=True)

    robots = commands.add_parser("robots", help="list known robots and their candidate tasks")
    robots.set_defaults(run=_cmd_robots)

    simulate = commands.add_parser("simulate", help="generate a motion from a known stack")
    simulate.add_argument("scenario", choices=sorted(SCENARIOS))
    simulate.add_argument("--seed", type=int, default=0)
    simulate.add_argument("--noise", type=float, default=None, help="joint noise σ [rad]")
    simulate.add_argument(
        "--noisy", action="store_true", help=f"add the default noise σ = {DEFAULT_NOISE:g} rad"
    )
    simulate.add_argument("--duration", type=float, default=None, help="[s]")
    simulate.add_argument("--count", type=int, default=1, help="instances (seeds seed…)")
    simulate.add_argument("--robot", default="talos")
    simulate.add_argument("-o", "--output", required=True, help="motion file (.npz/.json/.csv)")
    simulate.set_defaults(run=_cmd_simulate)

    plot = commands.add_parser("plot", help="plot candidate task-space trajectories")
    plot.add_argument("motion")
    plot.add_argument("--robot", default=None, help="override the robot the file names")
    plot.add_argument("--candidates", default=None, help="candidate library file")
    plot.add_argument("--tasks", default=None, help="comma-separated candidate names")
    plot.add_argument("-o", "--output", required=True, help="figure file (.png/.pdf/.svg)")
    plot.set_defaults(run=_cmd_plot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.run(args))
    except SotseqError as exc:
        print(f"sotseq: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:
        print(f"sotseq: error: {exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
