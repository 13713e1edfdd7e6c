"""``import-bag``: the joint trajectory of a ROS bag (ROS 1, ROS 2 sqlite3 or mcap) as a motion.

Reads a ``sensor_msgs/JointState`` topic, and the floating base from a pose, odometry or TF
topic or from the feet, with :func:`sotseq.io.bags.read_bag`; prints what it read and decided
(topics, joints mapped, extra and held, rates, gaps, the base's source) and writes the motion
atomically, with the report as JSON if asked. ``identify``, ``segment`` and ``actions`` read
bags directly too (the same ``--topic``… options).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from sotseq.cli.options import add_bag_options, bag_options, split_names
from sotseq.cli.output import console, new_table, print_written, write_json
from sotseq.errors import SotseqError
from sotseq.io.bags import BagImport, BagOptions, BagReport
from sotseq.io.motion_files import FORMATS as MOTION_FORMATS
from sotseq.io.motion_files import write_motion

MAX_GAPS_SHOWN = 10  # gaps printed (the report has them all)


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``import-bag``."""
    bag = commands.add_parser(
        "import-bag", help="read a ROS bag's joint states (ROS 1, ROS 2 sqlite3/mcap) as a motion"
    )
    bag.add_argument("bag", help="a .bag, .mcap or .db3 file, or a ROS 2 bag folder")
    bag.add_argument(
        "--robot", default=None, help="model: name or URDF (default: guessed from the joints)"
    )
    add_bag_options(bag)
    bag.add_argument(
        "--contacts",
        default=None,
        help="comma-separated candidates held in contact (default: the feet if the base is "
        "placed from them)",
    )
    bag.add_argument("-o", "--output", required=True, help="motion file (.npz/.json/.csv)")
    bag.add_argument("--report", default=None, help="what was read and decided, as JSON")
    bag.set_defaults(run=_cmd_import_bag)


def _cmd_import_bag(args: argparse.Namespace) -> int:
    if Path(args.output).suffix.lower() not in MOTION_FORMATS:  # before the work, not after
        raise SotseqError(
            f"unsupported motion file {args.output!r}: expected one of {', '.join(MOTION_FORMATS)}"
        )
    options = bag_options(args) or BagOptions()
    contacts = split_names(args.contacts)
    if contacts is not None:
        options = dataclasses.replace(options, contacts=tuple(contacts))
    result = options.read(args.bag, robot=args.robot)
    _print_import(result)
    path = write_motion(result.motion, args.output)
    print_written(path)
    if args.report:
        write_json(args.report, result.report.to_json())
    return 0


def _print_import(result: BagImport) -> None:
    report = result.report
    motion = result.motion
    guessed = " (guessed from the joint names)" if report.robot_guessed else ""
    console.print(
        f"{report.source} ({report.storage}): {report.topic}, {report.messages} messages at "
        f"{report.topic_rate:.5g} Hz (median, {report.stamps} stamps) → {motion.n_frames} "
        f"frames at {report.rate:.5g} Hz ({motion.duration:.3f} s) of {report.robot}{guessed}",
        highlight=False,
    )
    table = new_table("topics", ("topic", "type", "messages", "read as"))
    for topic in report.topics:
        role = (
            "joints"
            if topic.name == report.topic
            else "base"
            if topic.name == report.base.topic
            else ""
        )
        table.add_row(topic.name, topic.msgtype, str(topic.messages), role)
    console.print(table)
    _print_joints(report)
    console.print(f"base: {report.base.describe()}", highlight=False)
    console.print(f"gaps: {_gaps_text(report)}", highlight=False)
    if motion.contacts:
        console.print(f"contacts: {', '.join(motion.contacts)}", highlight=False)
    for note in report.notes:
        console.print(f"note: {note}", highlight=False)


def _print_joints(report: BagReport) -> None:
    renamed = f", {len(report.renamed)} renamed by the joint map" if report.renamed else ""
    console.print(f"joints: {len(report.joints)} read{renamed}", highlight=False)
    if report.extra:
        console.print(
            f"extra (the model lacks them, ignored): {', '.join(report.extra)}", highlight=False
        )
    if report.held:
        console.print(
            f"missing (held at the reference posture): {', '.join(report.held)}", highlight=False
        )


def _gaps_text(report: BagReport) -> str:
    if not report.gaps:
        return "none"
    shown = ", ".join(
        f"{g.t_start:.3f} s (+{g.duration:.3f} s)" for g in report.gaps[:MAX_GAPS_SHOWN]
    )
    more = (
        f", … ({len(report.gaps) - MAX_GAPS_SHOWN} more)"
        if len(report.gaps) > MAX_GAPS_SHOWN
        else ""
    )
    return f"{len(report.gaps)}: {shown}{more}"
