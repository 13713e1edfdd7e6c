"""Command-line options and values that several command groups share."""

from __future__ import annotations

import argparse
import math
from typing import Any, NoReturn

from sotseq.engine import Engine, open_engine
from sotseq.io.bags import DEFAULT_TOPIC, BagOptions


def add_robot_override(parser: argparse.ArgumentParser) -> None:
    """``--robot``: the model to read a motion file with, instead of the one it names."""
    parser.add_argument("--robot", default=None, help="override the robot the file names")


def add_bag_options(parser: argparse.ArgumentParser) -> None:
    """How to read a ROS bag given as the motion (:func:`bag_options` reads them back)."""
    group = parser.add_argument_group("ROS bag input (.bag, .mcap, .db3, a ROS 2 bag folder)")
    group.add_argument(
        "--topic", default=None, help=f"sensor_msgs/JointState topic (default {DEFAULT_TOPIC})"
    )
    group.add_argument(
        "--base-topic",
        default=None,
        help="floating base: an Odometry, PoseStamped, PoseWithCovarianceStamped or TF topic "
        "(default: placed from the feet)",
    )
    group.add_argument(
        "--base-frame",
        default=None,
        help="model frame the base poses are of; the child frame on a TF topic (default: root)",
    )
    group.add_argument(
        "--rate", type=RATE, default=None, help="[Hz] of the motion (default: the topic's median)"
    )
    group.add_argument(
        "--joint-map", default=None, help='JSON file {"bag joint": "model joint"} (renamed joints)'
    )
    group.add_argument(
        "--hold-missing",
        action="store_true",
        help="hold the model joints the bag lacks at the reference posture",
    )
    group.add_argument(
        "--ignore-extra-joints",
        action="store_true",
        help="drop bag joints the model lacks (e.g. fingers of a reduced model)",
    )


def bag_options(args: argparse.Namespace) -> BagOptions | None:
    """The options of :func:`add_bag_options`; None if none was given (the defaults apply)."""
    given = (args.topic, args.base_topic, args.base_frame, args.rate, args.joint_map)
    if all(v is None for v in given) and not (args.hold_missing or args.ignore_extra_joints):
        return None
    return BagOptions(
        topic=args.topic or DEFAULT_TOPIC,
        base_topic=args.base_topic,
        base_frame=args.base_frame,
        rate=args.rate,
        joint_map=args.joint_map,
        hold_missing=args.hold_missing,
        ignore_extra_joints=args.ignore_extra_joints,
    )


def split_names(text: str | None) -> list[str] | None:
    """``"a,b,"`` → ``["a", "b"]``; ``None`` (option not given) stays ``None``."""
    return None if text is None else [n for n in text.split(",") if n]


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit code 2.

    ``argparse`` prints the usage before the error; a script reading stderr wants the reason
    alone (``sotseq -h`` still prints the usage). Subcommand parsers inherit the class.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"sotseq: error: {self.prog}: {message}\n")


def bounded(kind: type[int] | type[float], low: float, high: float, unit: str = "") -> Any:
    """An argparse ``type``: a finite ``kind`` in [``low``, ``high``], else a one-line reason.

    ``float("nan")``, ``"inf"`` and ``1e308`` are numbers to Python; no option of ours means
    them, and they would reach the numerics unchecked.
    """
    what = "an integer" if kind is int else "a number"
    suffix = f" {unit}" if unit else ""

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f"{text} is outside [{low:g}, {high:g}]{suffix}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


SEED = bounded(int, 0, 2**32 - 1)
COUNT = bounded(int, 1, 10_000)
STATES = bounded(int, 1, 100)
PORT = bounded(int, 0, 65_535)
NOISE = bounded(float, 0.0, 1.0, "rad")
WINDOW = bounded(float, 1e-3, 10.0, "s")
DURATION = bounded(float, 0.01, 3600.0, "s")
RATE = bounded(float, 1.0, 100_000.0, "Hz")
WORKERS = bounded(int, 1, 1024)
CONNECT_TIMEOUT = bounded(float, 0.1, 600.0, "s")


def add_engine_options(
    parser: argparse.ArgumentParser, local: str = "without it nor --scheduler: here, serially"
) -> None:
    """``--workers``, ``--scheduler``, ``--connect-timeout``: where the work runs
    (:func:`open_engine_of`); ``local`` says what happens with neither."""
    parser.add_argument(
        "--workers", type=WORKERS, default=None, help=f"local Dask worker processes ({local})"
    )
    parser.add_argument(
        "--scheduler", default=None, help="a running Dask scheduler, tcp://HOST:8786"
    )
    parser.add_argument(
        "--connect-timeout",
        type=CONNECT_TIMEOUT,
        default=5.0,
        help="[s] to reach the scheduler, and for it to have a worker",
    )


def open_engine_of(args: argparse.Namespace) -> Engine:
    """The engine of :func:`add_engine_options`' options (serial when neither is given)."""
    return open_engine(args.scheduler, args.workers, args.connect_timeout)
