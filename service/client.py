"""A reference client for ``WS /v1/stream``: replay a motion at its rate, collect the events.

Used by the tests and the benchmark, and a starting point for users' own clients.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlencode

import numpy as np
import websockets

from sotseq.motion import Motion


@dataclass
class StreamReport:
    """What came back from one streamed motion.

    Attributes:
        ready: the server's first message.
        events: the decided events, in order, each with ``received`` (wall time [s] since the
            first frame was sent) added.
        closed: the server's last message (frames, server-side processing times [ms]).
        errors: error events.
        imitations: with ``imitate``, the ``imitation`` messages in order, each with
            ``received`` added.
        lags: for each event, [s] between sending the frame it was decided on (its ``t``) and
            receiving it: how far behind the stream the server runs.
    """

    ready: dict[str, Any]
    events: list[dict[str, Any]] = field(default_factory=list)
    closed: dict[str, Any] = field(default_factory=dict)
    errors: list[dict[str, Any]] = field(default_factory=list)
    lags: list[float] = field(default_factory=list)
    imitations: list[dict[str, Any]] = field(default_factory=list)

    def imitated(self) -> np.ndarray:
        """The imitator's configurations ``(n, nq)`` of the frames imitated, from the first."""
        rows = [row for message in self.imitations for row in message["q"]]
        return np.array(rows, dtype=float)

    def frame_labels(self, n_frames: int, dt: float) -> list[str | None]:
        """Each frame's label, from the ``label`` events (a segment's label until the next)."""
        labels: list[str | None] = [None] * n_frames
        decided = [e for e in self.events if e["type"] == "label"]
        for i, event in enumerate(decided):
            start = round(event["t_start"] / dt)
            stop = round(decided[i + 1]["t_start"] / dt) if i + 1 < len(decided) else n_frames
            labels[start:stop] = [event["label"]] * (stop - start)
        return labels


async def stream_motion_async(
    url: str,
    motion: Motion,
    model: str | None = None,
    realtime: bool = True,
    imitate: str | None = None,
) -> StreamReport:
    """Send ``motion`` frame by frame to ``url`` (``ws://host:port``), paced at its rate;
    with ``imitate``, the ended segments are run on that robot too."""
    query: dict[str, Any] = {"robot": motion.robot, "dt": motion.dt}
    if model:
        query["model"] = model
    if imitate:
        query["imitate"] = imitate
    if motion.contacts:
        query["contacts"] = ",".join(motion.contacts)
    async with websockets.connect(f"{url}/v1/stream?{urlencode(query)}", max_size=None) as ws:
        ready = json.loads(await ws.recv())
        if ready.get("type") != "ready":
            raise RuntimeError(f"the server refused the stream: {ready}")
        report = StreamReport(ready=ready)
        sent: dict[int, float] = {}
        start = time.perf_counter()

        async def sender() -> None:
            for k, q in enumerate(motion.q):
                if realtime:
                    delay = start + k * motion.dt - time.perf_counter()
                    if delay > 0:
                        await asyncio.sleep(delay)
                sent[k] = time.perf_counter() - start
                await ws.send(json.dumps({"t": k * motion.dt, "q": q.tolist()}))
            await ws.send(json.dumps({"type": "end"}))

        async def receiver() -> None:
            async for text in ws:
                message = json.loads(text)
                now = time.perf_counter() - start
                if message["type"] == "closed":
                    report.closed = message
                    return
                if message["type"] == "error":
                    report.errors.append(message)
                    continue
                message["received"] = now
                if message["type"] == "imitation":
                    report.imitations.append(message)
                    continue
                frame = round(message["t"] / motion.dt)
                if frame in sent:
                    report.lags.append(now - sent[frame])
                report.events.append(message)

        await asyncio.gather(sender(), receiver())
        return report


def stream_motion(
    url: str,
    motion: Motion,
    model: str | None = None,
    realtime: bool = True,
    imitate: str | None = None,
) -> StreamReport:
    """Blocking :func:`stream_motion_async`."""
    return asyncio.run(stream_motion_async(url, motion, model, realtime, imitate))


def percentile_ms(values: list[float], q: float) -> float:
    return float(np.percentile(np.array(values) * 1e3, q)) if values else float("nan")
