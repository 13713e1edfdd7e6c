"""The ``serve`` command: run the REST and WebSocket service of :mod:`service` under uvicorn
(several workers: under gunicorn, see :func:`service.app.run`).

The service is imported when the command runs, so the other commands start without FastAPI.
"""

from __future__ import annotations

import argparse
from typing import Any

from sotseq.cli.options import PORT, WORKERS
from sotseq.errors import SotseqError


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``serve``."""
    serve = commands.add_parser("serve", help="run the REST and WebSocket service (uvicorn)")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=PORT, default=8000)
    serve.add_argument("--model-dir", default=None, help="trained models (env SOTSEQ_MODEL_DIR)")
    serve.add_argument(
        "--workers",
        type=WORKERS,
        default=None,
        help="worker processes, each taking its share of the connections (env SOTSEQ_WORKERS)",
    )
    serve.set_defaults(run=_cmd_serve)


def _cmd_serve(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from service.app import run
    from service.settings import ServiceSettings

    overrides: dict[str, Any] = {"model_dir": args.model_dir} if args.model_dir else {}
    if args.workers is not None:
        overrides["workers"] = args.workers
    try:
        settings = ServiceSettings(**overrides)
    except ValidationError as exc:  # a bad SOTSEQ_* variable: say which, on one line
        problems = "; ".join(
            f"SOTSEQ_{'_'.join(map(str, e['loc'])).upper()}: {e['msg']} (got {e['input']!r})"
            for e in exc.errors()
        )
        raise SettingsError(f"invalid service settings: {problems}") from None
    run(args.host, args.port, settings)
    return 0


class SettingsError(SotseqError):
    """A service setting from the environment does not validate."""
