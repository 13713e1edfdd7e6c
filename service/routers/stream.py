"""``WS /v1/stream``: live segmentation of frames sent one by one.

Frames go in (``{"t", "q"}``, then ``{"type": "end"}``); the events each frame decides come
out at once, then a ``closed`` summary with the server-side processing times. Streams do not
take compute slots.

What a client can get wrong is answered on the stream, never by dropping it:

- a malformed message (binary, not JSON, ``NaN``, nesting too deep, longer than
  ``stream_max_message_bytes``, not an object, wrong types, a frame off the period or off the
  robot) is an ``error`` event; the frame is not used and the stream goes on;
- a stream that cannot start (unknown robot or model, a model trained for another robot, bad
  ``dt`` or contacts, a query that does not validate) is an ``error`` event, then close 1008;
- more than ``max_streams`` streams at once: an ``error`` event, then close 1013;
- more than ``stream_max_backlog`` messages waiting to be processed (a burst faster than the
  server segments): a "too fast" ``error`` event, then close 1013 — messages are read as they
  come, so the connection's keepalive pings are answered meanwhile;
- no message for ``stream_idle_timeout`` seconds: an ``error`` event, then close 1008.

A stream's memory is bounded: the segmenter keeps a bounded window of frames, and the
processing times are summarised over the last :data:`TIMED_FRAMES` frames.
"""

from __future__ import annotations

import asyncio
import logging
import time
import uuid
from collections import deque
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, HTTPException, Query, WebSocket
from starlette.websockets import WebSocketDisconnect

from service.dependencies import AppSettings, ModelFolders, model_named, robot_named
from service.middleware import ParsedBodyRoute, one_line
from service.responses import render_json
from service.schemas import NAME_PATTERN
from service.settings import ServiceSettings
from sotseq.errors import SotseqError
from sotseq.io.files import parse_json
from sotseq.motion import MAX_TIMESTAMP
from sotseq.sequences.sequence_model import DEFAULT_MODEL
from sotseq.sequences.streaming import StreamSegmenter

logger = logging.getLogger(__name__)

router = APIRouter(route_class=ParsedBodyRoute)

TIMED_FRAMES = 10_000  # processing-time percentiles are over this many most recent frames
POLICY_VIOLATION, INTERNAL_ERROR, TRY_AGAIN_LATER = 1008, 1011, 1013


class StreamMessageError(SotseqError):
    """A stream message that is not a frame or the end (the stream goes on)."""


@dataclass(frozen=True)
class StreamEnd:
    """Why the stream must close: ``detail`` in a last ``error`` event, then close ``code``."""

    detail: str
    code: int


@router.websocket("/stream")
async def stream(
    websocket: WebSocket,
    folders: ModelFolders,
    settings: AppSettings,
    robot: Annotated[str, Query(max_length=64)] = "talos",
    model: Annotated[str, Query(pattern=NAME_PATTERN)] = DEFAULT_MODEL,
    dt: Annotated[float, Query()] = 0.005,
    contacts: Annotated[str | None, Query(max_length=4096)] = None,
) -> None:
    """Frames in (``{"t", "q"}``, then ``{"type": "end"}``), events out as decided."""
    await websocket.accept()
    state = websocket.app.state
    if state.streams >= settings.max_streams:
        await _close_with_error(
            websocket,
            f"too many streams: {state.streams} open, the limit is {settings.max_streams} "
            "(max_streams); retry later",
            TRY_AGAIN_LATER,
        )
        return
    state.streams += 1
    try:
        try:
            segmenter = await asyncio.to_thread(_segmenter, folders, robot, model, dt, contacts)
        except (SotseqError, HTTPException) as exc:
            detail = exc.detail if isinstance(exc, HTTPException) else str(exc)
            await _close_with_error(websocket, detail, POLICY_VIOLATION)
            return
        await _send(
            websocket,
            {
                "type": "ready",
                "robot": robot,
                "model": segmenter.model.name,
                "dt": dt,
                "width": segmenter.width,
                "joint_names": segmenter.robot.joint_names,
            },
        )
        await _serve_stream(websocket, segmenter, settings)
    except (WebSocketDisconnect, OSError):  # the client went away mid-answer
        logger.debug("stream client disconnected")
    finally:
        state.streams -= 1


