"""The ``sotseq`` command line: a thin layer over the library.

One module per command group registers its subcommands (``add_commands``) next to their
handlers; :func:`build_parser` composes them in the order ``sotseq --help`` lists them:

- :mod:`~sotseq.cli.simulation`: ``robots``, ``simulate``, ``plot``
- :mod:`~sotseq.cli.identification`: ``identify``, ``projection``, ``evaluate``
- :mod:`~sotseq.cli.sequences`: ``train``, ``segment``
- :mod:`~sotseq.cli.human`: ``import-bvh``, ``actions``
- :mod:`~sotseq.cli.imitation`: ``imitate``
- :mod:`~sotseq.cli.bags`: ``import-bag``
- :mod:`~sotseq.cli.batch`: ``batch``
- :mod:`~sotseq.cli.service`: ``serve``
- :mod:`~sotseq.cli.view`: ``view``

Library errors (:class:`~sotseq.errors.SotseqError`), unreadable or unwritable files
(:class:`OSError`) and bad options become one line on stderr and exit code 2; an unexpected
exception (a defect) one line and exit code 70, its traceback with ``--verbose``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from sotseq import __version__
from sotseq.cli import (
    bags,
    batch,
    human,
    identification,
    imitation,
    sequences,
    service,
    simulation,
    view,
)
from sotseq.cli.options import OneLineParser
from sotseq.errors import SotseqError

EXIT_ERROR = 2  # bad input, settings or files
EXIT_INTERNAL = 70  # EX_SOFTWARE: a defect of ours
COMMAND_GROUPS = (
    simulation,
    identification,
    sequences,
    human,
    imitation,
    bags,
    batch,
    service,
    view,
)


def build_parser() -> argparse.ArgumentParser:
    """The ``sotseq`` parser: global options, then each group's subcommands in turn."""
    parser = OneLineParser(
        prog="sotseq", description="Recognise the stack of tasks behind humanoid motions."
    )
    parser.add_argument("--version", action="version", version=f"sotseq {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    commands = parser.add_subparsers(dest="command", required=True)
    for group in COMMAND_GROUPS:
        group.add_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command ``argv`` (default: ``sys.argv[1:]``) names; return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.run(args))
    except (SotseqError, OSError) as exc:
        print(f"sotseq: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except (MemoryError, RecursionError) as exc:
        print(
            f"sotseq: error: the input is too large or too deep ({type(exc).__name__})",
            file=sys.stderr,
        )
        return EXIT_ERROR
    except Exception as exc:  # a defect of ours: one line, and the traceback with --verbose
        if args.verbose:
            raise
        print(
            f"sotseq: internal error: {type(exc).__name__}: {_one_line(exc)} "
            "(please report it; --verbose shows the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())
