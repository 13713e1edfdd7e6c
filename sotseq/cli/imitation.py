"""Imitation: ``imitate`` runs what was recognised on a motion on another robot.

``sotseq imitate MOTION --on ROBOT -o imitated.npz`` recognises the motion's stack (or its
segments) and runs it on the imitator (:mod:`sotseq.imitation`); a ``.bvh`` recording is read
as a human's actions and run as hand tasks. Every input is checked and every result computed
before anything is written: a bad input writes nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from sotseq.cli.options import add_bag_options, add_robot_override, bag_options
from sotseq.cli.output import console, new_table, print_written, write_json
from sotseq.errors import ImitationError, SotseqError
from sotseq.human.actions import read_action_input, recognise_actions
from sotseq.imitation import (
    MODES,
    TargetMapping,
    imitate,
    imitation_report,
    recognise,
)
from sotseq.imitation.actions import imitate_actions
from sotseq.imitation.bodies import FRAMES, SCALES
from sotseq.imitation.report import action_imitation_report
from sotseq.io.files import read_json
from sotseq.io.motion_files import check_motion_path, read_motion, write_motion
from sotseq.reports.imitation_plot import plot_imitation
from sotseq.robots.model import load_robot

TASK_COLUMNS = ("segment", "task", "target (mapped)", "error", "reached", "rate / teacher's")


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``imitate``."""
    parser = commands.add_parser(
        "imitate", help="run the stack recognised on a motion on another robot (imitation)"
    )
    parser.add_argument("motion", help="the teacher's motion file, ROS bag or .bvh recording")
    parser.add_argument("--on", required=True, help="the imitator robot (talos, g1, romeo…)")
    parser.add_argument("-o", "--output", required=True, help="imitated motion (.npz/.json/.csv)")
    parser.add_argument("--report", default=None, help="imitation report JSON")
    parser.add_argument("--plot", default=None, help="figure: task errors, balance margin")
    parser.add_argument(
        "--stack", default=None, help="a stack or segments JSON recognised before, run as is"
    )
    parser.add_argument("--mode", choices=MODES, default="auto", help="what to recognise")
    parser.add_argument("--frame", choices=FRAMES, default="shoulder", help="hand targets from")
    parser.add_argument("--scale", choices=SCALES, default="limb", help="target scaling")
    add_robot_override(parser)
    add_bag_options(parser)
    parser.set_defaults(run=_cmd_imitate)


def _cmd_imitate(args: argparse.Namespace) -> int:
    check_motion_path(args.output)  # a bad output name fails before the work, writes nothing
    mapping = TargetMapping(frame=args.frame, scale=args.scale)
    robot = load_robot(args.on)
    if Path(args.motion).suffix.lower() == ".bvh":
        if args.stack is not None or args.plot is not None:
            raise SotseqError("--stack and --plot apply to robot motions, not to a .bvh recording")
        source = read_action_input(args.motion)
        actions = recognise_actions(source.trajectories)
        result = imitate_actions(source.trajectories, actions, robot)
        motion, report = result.motion, action_imitation_report(result)
        _print_actions(report)
        figure = None  # --plot refused above
    else:
        teacher = read_motion(args.motion, robot=args.robot, bag=bag_options(args))
        stack = (
            read_json(args.stack, "stack", ImitationError)
            if args.stack
            else recognise(teacher, args.mode)
        )
        imitation = imitate(stack, teacher, robot, mapping)
        motion, report = imitation.motion, imitation_report(imitation)
        _print_tasks(report)
        figure = imitation
    write_motion(motion, args.output)
    print_written(args.output)
    if args.report:
        write_json(args.report, report)
    if args.plot and figure is not None:
        plot_imitation(figure, args.plot)
        print_written(args.plot)
    return 0


def _format(values: list[float]) -> str:
    return "(" + ", ".join(f"{v:+.3f}" for v in values) + ")"


def _print_tasks(report: dict[str, Any]) -> None:
    table = new_table(
        f"{report['teacher']} → {report['imitator']} "
        f"(hands from the {report['mapping']['frame']}, scale {report['mapping']['scale']})",
        TASK_COLUMNS,
    )
    for index, segment in enumerate(report["segments"]):
        name = f"{index} {segment['label'] or segment['family']}"
        for task in segment["tasks"]:
            ratio = task["rate_ratio"]
            reached = "yes" if task["reached"] else "no"
            if task["clipped"] > 0:
                reached += f" (clipped {task['clipped'] * 100:.1f} cm)"
            table.add_row(
                name,
                task["name"],
                _format(task["target"]),
                f"{task['error']:.4f} {task['unit']}",
                reached,
                "–" if ratio is None else f"{ratio:.3f}",
            )
    console.print(table)
    _print_motion(report)


def _print_actions(report: dict[str, Any]) -> None:
    table = new_table(
        f"human actions → {report['imitator']} (×{report['time_scale']:.2f} slower)",
        ("hand", "action", "time (s)", "via points", "reached", "clipped"),
    )
    for movement in report["movements"]:
        strokes = movement["strokes"]
        table.add_row(
            movement["hand"],
            movement["label"],
            f"{movement['t_start']:.2f}–{movement['t_end']:.2f}",
            str(len(strokes)),
            f"{sum(s['reached'] for s in strokes)}/{len(strokes)}",
            str(sum(s["clipped"] > 0 for s in strokes)),
        )
    console.print(table)
    _print_motion(report)


def _print_motion(report: dict[str, Any]) -> None:
    limits, balance = report["limits"], report["balance"]
    console.print(
        f"joint limits: {limits['position_violations']} frames beyond, "
        f"{limits['position_limited_frames']} held at a limit, "
        f"{limits['velocity_limited_frames']} above a velocity limit",
        highlight=False,
    )
    if balance["checked"]:
        kept = "kept" if balance["kept"] else f"lost on {balance['frames_outside']} frames"
        console.print(
            f"balance: {kept} (least margin {balance['min_margin'] * 100:.1f} cm)",
            highlight=False,
        )
    for item in report.get("clipped", []):
        console.print(f"clipped: {item['task']}: {item['how']}", highlight=False)
    for item in report["not_imitated"]:
        what = item.get("task") or item.get("movement")
        console.print(f"not imitated: {what}: {item['reason']}", highlight=False)
