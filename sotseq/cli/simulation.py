"""Robots and simulated motions: ``robots``, ``simulate`` and ``plot``.

``simulate`` writes motions generated from a known stack of tasks (with their ground truth);
``plot`` draws the candidate task-space trajectories of any motion file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sotseq.cli.options import COUNT, DURATION, NOISE, SEED, add_robot_override
from sotseq.cli.output import console, new_table, print_written
from sotseq.errors import CandidateLibraryError
from sotseq.io.motion_files import read_motion, write_motion
from sotseq.motion import Motion
from sotseq.reports.plotting import plot_task_trajectories
from sotseq.robots.candidates import load_candidates
from sotseq.robots.kinematics import sweep_kinematics
from sotseq.robots.model import known_robots, load_robot
from sotseq.simulation.scenarios import DEFAULT_NOISE, SCENARIOS, generate


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``robots``, ``simulate`` and ``plot``."""
    robots = commands.add_parser("robots", help="list known robots and their candidate tasks")
    robots.set_defaults(run=_cmd_robots)

    simulate = commands.add_parser("simulate", help="generate a motion from a known stack")
    simulate.add_argument("scenario", choices=sorted(SCENARIOS))
    simulate.add_argument("--seed", type=SEED, default=0)
    simulate.add_argument("--noise", type=NOISE, default=None, help="joint noise σ [rad]")
    simulate.add_argument(
        "--noisy", action="store_true", help=f"add the default noise σ = {DEFAULT_NOISE:g} rad"
    )
    simulate.add_argument("--duration", type=DURATION, default=None, help="[s]")
    simulate.add_argument("--count", type=COUNT, default=1, help="instances (seeds seed…)")
    simulate.add_argument("--robot", default="talos")
    simulate.add_argument("-o", "--output", required=True, help="motion file (.npz/.json/.csv)")
    simulate.set_defaults(run=_cmd_simulate)

    plot = commands.add_parser("plot", help="plot candidate task-space trajectories")
    plot.add_argument("motion")
    add_robot_override(plot)
    plot.add_argument("--candidates", default=None, help="candidate library file")
    plot.add_argument("--tasks", default=None, help="comma-separated candidate names")
    plot.add_argument("-o", "--output", required=True, help="figure file (.png/.pdf/.svg)")
    plot.set_defaults(run=_cmd_plot)


def _cmd_robots(args: argparse.Namespace) -> int:
    table = new_table("robots", ("name", "nq", "nv", "contacts", "candidates"))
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
    """``out.npz`` for a single motion; ``out_000.npz``, ``out_001.npz``… for several."""
    if count == 1:
        return path
    return path.with_name(f"{path.stem}_{index:03d}{path.suffix}")


def _cmd_simulate(args: argparse.Namespace) -> int:
    noise = DEFAULT_NOISE if args.noisy and args.noise is None else (args.noise or 0.0)
    output = Path(args.output)
    for i in range(args.count):
        seed = args.seed + i
        simulation = generate(
            args.scenario, seed=seed, noise=noise, robot=args.robot, duration=args.duration
        )
        path = write_motion(simulation.motion, _numbered(output, i, args.count))
        _print_simulation(path, simulation.motion, args.scenario, seed, noise)
    return 0


def _print_simulation(path: Path, motion: Motion, scenario: str, seed: int, noise: float) -> None:
    """One line per motion: its length, its noise σ [rad] and the tasks of its ground truth."""
    truth = motion.truth or {}
    labels = [s["label"] for s in truth.get("segments", [])]
    tasks = sorted(
        {t["name"] for s in truth.get("segments", []) for t in s["tasks"] if not t["held"]}
    )
    extra = ""
    if "left_hand_max_distance" in truth:
        extra = f", left hand within {truth['left_hand_max_distance'] * 100:.1f} cm of the twin"
    console.print(
        f"{path}: {scenario} seed {seed}, {motion.n_frames} frames ({motion.duration:.2f} s), "
        f"noise σ={noise:g} rad, tasks {tasks}"
        + (f", {len(labels)} segments" if len(labels) > 1 else "")
        + extra,
        highlight=False,
    )


def _cmd_plot(args: argparse.Namespace) -> int:
    motion = read_motion(args.motion, robot=args.robot)
    robot = load_robot(motion.robot)
    library = load_candidates(robot, args.candidates)
    names = args.tasks.split(",") if args.tasks else [n for n in library.names if n != "posture"]
    sweep = sweep_kinematics(robot, motion, library.subset(names), jacobians=False)
    segments = (motion.truth or {}).get("segments")
    path = plot_task_trajectories(sweep, args.output, title=str(args.motion), segments=segments)
    print_written(path)
    return 0
