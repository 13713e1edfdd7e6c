"""The ``sotseq`` command line: a thin layer over the library.

One module per command group registers its subcommands (``add_commands``) next to their
handlers; :func:`build_parser` composes them in the order ``sotseq --help`` lists them:

- :mod:`~sotseq.cli.simulation`: ``robots``, ``simulate``, ``plot``
- :mod:`~sotseq.cli.identification`: ``identify``, ``projection``, ``evaluate``
- :mod:`~sotseq.cli.sequences`: ``train``, ``segment``
- :mod:`~sotseq.cli.human`: ``import-bvh``, ``actions``
- :mod:`~sotseq.cli.service`: ``serve``

Library errors (:class:`~sotseq.errors.SotseqError`) and unreadable or unwritable files
(:class:`OSError`) become one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from sotseq import __version__
from sotseq.cli import human, identification, sequences, service, simulation
from sotseq.errors import SotseqError

EXIT_ERROR = 2
COMMAND_GROUPS = (simulation, identification, sequences, human, service)


def build_parser() -> argparse.ArgumentParser:
    """The ``sotseq`` parser: global options, then each group's subcommands in turn."""
    parser = argparse.ArgumentParser(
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
        print(f"sotseq: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
