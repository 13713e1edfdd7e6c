"""``sotseq serve --workers N`` over real sockets: the workers split the connections, each
serves HTTP and WebSocket, SIGTERM stops them all, and a bad count is a one-line error."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import websockets
from conftest import free_port, wait_until_up

SOTSEQ = Path(sys.executable).with_name("sotseq")


def _parent_of(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("PPid:"):
            return int(line.split()[1])
    raise AssertionError(f"no PPid for {pid}")


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, subprocess.Popen]]:
    root = tmp_path_factory.mktemp("workers")
    port = free_port()
    log = (root / "serve.log").open("w")
    server = subprocess.Popen(
        [str(SOTSEQ), "serve", "--port", str(port), "--workers", "2"],
        env={**os.environ, "SOTSEQ_MODEL_DIR": str(root / "models")},
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_up(url, 60, server)
        yield url, server
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()
        log.close()


def test_two_workers_both_answer(two_workers):
    """New connections land on both worker processes, children of the server."""
    url, server = two_workers
    seen: set[int] = set()
    for _ in range(200):  # each on a new connection
        response = httpx.get(f"{url}/health", headers={"Connection": "close"}, timeout=10)
        assert response.status_code == 200
        seen.add(response.json()["worker"])
        if len(seen) == 2:
            break
    assert len(seen) == 2, seen
    assert all(_parent_of(pid) == server.pid for pid in seen)


def test_a_stream_is_served_by_a_worker(two_workers, talos):
    url = two_workers[0].replace("http://", "ws://")

    async def exchange() -> list[dict]:
        async with websockets.connect(f"{url}/v1/stream") as ws:
            answers = [json.loads(await ws.recv())]
            for k in range(3):
                await ws.send(json.dumps({"t": k * 0.005, "q": talos.reference_posture.tolist()}))
            await ws.send(json.dumps({"type": "end"}))
            async for text in ws:
                answers.append(json.loads(text))
            return answers

    answers = asyncio.run(asyncio.wait_for(exchange(), 30))
    assert answers[0]["type"] == "ready" and answers[-1]["type"] == "closed"
    assert answers[-1]["frames"] == 3


def _pool_processes_of(pid: int) -> list[int]:
    """The stream pool processes a worker started (multiprocessing's spawned children)."""
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [
        int(child)
        for child in children
        if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes()
    ]


def test_a_killed_workers_stream_pool_process_exits_too(two_workers):
    """kill -9 of a worker: its pool process is not left behind (gunicorn starts a new one)."""
    url, _ = two_workers
    worker = httpx.get(f"{url}/health", headers={"Connection": "close"}).json()["worker"]
    deadline = time.monotonic() + 30
    while not (pool := _pool_processes_of(worker)):  # started with the worker
        assert time.monotonic() < deadline, "no stream pool process"
        time.sleep(0.2)
    os.kill(worker, signal.SIGKILL)
    deadline = time.monotonic() + 15
    while any(Path(f"/proc/{pid}").exists() and "Z" not in _state(pid) for pid in pool):
        assert time.monotonic() < deadline, f"pool process {pool} outlived its worker"
        time.sleep(0.2)
    wait_until_up(url, 30)  # the arbiter replaced the worker


def test_sigterm_stops_every_worker(two_workers):
    url, server = two_workers
    workers = set()
    for _ in range(200):
        workers.add(httpx.get(f"{url}/health", headers={"Connection": "close"}).json()["worker"])
        if len(workers) == 2:
            break
    server.send_signal(signal.SIGTERM)
    assert server.wait(timeout=30) == 0
    for pid in workers:
        assert not Path(f"/proc/{pid}").exists() or "Z" in _state(pid)


def _state(pid: int) -> str:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("State:"):
            return line
    return ""


@pytest.mark.parametrize(
    ("arguments", "environment", "fragment"),
    [
        (["--workers", "0"], {}, "--workers: 0 is outside [1, 1024]"),
        (["--workers", "two"], {}, "--workers: 'two' is not an integer"),
        ([], {"SOTSEQ_WORKERS": "0"}, "SOTSEQ_WORKERS: Input should be greater than or equal"),
        ([], {"SOTSEQ_STREAM_POOL": "gpu"}, "SOTSEQ_STREAM_POOL"),
    ],
)
def test_a_bad_worker_setting_is_a_one_line_error(arguments, environment, fragment):
    result = subprocess.run(
        [str(SOTSEQ), "serve", "--port", str(free_port()), *arguments],
        env={**os.environ, **environment},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], result.stderr


def test_workers_on_a_taken_port_say_so_in_one_line():
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        result = subprocess.run(
            [str(SOTSEQ), "serve", "--port", str(port), "--workers", "2"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot listen on 127.0.0.1:{port}" in lines[0], result.stderr
