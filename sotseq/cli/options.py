"""Command-line options and values that several command groups share."""

from __future__ import annotations

import argparse
import math
from typing import Any, NoReturn


def add_robot_override(parser: argparse.ArgumentParser) -> None:
    """``--robot``: the model to read a motion file with, instead of the one it names."""
    parser.add_argument("--robot", default=None, help="override the robot the file names")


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
