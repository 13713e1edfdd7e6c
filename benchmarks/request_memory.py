"""How much one request grows the server, against the body it sends (issue 15's memory bar).

Starts a real ``sotseq serve`` on 127.0.0.1 for each case, reads its resident high-water mark
(``VmHWM`` in ``/proc/PID/status``) after start-up and after one request, and reports the
growth over the body size. The bound the service documents: a request grows the server by at
most 4× its body plus a fixed part (the interpreter's buffers, one compute slot's arrays,
bounded by ``max_request_bytes``, here left at its default but never reached: every large
request below is refused by the memory estimate or by validation before computing).

    python benchmarks/request_memory.py [--mb 8 32 63]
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
    "valid motion, refused by the memory estimate": lambda mb: _motion_body(mb),
    "malformed JSON of the same size": lambda mb: (
        b'{"motion": {"q": [' + b"1.0," * int(mb * 2**20 / 4)
    ),
    "numbers where names belong": lambda mb: (
        b'{"motion": {"robot": [' + b"123456789," * int(mb * 2**20 / 10) + b"0]}}"
    ),
}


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
    print(f"{'case':48s} {'body MB':>8s} {'growth MB':>10s} {'× body':>7s}  status")
    for case in CASES:
        for megabytes in args.mb:
            size, growth, status = measure(case, megabytes)
            print(
                f"{case:48s} {size / 2**20:8.1f} {growth / 2**20:10.1f} "
                f"{growth / size:7.2f}  {status}"
            )


if __name__ == "__main__":
    main()