def _segmenter(
    folders: list[Any], robot: str, model: str, dt: float, contacts: str | None
) -> StreamSegmenter:
    """The stream's segmenter; the model must be one trained for the stream's robot."""
    names = robot_named(robot)
    found = model_named(model, folders).model
    if found.robot != names.name:
        raise SotseqError(
            f"model {found.name!r} was trained for robot {found.robot!r}, the stream is of "
            f"{names.name!r}; choose a model of {names.name!r} (GET /v1/models)"
        )
    chosen = names.default_contacts if contacts is None else contacts.split(",")
    return StreamSegmenter(names, found, dt, contacts=[c for c in chosen if c])


async def _send(websocket: WebSocket, document: dict[str, Any]) -> None:
    """One event as strict JSON text (finite numbers, ASCII-escaped text)."""
    await websocket.send_text(render_json(document))


async def _close_with_error(websocket: WebSocket, detail: str, code: int) -> None:
    await _send(websocket, {"type": "error", "detail": one_line(detail)})
    await websocket.close(code=code)


class FrameTiming:
    """Per-frame processing times [s]: count, mean and max of all, percentiles of the last
    :data:`TIMED_FRAMES` (a stream's memory does not grow with its length)."""

    def __init__(self) -> None:
        self.count, self.total, self.longest = 0, 0.0, 0.0
        self.recent: deque[float] = deque(maxlen=TIMED_FRAMES)

    def add(self, seconds: float) -> None:
        self.count += 1
        self.total += seconds
        self.longest = max(self.longest, seconds)
        self.recent.append(seconds)

    def summary(self) -> dict[str, Any]:
        """``processing_ms``: mean, median, 99th percentile and max."""
        recent = np.array(self.recent) * 1e3 if self.recent else np.zeros(1)
        return {
            "processing_ms": {
                "mean": self.total / self.count * 1e3 if self.count else 0.0,
                "p50": float(np.percentile(recent, 50)),
                "p99": float(np.percentile(recent, 99)),
                "max": self.longest * 1e3,
            }
        }


def read_message(received: dict[str, Any], max_bytes: int) -> dict[str, Any]:
    """The JSON object of one WebSocket message.

    Raises:
        StreamMessageError: binary, too long, not plain JSON, too deep, or not an object.
    """
    text = received.get("text")
    if text is None:
        raise StreamMessageError("messages must be JSON text, not binary")
    if len(text) > max_bytes:  # characters: the bytes are at least as many
        raise StreamMessageError(
            f"message of {len(text)} characters; the limit is {max_bytes} bytes"
        )
    message = parse_json(text, "the message", StreamMessageError)
    if not isinstance(message, dict):
        raise StreamMessageError('a message must be a JSON object: {"t": seconds, "q": [...]}')
    return message


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def frame_of(message: dict[str, Any]) -> tuple[float, list[float]]:
    """``(t, q)`` of a frame message, checked for types (the segmenter checks the values)."""
    kind = message.get("type", "frame")
    if kind != "frame":
        raise StreamMessageError(
            f"unknown message type {one_line(repr(kind), 40)}: frames are "
            '{"t": seconds, "q": [values]}, the last message {"type": "end"}'
        )
    if "t" not in message or "q" not in message:
        raise StreamMessageError('a frame is {"t": seconds, "q": [values]}')
    t, q = message["t"], message["q"]
    if not _is_number(t):
        raise StreamMessageError(f"t must be a number [s], got {one_line(repr(t), 40)}")
    if abs(t) > MAX_TIMESTAMP:  # as motions' timestamps: no clock reads more
        raise StreamMessageError(f"t must be within ±{MAX_TIMESTAMP:g} s, got {t:g}")
    if not isinstance(q, list) or not all(_is_number(v) for v in q):
        raise StreamMessageError("q must be a list of numbers [rad, m]")
    return float(t), q


