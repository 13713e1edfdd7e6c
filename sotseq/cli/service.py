"""The ``serve`` command: run the REST and WebSocket service of :mod:`service` under uvicorn.

The service is imported when the command runs, so the other commands start without FastAPI.
"""

from __future__ import annotations

import argparse

from sotseq.cli.options import PORT


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``serve``."""
    serve = commands.add_parser("serve", help="run the REST and WebSocket service (uvicorn)")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=PORT, default=8000)
    serve.add_argument("--model-dir", default=None, help="trained models (env SOTSEQ_MODEL_DIR)")
    serve.set_defaults(run=_cmd_serve)


def _cmd_serve(args: argparse.Namespace) -> int:
    from service.app import run
    from service.settings import ServiceSettings

    overrides = {"model_dir": args.model_dir} if args.model_dir else {}
    run(args.host, args.port, ServiceSettings(**overrides))
    return 0
