"""How much one request grows the server, against the body it sends (issue 15's memory bar).

Starts a real ``sotseq serve`` on 127.0.0.1 for each case, reads its resident high-water mark
(``VmHWM`` in ``/proc/PID/status``) after start-up and after one request, and reports the
growth over the body size. The bound the service documents: reading a body grows the server
by at most 4× its size plus ``FIXED_BYTES`` (the reader's buffers, uvicorn's, the
interpreter's); a request that is then computed adds the arrays of one compute slot, which
the memory estimate checks against ``max_request_bytes`` before computing. The ``bound``
column is that sum; ``within`` says whether the growth measured stays under it.

    python benchmarks/request_memory.py [--mb 16 63]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

SOTSEQ = str(Path(sys.executable).with_name("sotseq"))
TALOS_NQ = 39
FIXED_BYTES = 16 * 2**20


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _high_water_mark(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmHWM")


def _motion_body(megabytes: float) -> bytes:
    """A motion document as the library writes one (full-precision floats), ``megabytes`` long."""
    from sotseq.robots import load_robot

    posture = load_robot("talos").reference_posture
    rng = np.random.default_rng(0)
    block = posture + 1e-3 * rng.standard_normal((1000, posture.size))
    text = ",".join(json.dumps(row.tolist()) for row in block)
    copies = max(1, round(megabytes * 2**20 / (len(text) + 1)))
    rows = ",".join([text] * copies)
    return f'{{"motion": {{"robot": "talos", "dt": 0.005, "q": [{rows}]}}}}'.encode()


CASES = {
    "motion as the library writes one": lambda mb: _motion_body(mb),
    "malformed JSON of the same size": lambda mb: (
        b'{"motion": {"q": [' + b"1.0," * int(mb * 2**20 / 4)
    ),
    "numbers where names belong": lambda mb: (
        b'{"motion": {"robot": [' + b"123456789," * int(mb * 2**20 / 10) + b"0]}}"
    ),
    "q of one-digit numbers (8 bytes of array, 2 of text)": lambda mb: (
        b'{"motion": {"robot": "talos", "dt": 0.005, "q": ['
        + b",".join([b"[" + b",".join([b"0"] * TALOS_NQ) + b"]"] * int(mb * 2**20 / 80))
        + b"]}}"
    ),
    "empty objects (64 bytes of dict, 3 of text)": lambda mb: (
        b'{"motion": {"truth": [' + b"{}," * int(mb * 2**20 / 3) + b"{}]}}"
    ),
}


def compute_bound(body: bytes) -> int:
    """The memory estimate of identifying the body's motion (0 if it is none)."""
    from service.compute import identification_bytes
    from sotseq.robots import load_robot
    from sotseq.robots.candidates import load_candidates

    try:
        frames = len(json.loads(body)["motion"]["q"])
    except (ValueError, KeyError, TypeError):
        return 0
    robot = load_robot("talos")
    rows = sum(task.dim for task in load_candidates(robot))
    return identification_bytes(frames, robot.nv, rows)


def measure(case: str, megabytes: float) -> tuple[int, int, int]:
    body = CASES[case](megabytes)
    port = _free_port()
    with tempfile.TemporaryDirectory() as models:
        env = {**os.environ, "SOTSEQ_MODEL_DIR": models}
        server = subprocess.Popen(
            [SOTSEQ, "serve", "--port", str(port)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            base = f"http://127.0.0.1:{port}"
            for _ in range(600):
                try:
                    httpx.get(f"{base}/health", timeout=1.0)
                    break
                except httpx.TransportError:
                    time.sleep(0.1)
            httpx.get(f"{base}/v1/robots", timeout=30)  # loads the models once
            before = _high_water_mark(server.pid)
            response = httpx.post(
                f"{base}/v1/identify",
                content=body,
                headers={"content-type": "application/json"},
                timeout=120,
            )
            after = _high_water_mark(server.pid)
        finally:
            server.terminate()
            server.wait(timeout=30)
    return len(body), after - before, response.status_code


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, nargs="+", default=[8.0, 32.0, 63.0])
    args = parser.parse_args()
    print(
        f"{'case':52s} {'body MB':>8s} {'growth MB':>10s} {'× body':>7s} {'bound MB':>9s} "
        "status within"
    )
    for case in CASES:
        for megabytes in args.mb:
            body = CASES[case](megabytes)
            size, growth, status = measure(case, megabytes)
            bound = 4 * size + FIXED_BYTES + (compute_bound(body) if status == 200 else 0)
            print(
                f"{case:52s} {size / 2**20:8.1f} {growth / 2**20:10.1f} "
                f"{growth / size:7.2f} {bound / 2**20:9.1f} {status:6d} {growth <= bound}"
            )


if __name__ == "__main__":
    main()
