"""Shared fixtures: the Talos model and a small generated motion, built once per session."""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator
from pathlib import Path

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
    ``$SOTSEQ_MOCAP``, else the workplace's ``shared/data/mocap`` beside the checkout, else
    ``/work/shared/data/mocap``. Tests that need them skip when none exists."""
    for folder in (
        os.environ.get("SOTSEQ_MOCAP"),
        Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap",
        "/work/shared/data/mocap",
    ):
        if folder and Path(folder).is_dir():
            return Path(folder)
    return Path("/work/shared/data/mocap")


MOCAP = _mocap_folder()

API_KEY = "test-key"


@pytest.fixture(scope="session")
def service(tmp_path_factory):
    """The real service, served by uvicorn on 127.0.0.1 in a thread, for the whole session.

    Yields ``(base_url, settings)``; the API key is :data:`API_KEY`, models go to a temp dir.
    """
    import socket
    import threading
    import time

    import httpx
    import uvicorn

    from service.app import create_app
    from service.settings import ServiceSettings

    settings = ServiceSettings(
        model_dir=tmp_path_factory.mktemp("models"),
        api_key=API_KEY,
        max_frames=20_000,
        max_body_bytes=8 * 2**20,
    )
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = uvicorn.Server(
        uvicorn.Config(create_app(settings), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while True:
        try:
            if httpx.get(f"{url}/health", timeout=1).status_code == 200:
                break
        except httpx.TransportError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError("the service did not start")
        time.sleep(0.1)
    yield url, settings
    server.should_exit = True
    thread.join(timeout=10)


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