class _Reader:
    """Takes messages off the socket as they come (so pings keep being answered) into a
    backlog the segmenter works through; resolves :attr:`closing` with why reading ended
    (``None``: the client disconnected)."""

    def __init__(self, websocket: WebSocket, settings: ServiceSettings, dt: float) -> None:
        self.websocket, self.settings, self.dt = websocket, settings, dt
        self.backlog: asyncio.Queue[Any] = asyncio.Queue()
        self.closing: asyncio.Future[StreamEnd | None] = asyncio.get_running_loop().create_future()
        self.started = time.monotonic()
        self.received = 0

    def stop(self, reason: StreamEnd | None) -> None:
        if not self.closing.done():
            self.closing.set_result(reason)

    def overrun(self) -> StreamEnd:
        """Why the backlog is full: the client sends faster than the stream's rate, or not."""
        waiting, elapsed = self.backlog.qsize(), time.monotonic() - self.started
        rate = self.received / max(elapsed, 1e-3)  # messages per second
        if rate > 1.5 / self.dt:
            detail = (
                f"too fast: {self.received} messages in {elapsed:.1f} s ({rate:.0f}/s), "
                f"{waiting} wait to be processed (stream_max_backlog); send frames at the "
                f"stream's rate (one per {self.dt:g} s)"
            )
        else:
            detail = (
                f"the server falls behind the stream: {waiting} messages wait to be processed "
                "(stream_max_backlog); the stream is closed, retry later"
            )
        return StreamEnd(detail, TRY_AGAIN_LATER)

    async def run(self) -> None:
        idle = self.settings.stream_idle_timeout
        while True:
            try:
                received = await asyncio.wait_for(self.websocket.receive(), timeout=idle)
            except TimeoutError:
                detail = f"no message for {idle:g} s (stream_idle_timeout); the stream is closed"
                self.stop(StreamEnd(detail, POLICY_VIOLATION))
                return
            if received["type"] == "websocket.disconnect":
                self.stop(None)
                return
            if self.backlog.qsize() >= self.settings.stream_max_backlog:
                self.stop(self.overrun())
                return
            self.received += 1
            self.backlog.put_nowait(received)

    async def next(self) -> Any:
        """The next message, or None once reading ended (see :attr:`closing`)."""
        message: asyncio.Future[Any] = asyncio.ensure_future(self.backlog.get())
        await asyncio.wait({message, self.closing}, return_when=asyncio.FIRST_COMPLETED)
        if self.closing.done():  # stop at once: a backlog is not worked through
            message.cancel()
            return None
        return message.result()


async def _send_events(websocket: WebSocket, events: list[Any]) -> None:
    for event in events:
        await _send(websocket, event.to_json())


async def _serve_stream(
    websocket: WebSocket, segmenter: StreamSegmenter, settings: ServiceSettings
) -> None:
    """Receive frames until ``end`` or disconnect; answer each with the events it decides.

    A malformed message is an ``error`` event and the stream goes on; a defect of ours closes
    it with a stream id in the log. See the module doc for what else ends a stream.
    """
    reader = _Reader(websocket, settings, segmenter.dt)
    timing = FrameTiming()
    task = asyncio.create_task(reader.run())
    try:
        while (received := await reader.next()) is not None:
            try:
                message = read_message(received, settings.stream_max_message_bytes)
                if message.get("type") == "end":
                    await _send_events(websocket, await asyncio.to_thread(segmenter.close))
                    await _send(
                        websocket, {"type": "closed", "frames": segmenter.n, **timing.summary()}
                    )
                    await websocket.close()
                    return
                t, q = frame_of(message)
                began = time.perf_counter()
                events = await asyncio.to_thread(segmenter.push, t, q)
                timing.add(time.perf_counter() - began)
                await _send_events(websocket, events)
            except SotseqError as exc:
                await _send(websocket, {"type": "error", "detail": one_line(str(exc))})
            except Exception:  # a defect, not the client's: say so, log it, end the stream
                stream_id = uuid.uuid4().hex
                logger.exception("stream %s failed", stream_id)
                detail = f"internal error; the stream is closed (quote stream id {stream_id})"
                await _close_with_error(websocket, detail, INTERNAL_ERROR)
                return
        reason = reader.closing.result()
        if reason is not None:
            await _close_with_error(websocket, reason.detail, reason.code)
    finally:
        task.cancel()
