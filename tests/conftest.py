"""Shared fixtures: the Talos model and a small generated motion, built once per session."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from sotseq.robots.model import RobotModel, load_robot
from sotseq.simulation.scenarios import generate


@pytest.fixture(scope="session")
def talos() -> RobotModel:
    return load_robot("talos")


@pytest.fixture(scope="session")
def reach_motion():
    """reach-task, seed 0, noiseless (3 s at 200 Hz)."""
    return generate("reach-task", seed=0).motion


def _mocap_folder() -> Path:
    """The real motion-capture clips, which the project may read but not ship (CC BY-NC):
    ``$SOTSEQ_MOCAP``, else the workplace's ``shared/data/mocap`` beside the checkout. Tests
    that need them skip when it does not exist."""
    if os.environ.get("SOTSEQ_MOCAP"):
        return Path(os.environ["SOTSEQ_MOCAP"])
    return Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"


MOCAP = _mocap_folder()

API_KEY = "test-key"


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def wait_until_up(url: str, seconds: float = 30.0, process: Any = None) -> None:
    """Wait for ``GET url/health`` to answer 200; a ``process`` that exits first fails it."""
    import httpx

    limit = time.monotonic() + seconds
    while True:
        try:
            if httpx.get(f"{url}/health", timeout=1).status_code == 200:
                return
        except httpx.TransportError:
            pass
        if process is not None and process.poll() is not None:
            raise RuntimeError(f"the service exited with {process.returncode}")
        if time.monotonic() > limit:
            raise RuntimeError(f"the service at {url} did not start")
        time.sleep(0.1)


@contextlib.contextmanager
def serving(extra_routes: Any = None, **overrides: Any) -> Iterator[str]:
    """The real service with settings ``overrides`` (and ``extra_routes(app)`` added), served
    by uvicorn on 127.0.0.1 in a thread; yields its URL."""
    import uvicorn

    from service.app import create_app
    from service.settings import ServiceSettings

    folder = None
    if "model_dir" not in overrides:  # never the default ./models of the working directory
        folder = tempfile.TemporaryDirectory(prefix="sotseq-models-")
        overrides["model_dir"] = Path(folder.name)
    app = create_app(ServiceSettings(**overrides))
    if extra_routes is not None:
        extra_routes(app)
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_up(url)
        yield url
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        if folder is not None:
            folder.cleanup()


@pytest.fixture(scope="session")
def service(tmp_path_factory):
    """The real service, served by uvicorn on 127.0.0.1 in a thread, for the whole session.

    Yields ``(base_url, settings)``; the API key is :data:`API_KEY`, models go to a temp dir.
    """
    from service.settings import ServiceSettings

    overrides = dict(
        model_dir=tmp_path_factory.mktemp("models"),
        api_key=API_KEY,
        max_frames=20_000,
        max_body_bytes=8 * 2**20,
    )
    with serving(**overrides) as url:
        yield url, ServiceSettings(**overrides)


class HangError(Exception):
    """A call did not return within its :func:`deadline`."""


@contextlib.contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Turn a hang into a failure: SIGALRM raises :class:`HangError` after ``seconds``.

    The signal interrupts pure-Python loops (a parser looping for ever) in the main thread,
    where pytest runs tests.
    """

    def expire(signum, frame):
        raise HangError(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


async def stream_opening(url: str, query: str) -> tuple[list[dict[str, Any]], int | None]:
    """The events of a ``WS /v1/stream`` opened on ``url`` (``ws://…``) with ``query`` until
    the server closes it, and its close code."""
    import json

    import websockets

    answers = []
    async with websockets.connect(f"{url}/v1/stream{query}") as ws:
        try:
            async for text in ws:
                answers.append(json.loads(text))
        except websockets.ConnectionClosedError:
            pass
        return answers, ws.close_code
