"""Command-line options and values that several command groups share."""

from __future__ import annotations

import argparse


def add_robot_override(parser: argparse.ArgumentParser) -> None:
    """``--robot``: the model to read a motion file with, instead of the one it names."""
    parser.add_argument("--robot", default=None, help="override the robot the file names")


def split_names(text: str | None) -> list[str] | None:
    """``"a,b,"`` → ``["a", "b"]``; ``None`` (option not given) stays ``None``."""
    return None if text is None else [n for n in text.split(",") if n]
