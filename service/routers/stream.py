"""``WS /v1/stream``: live segmentation of frames sent one by one.

Frames go in (``{"t", "q"}``, then ``{"type": "end"}``); the events each frame decides come
out at once, then a ``closed`` summary with the server-side processing times. Streams do not
take compute slots.
"""

from __future__ import annotations

import asyncio
import json
import time
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, HTTPException, Query, WebSocket

from service.dependencies import ModelFolders, model_named, robot_named
from service.responses import finite
from service.schemas import NAME_PATTERN
from sotseq.errors import SotseqError
from sotseq.sequences.sequence_model import DEFAULT_MODEL
from sotseq.sequences.streaming import StreamSegmenter

router = APIRouter()


@router.websocket("/stream")
async def stream(
    websocket: WebSocket,
    folders: ModelFolders,
    robot: Annotated[str, Query()] = "talos",
    model: Annotated[str, Query(pattern=NAME_PATTERN)] = DEFAULT_MODEL,
    dt: Annotated[float, Query()] = 0.005,
    contacts: Annotated[str | None, Query()] = None,
) -> None:
    """Frames in (``{"t", "q"}``, then ``{"type": "end"}``), events out as decided."""
    await websocket.accept()
    try:
        found = model_named(model, folders).model
        names = robot_named(robot)
        chosen = names.default_contacts if contacts is None else contacts.split(",")
        segmenter = StreamSegmenter(names, found, dt, contacts=[c for c in chosen if c])
    except (SotseqError, HTTPException) as exc:
        detail = exc.detail if isinstance(exc, HTTPException) else str(exc)
        await websocket.send_json({"type": "error", "detail": detail})
        await websocket.close(code=1008)
        return
    await websocket.send_json(
        {
            "type": "ready",
            "robot": robot,
            "model": found.name,
            "dt": dt,
            "width": segmenter.width,
            "joint_names": names.joint_names,
        }
    )
    await _serve_stream(websocket, segmenter)


async def _serve_stream(websocket: WebSocket, segmenter: StreamSegmenter) -> None:
    """Receive frames until ``end`` or disconnect; answer each with the events it decides.

    A malformed message gets an ``error`` event and the stream goes on.
    """
    durations: list[float] = []

    async def send(events: list[Any]) -> None:
        for event in events:
            await websocket.send_json(finite(event.to_json()))

    while True:
        received = await websocket.receive()
        if received["type"] == "websocket.disconnect":
            return
        try:
            text = received.get("text")
            if text is None:
                raise SotseqError("messages must be JSON text, not binary")
            message = json.loads(text)
            if not isinstance(message, dict):
                raise SotseqError("a message must be a JSON object")
            if message.get("type") == "end":
                await send(await asyncio.to_thread(segmenter.close))
                break
            if "t" not in message or "q" not in message:
                raise SotseqError('a frame is {"t": seconds, "q": [values]}')
            started = time.perf_counter()
            events = await asyncio.to_thread(segmenter.push, message["t"], message["q"])
            durations.append(time.perf_counter() - started)
            await send(events)
        except (SotseqError, ValueError) as exc:  # json.JSONDecodeError is a ValueError
            await websocket.send_json({"type": "error", "detail": str(exc)})
    await websocket.send_json({"type": "closed", "frames": segmenter.n, **_timing(durations)})
    await websocket.close()


def _timing(durations: list[float]) -> dict[str, Any]:
    """``processing_ms``: mean, median, 99th percentile and max of the per-frame times [s]."""
    timing = np.array(durations) * 1e3 if durations else np.zeros(1)
    return {
        "processing_ms": {
            "mean": float(timing.mean()),
            "p50": float(np.percentile(timing, 50)),
            "p99": float(np.percentile(timing, 99)),
            "max": float(timing.max()),
        }
    }
