"""Service load and streaming benchmark, over loopback against a real `sotseq serve` process.

1. Load: C concurrent clients each send R ``POST /v1/identify`` requests (a 3 s, 200 Hz
   reach-task motion, σ = 1e-3 rad); errors, latency p50/p99 and throughput are reported,
   with the time one identification takes in-process on the same motion for scale.
   Each client first asks ``GET /health`` on its connection, whose ``worker`` field says
   which worker process took it: the split of the connections over the workers is reported.
2. Stream: a B-second boxing motion replayed at 200 Hz over ``WS /v1/stream``; from the
   server's ``closed`` summary, the per-frame server time (segmenting, and from read off the
   socket to queued), the event latency (deciding frame read → event sent) and the
   identification times; from the client, the lag of events behind the frames they were
   decided on. With ``--imitate ROBOT``, the stream also imitates its segments on ROBOT: the
   decision delay, the imitation latency (deciding frame read → imitation sent) and the
   imitations' times.

Usage: python benchmarks/serving.py [--clients 16] [--requests 50] [--workers 1] [--stream 30]
    [--imitate g1]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import httpx
import numpy as np
from threadpoolctl import threadpool_limits

from service.client import percentile_ms, stream_motion
from sotseq.identification import identify_stack
from sotseq.io.motion_files import motion_to_json
from sotseq.simulation.scenarios import generate

JSON = {"content-type": "application/json"}


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _serve(port: int, workers: int, folder: str) -> subprocess.Popen[bytes]:
    sotseq = Path(sys.executable).with_name("sotseq")
    env = {**os.environ, "SOTSEQ_WORKERS": str(workers), "SOTSEQ_MODEL_DIR": folder}
    server = subprocess.Popen(
        [str(sotseq), "serve", "--host", "127.0.0.1", "--port", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/health", timeout=1).status_code == 200:
                return server
        except httpx.TransportError:
            time.sleep(0.2)
    server.kill()
    raise RuntimeError("the service did not start")


async def _load(
    url: str, body: bytes, clients: int, requests: int
) -> tuple[list[float], int, list[int]]:
    """Latencies [s], errors and the worker process of each client's first connection."""
    latencies: list[float] = []
    errors = 0
    workers: list[int] = []

    async def client() -> None:
        nonlocal errors
        async with httpx.AsyncClient(base_url=url, timeout=600) as http:
            workers.append((await http.get("/health")).json()["worker"])
            for _ in range(requests):
                started = time.perf_counter()
                response = await http.post("/v1/identify", content=body, headers=JSON)
                latencies.append(time.perf_counter() - started)
                errors += response.status_code != 200

    await asyncio.gather(*(client() for _ in range(clients)))
    return latencies, errors, workers


def _ms(summary: dict[str, float]) -> str:
    return f"p50 {summary['p50']:.2f} ms, p99 {summary['p99']:.2f} ms, max {summary['max']:.1f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=16)
    parser.add_argument("--requests", type=int, default=50, help="per client")
    parser.add_argument("--workers", type=int, default=1, help="service worker processes")
    parser.add_argument("--stream", type=float, default=30.0, help="[s] streamed (0: skip)")
    parser.add_argument("--imitate", default=None, help="robot the stream imitates on")
    args = parser.parse_args()

    motion = generate("reach-task", seed=0, noise=1e-3).motion
    document = {k: v for k, v in motion_to_json(motion).items() if k != "schema"}
    body = json.dumps({"motion": document}).encode()  # serialised once: the server is measured
    with threadpool_limits(limits=1, user_api="blas"):  # as a worker computes (blas_threads)
        identify_stack(motion)  # warm caches
        started = time.perf_counter()
        for _ in range(5):
            identify_stack(motion)
        in_process = (time.perf_counter() - started) / 5

    port = _free_port()
    with tempfile.TemporaryDirectory() as folder:
        server = _serve(port, args.workers, folder)
        try:
            url = f"http://127.0.0.1:{port}"
            asyncio.run(_load(url, body, min(args.clients, 2), 1))  # warm each worker
            started = time.perf_counter()
            latencies, errors, workers = asyncio.run(_load(url, body, args.clients, args.requests))
            wall = time.perf_counter() - started
            total = args.clients * args.requests
            split = "/".join(str(n) for n in sorted(Counter(workers).values(), reverse=True))
            print(
                f"load: {args.clients} clients × {args.requests} identify requests "
                f"({motion.n_frames} frames each), {args.workers} workers on {os.cpu_count()} "
                f"cores (connections per worker {split}): {errors} errors of {total}; latency p50 "
                f"{percentile_ms(latencies, 50):.0f} ms, p99 {percentile_ms(latencies, 99):.0f} "
                f"ms; {total / wall:.1f} requests/s; "
                f"one identification in-process {in_process * 1e3:.0f} ms"
            )
            if args.stream > 0:
                boxing = generate("boxing", seed=11, noise=1e-3, duration=args.stream).motion
                ws_url = url.replace("http://", "ws://")
                report = stream_motion(ws_url, boxing, imitate=args.imitate)
                closed = report.closed
                labels = sum(e["type"] == "label" for e in report.events)
                print(
                    f"stream: {boxing.n_frames} frames at {1 / boxing.dt:.0f} Hz, "
                    f"{len(report.events)} events ({labels} labels), {len(report.errors)} "
                    f"errors\n  server time per frame (read off the socket to queued) "
                    f"{_ms(closed['frame_ms'])}; segmenting alone {_ms(closed['processing_ms'])}"
                    f"\n  server event latency (deciding frame read to event sent) "
                    f"{_ms(closed['event_latency_ms'])}\n  identifications "
                    f"{closed['identification_ms']['count']}: {_ms(closed['identification_ms'])}"
                    f"; at most {closed['identifications_waiting_max']} waiting\n  "
                    f"client: events behind the frame they were decided on p50 "
                    f"{percentile_ms(report.lags, 50):.0f} ms, p99 "
                    f"{percentile_ms(report.lags, 99):.0f} ms, "
                    f"max {np.max(report.lags) * 1e3:.0f} ms"
                )
                if args.imitate:
                    print(
                        f"  imitation on {args.imitate}: {len(report.imitations)} messages, "
                        f"{len(report.imitated())} frames; decision delay "
                        f"{_ms(closed['decision_delay_ms'])}\n  imitation latency (deciding "
                        f"frame read to imitation sent) {_ms(closed['imitation_latency_ms'])}"
                        f"\n  imitations {closed['imitation_ms']['count']}: "
                        f"{_ms(closed['imitation_ms'])}; at most "
                        f"{closed['imitations_waiting_max']} waiting"
                    )
        finally:
            server.terminate()
            server.wait(timeout=30)


if __name__ == "__main__":
    main()
