"""``WS /v1/stream``: live segmentation of frames sent one by one.

Frames go in (``{"t", "q"}``, then ``{"type": "end"}``); the events they decide come out in
order as soon as they are ready, then a ``closed`` summary with the server-side times. Streams
do not take compute slots.

A stream never waits for an identification. Each frame is segmented on the event loop with
:meth:`~sotseq.sequences.streaming.StreamSegmenter.push_pending` (the per-frame work only); the
identifications the events need go to the worker's stream pool (``stream_pool_size``
processes, or threads: ``stream_pool``; shared by its streams), and one sender per stream
completes the events in decision order as their identifications finish and sends them. The
events are those the synchronous segmenter decides on the same frames; only when they are sent
changes.

With ``imitate=ROBOT``, every ended segment is also run on that robot
(:class:`~sotseq.imitation.LiveImitation`), on the same pool, each from where the previous one
left the imitator: ``imitation`` messages carry its configurations for the segment's frames
(at most :data:`IMITATION_MESSAGE_FRAMES` a message), the frames covered contiguously from the
stream's first, with the decision delay and the latency; the ``closed`` summary sums them up.

What a client can get wrong is answered on the stream, never by dropping it:

- a malformed message (binary, not JSON, ``NaN``, nesting too deep, longer than
  ``stream_max_message_bytes``, not an object, wrong types, a frame off the period or off the
  robot) is an ``error`` event; the frame is not used and the stream goes on;
- a stream that cannot start (unknown robot, imitator or model, a model trained for another
  robot, bad ``dt`` or contacts, a query that does not validate) is an ``error`` event, then
  close 1008;
- more than ``max_streams`` streams at once: an ``error`` event, then close 1013;
- more than ``stream_max_backlog`` messages waiting to be processed (a burst faster than the
  server segments): a "too fast" ``error`` event, then close 1013 — messages are read as they
  come, so the connection's keepalive pings are answered meanwhile;
- no message for ``stream_idle_timeout`` seconds: an ``error`` event, then close 1008;
- more than ``stream_max_identifications`` identifications waiting (the pool cannot keep up
  with the segments the stream decides): an ``error`` event "the server falls behind", then
  close 1013 — events are never dropped or changed to catch up;
- an identification that fails on the client's frames: an ``error`` event in the place of its
  event, and the stream goes on;
- more than ``stream_max_identifications`` imitations waiting: as identifications, close 1013;
- a segment that cannot be imitated (a candidate the imitator lacks): an ``error`` event in the
  place of its imitation; the next imitation covers its frames, and the stream goes on.

A stream's memory is bounded: the segmenter keeps a bounded window of frames, at most
``stream_max_identifications`` segments wait for identification (each holds references to
at most ``max_segment`` seconds of frames), and the times are summarised over the last
:data:`TIMED_FRAMES` frames and events.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import multiprocessing
import os
import threading
import time
import uuid
from collections import OrderedDict, deque
from concurrent.futures import BrokenExecutor, Executor, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures import Future as ConcurrentFuture
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, HTTPException, Query, WebSocket
from starlette.websockets import WebSocketDisconnect
from threadpoolctl import threadpool_limits

from service.dependencies import AppSettings, ModelFolders, model_named, robot_named
from service.middleware import ParsedBodyRoute, one_line
from service.responses import finite, render_json
from service.schemas import NAME_PATTERN
from service.settings import ServiceSettings
from sotseq.errors import SotseqError
from sotseq.identification import IdentificationSettings
from sotseq.imitation import LiveImitation
from sotseq.io.files import parse_json
from sotseq.motion import MAX_TIMESTAMP
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import RobotModel, load_robot
from sotseq.sequences.sequence_model import DEFAULT_MODEL
from sotseq.sequences.streaming import (
    IdentifiedSegment,
    PendingEvent,
    SegmentIdentifier,
    StreamSegmenter,
)

logger = logging.getLogger(__name__)

router = APIRouter(route_class=ParsedBodyRoute)

TIMED_FRAMES = 10_000  # processing-time percentiles are over this many most recent frames
IMITATION_MESSAGE_FRAMES = 200  # imitated frames per message (G1: ~150 kB of JSON)
LIVE_IMITATIONS = 8  # imitators a pool process keeps built (one per stream it serves)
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
    imitate: Annotated[str | None, Query(max_length=64)] = None,
) -> None:
    """Frames in (``{"t", "q"}``, then ``{"type": "end"}``), events out as decided; with
    ``imitate``, the ended segments run on that robot (``imitation`` messages)."""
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
            imitator = None if imitate is None else await asyncio.to_thread(_imitator, imitate)
        except (SotseqError, HTTPException) as exc:
            detail = exc.detail if isinstance(exc, HTTPException) else str(exc)
            await _close_with_error(websocket, detail, POLICY_VIOLATION)
            return
        ready: dict[str, Any] = {
            "type": "ready",
            "robot": robot,
            "model": segmenter.model.name,
            "dt": dt,
            "width": segmenter.width,
            "joint_names": segmenter.robot.joint_names,
        }
        if imitator is not None:
            ready["imitate"] = {
                "robot": imitator.name,
                "nq": imitator.nq,
                "joint_names": imitator.joint_names,
            }
        await _send(websocket, ready)
        await _serve_stream(websocket, segmenter, settings, imitator)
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


def _imitator(name: str) -> RobotModel:
    """The robot ``imitate=`` names (registry robots only)."""
    try:
        return robot_named(name)
    except SotseqError as exc:
        raise SotseqError(f"imitate: {exc}") from None


async def _send(websocket: WebSocket, document: dict[str, Any]) -> None:
    """One event as strict JSON text (finite numbers, ASCII-escaped text)."""
    await websocket.send_text(render_json(document))


async def _close_with_error(websocket: WebSocket, detail: str, code: int) -> None:
    await _send(websocket, {"type": "error", "detail": one_line(detail)})
    await websocket.close(code=code)


class Durations:
    """Durations [s]: count, mean and max of all, percentiles of the last :data:`TIMED_FRAMES`
    (a stream's memory does not grow with its length)."""

    def __init__(self) -> None:
        self.count, self.total, self.longest = 0, 0.0, 0.0
        self.recent: deque[float] = deque(maxlen=TIMED_FRAMES)

    def add(self, seconds: float) -> None:
        self.count += 1
        self.total += seconds
        self.longest = max(self.longest, seconds)
        self.recent.append(seconds)

    def summary(self) -> dict[str, float | int]:
        """Count, and mean, median, 99th percentile and max [ms]."""
        recent = np.array(self.recent) * 1e3 if self.recent else np.zeros(1)
        return {
            "count": self.count,
            "mean": self.total / self.count * 1e3 if self.count else 0.0,
            "p50": float(np.percentile(recent, 50)),
            "p99": float(np.percentile(recent, 99)),
            "max": self.longest * 1e3,
        }


class StreamTiming:
    """What the ``closed`` summary reports of a stream's server-side times [ms]:

    - ``processing_ms``: segmenting one frame (:meth:`StreamSegmenter.push_pending`);
    - ``frame_ms``: server time per frame, from the message read off the socket to its
      events queued (the processing plus any wait behind earlier messages);
    - ``event_latency_ms``: from the deciding frame read off the socket to the event sent
      (its identification and any waiting for the pool or for the events before it);
    - ``identification_ms``: one identification on the pool;
    - ``identifications_waiting_max``: most identifications waiting at once;

    and, when the stream imitates:

    - ``decision_delay_ms``: stream time from an ended segment's last frame to the frame it was
      decided at (the boundary test's look-ahead);
    - ``imitation_latency_ms``: from that deciding frame read off the socket to the last
      message of the segment's imitation sent (its identification, the imitations before it,
      its own);
    - ``imitation_ms``: one segment's imitation on the pool;
    - ``imitations_waiting_max``: most imitations waiting at once (the running one included).
    """

    def __init__(self, imitating: bool = False) -> None:
        self.processing, self.frame = Durations(), Durations()
        self.event, self.identification = Durations(), Durations()
        self.waiting_max = 0
        self.imitating = imitating
        self.decision_delay, self.imitation_latency = Durations(), Durations()
        self.imitation = Durations()
        self.imitations_waiting_max = 0

    def summary(self) -> dict[str, Any]:
        summary: dict[str, Any] = {
            "processing_ms": self.processing.summary(),
            "frame_ms": self.frame.summary(),
            "event_latency_ms": self.event.summary(),
            "identification_ms": self.identification.summary(),
            "identifications_waiting_max": self.waiting_max,
        }
        if self.imitating:
            summary |= {
                "decision_delay_ms": self.decision_delay.summary(),
                "imitation_latency_ms": self.imitation_latency.summary(),
                "imitation_ms": self.imitation.summary(),
                "imitations_waiting_max": self.imitations_waiting_max,
            }
        return summary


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
                # no task per message (as wait_for would make): messages already received
                # are taken in one go, ahead of the segmenting of the frames before them
                async with asyncio.timeout(idle):
                    received = await self.websocket.receive()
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
            self.backlog.put_nowait((received, time.perf_counter()))

    async def next(self) -> Any:
        """The next message and when it was read off the socket (``time.perf_counter``), or
        None once reading ended (see :attr:`closing`)."""
        message: asyncio.Future[Any] = asyncio.ensure_future(self.backlog.get())
        await asyncio.wait({message, self.closing}, return_when=asyncio.FIRST_COMPLETED)
        if self.closing.done():  # stop at once: a backlog is not worked through
            message.cancel()
            return None
        return message.result()


@dataclass(frozen=True)
class _Outgoing:
    """One answer on its way out: a decided event (``pending``, with the future of its
    identification if it needs one) or a ready ``document`` (an error event)."""

    received: float  # perf_counter when the message that caused it was read off the socket
    decided: int = 0  # the frame it was decided at (the last received then)
    pending: PendingEvent | None = None
    identification: ConcurrentFuture[tuple[IdentifiedSegment, float]] | None = None
    document: dict[str, Any] | None = None


def _identify_timed(
    identifier: SegmentIdentifier, pending: PendingEvent
) -> tuple[IdentifiedSegment, float]:
    """On a pool thread: the identification of ``pending`` and how long it took [s]."""
    began = time.perf_counter()
    return identifier.identify(pending), time.perf_counter() - began


IdentifierKey = tuple[str, tuple[str, ...], tuple[str, ...], float, IdentificationSettings]
_IDENTIFIERS: dict[IdentifierKey, SegmentIdentifier] = {}  # in a pool process: built once


def identifier_key(segmenter: StreamSegmenter) -> IdentifierKey:
    """What a pool process rebuilds a stream's identifier from (a registry robot, its default
    candidates): a few names and numbers to send with each job instead of the robot."""
    identifier = segmenter.identifier
    return (
        identifier.robot.source or identifier.robot.name,
        identifier.contacts,
        identifier.effectors,
        identifier.dt,
        identifier.settings,
    )


def _identify_in_process(
    key: IdentifierKey, pending: PendingEvent
) -> tuple[IdentifiedSegment, float]:
    """In a pool process: the identification of ``pending`` with the identifier of ``key``."""
    began = time.perf_counter()
    identifier = _IDENTIFIERS.get(key)
    if identifier is None:
        robot_name, contacts, effectors, dt, settings = key
        robot = load_robot(robot_name)
        library = load_candidates(robot)
        identifier = SegmentIdentifier(robot, library, settings, contacts, effectors, dt)
        _IDENTIFIERS[key] = identifier
    identified = identifier.identify(pending)
    # the events need the stack, not its kinematics sweep and velocity estimate: pickled back
    # to the worker they were ~10 MB a segment and 15-25 ms of every event's latency
    light = dataclasses.replace(identified.stack, sweep=None, velocity=None)
    return dataclasses.replace(identified, stack=light), time.perf_counter() - began


def start_pool_process(blas_threads: int, parent: int) -> None:
    """A pool process's start: BLAS held to ``blas_threads``, the library imported, and a
    watch on the worker that started it (process id ``parent``, given by the worker: it may
    be gone before this runs): a worker killed (gunicorn's timeout, ``kill -9``) cannot shut
    its pool down, and its pool process would otherwise live on, orphaned."""
    threadpool_limits(limits=blas_threads, user_api="blas")

    def exit_with_parent() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=exit_with_parent, name="sotseq-parent-watch", daemon=True).start()
    load_robot("talos")


def stream_pool(settings: ServiceSettings) -> Executor:
    """The pool a worker's streams identify their segments on (``stream_pool``)."""
    if settings.stream_pool == "thread":
        return ThreadPoolExecutor(settings.stream_pool_size, thread_name_prefix="sotseq-stream")
    return ProcessPoolExecutor(
        settings.stream_pool_size,
        mp_context=multiprocessing.get_context("spawn"),  # no fork of a threaded server
        initializer=start_pool_process,
        initargs=(settings.blas_threads, os.getpid()),
    )


ImitationKey = tuple[str, str, tuple[float, ...], float]  # teacher, imitator, teacher q0, dt
_LIVE: OrderedDict[ImitationKey, LiveImitation] = OrderedDict()  # in a pool process


def imitate_segment(
    key: ImitationKey,
    q: np.ndarray,
    frames: int,
    stack: dict[str, Any],
    stop: int,
    built: dict[ImitationKey, LiveImitation] | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """On the pool: ``stack`` run on the imitator of ``key`` from its configuration ``q`` at
    frame ``frames`` to frame ``stop`` — the configurations ``(stop − frames, nq)``, the one at
    ``stop`` (where the next segment starts) and how long it took [s].

    The imitator is built once per key, in ``built`` (a thread pool: the stream's own) or in
    the process's last :data:`LIVE_IMITATIONS`; the state it resumes from travels with each
    call, as a stream's calls may land in different processes.

    Raises:
        ImitationError: the stack needs a candidate the imitator lacks.
    """
    began = time.perf_counter()
    cache = _LIVE if built is None else built
    live = cache.get(key)
    if live is None:
        teacher, robot, q0, dt = key
        live = LiveImitation(teacher, robot, np.array(q0), dt)
        cache[key] = live
        while len(cache) > LIVE_IMITATIONS:
            cache.pop(next(iter(cache)))
    elif isinstance(cache, OrderedDict):
        cache.move_to_end(key)
    live.resume(q, frames)
    rows = live.extend(stack, stop)
    return rows, live.q, time.perf_counter() - began


def on_stream_clock(stack: dict[str, Any], offset: float) -> dict[str, Any]:
    """A segment's stack document moved ``offset`` [s] later, onto the stream's clock.

    The stream identifies each segment on its own frames (the segment and a filter window
    before it), so its stack's times — the window, the minimum-jerk onsets ``t0`` — count from
    the first of them; :meth:`LiveImitation.extend` reads them from the stream's first frame.
    """
    moved = dict(stack)
    for name in ("t_start", "t_end"):
        if isinstance(moved.get(name), int | float):
            moved[name] += offset
    tasks = []
    for task in stack.get("tasks") or []:
        parameters = task.get("parameters") or {}
        if isinstance(parameters.get("t0"), int | float):
            task = {**task, "parameters": {**parameters, "t0": parameters["t0"] + offset}}
        tasks.append(task)
    moved["tasks"] = tasks
    return moved


def _defect(doing: str) -> StreamEnd:
    """The end of a stream on a defect of ours while ``doing``: logged with its traceback
    under a stream id the client is told to quote."""
    stream_id = uuid.uuid4().hex
    logger.exception("stream %s failed %s", stream_id, doing)
    detail = f"internal error; the stream is closed (quote stream id {stream_id})"
    return StreamEnd(detail, INTERNAL_ERROR)


def _renew_pool(websocket: WebSocket, pool: Executor) -> None:
    """A pool process died (killed, out of memory): a new pool for the worker's next streams."""
    state = websocket.app.state
    if state.stream_pool is pool:
        logger.error("the stream pool broke; starting a new one")
        state.stream_pool = stream_pool(state.settings)
        state.stream_pool.submit(int)


@dataclass(frozen=True)
class _EndedSegment:
    """An ended segment to imitate: its stack on the stream's clock, its end (exclusive), the
    frame it was decided at, and when that frame was read off the socket (``perf_counter``)."""

    stack: dict[str, Any]
    stop: int
    decided: int
    received: float


class _Imitator:
    """Runs a stream's ended segments on another robot in order, on the stream pool, each from
    where the previous one left the imitator, and sends their configurations
    (``imitation`` messages). The sender only :meth:`queue` s; at most ``limit`` wait."""

    def __init__(
        self,
        websocket: WebSocket,
        segmenter: StreamSegmenter,
        robot: RobotModel,
        limit: int,
        timing: StreamTiming,
        sending: asyncio.Lock,
    ) -> None:
        self.websocket, self.segmenter, self.robot = websocket, segmenter, robot
        self.limit, self.timing, self.sending = limit, timing, sending
        self.backlog: asyncio.Queue[_EndedSegment | None] = asyncio.Queue()
        self.running: ConcurrentFuture[Any] | None = None
        self.failure: StreamEnd | None = None
        self.key: ImitationKey | None = None
        self.q, self.frames = robot.stance.copy(), 0  # the imitator at the first frame not run
        self.built: dict[ImitationKey, LiveImitation] = {}  # a thread pool's, this stream's

    def start(self, teacher_q0: np.ndarray) -> None:
        """The stream's first configuration: where the teacher's targets are mapped from."""
        teacher = self.segmenter.robot.source or self.segmenter.robot.name
        self.key = (teacher, self.robot.name, tuple(map(float, teacher_q0)), self.segmenter.dt)

    def _frame(self, t: float) -> int:
        return round((t - self.segmenter.t0) / self.segmenter.dt)

    def queue(
        self, pending: PendingEvent, stack: dict[str, Any], decided: int, received: float
    ) -> StreamEnd | None:
        """Queue an ended segment (``pending``, its stack document as the client gets it,
        decided at frame ``decided``, read at ``received``); why the stream must close if more
        than ``limit`` imitations would wait."""
        waiting = self.backlog.qsize() + (self.running is not None)
        if waiting >= self.limit:
            return StreamEnd(
                f"the server falls behind the stream: {waiting} imitations wait "
                "(stream_max_identifications); the stream is closed, retry later",
                TRY_AGAIN_LATER,
            )
        assert pending.t_end is not None
        start, stop = self._frame(pending.t_start), self._frame(pending.t_end) + 1
        offset = (start - pending.start) * self.segmenter.dt  # its frames' first, in the stream
        ended = _EndedSegment(on_stream_clock(finite(stack), offset), stop, decided, received)
        self.backlog.put_nowait(ended)
        self.timing.imitations_waiting_max = max(self.timing.imitations_waiting_max, waiting + 1)
        return None

    def finish(self) -> None:
        """No more segments: :meth:`run` returns once the queued ones are imitated and sent."""
        self.backlog.put_nowait(None)

    def cancel(self) -> None:
        if self.running is not None:
            self.running.cancel()

    def _submit(self, segment: _EndedSegment) -> ConcurrentFuture[Any]:
        assert self.key is not None  # a segment ends after the first frame
        pool: Executor = self.websocket.app.state.stream_pool
        arguments = (self.key, self.q, self.frames, segment.stack, segment.stop)
        try:
            if isinstance(pool, ProcessPoolExecutor):
                return pool.submit(imitate_segment, *arguments)
            return pool.submit(imitate_segment, *arguments, self.built)
        except BrokenExecutor:
            _renew_pool(self.websocket, pool)
            raise

    async def _imitate(self, segment: _EndedSegment) -> list[dict[str, Any]]:
        """The messages of one segment's imitation (an ``error`` event if it cannot run; none
        if its frames were covered already)."""
        if segment.stop <= self.frames:
            return []
        pool = self.websocket.app.state.stream_pool
        self.running = self._submit(segment)
        try:
            rows, q, seconds = await asyncio.wrap_future(self.running)
        except SotseqError as exc:  # the stack cannot run on the imitator: the next covers it
            return [{"type": "error", "detail": one_line(f"imitation on {self.robot.name}: {exc}")}]
        except BrokenExecutor:
            _renew_pool(self.websocket, pool)
            raise
        finally:
            self.running = None
        self.timing.imitation.add(seconds)
        start, self.q, self.frames = self.frames, q, segment.stop
        delay = segment.decided - (segment.stop - 1)
        self.timing.decision_delay.add(delay * self.segmenter.dt)
        return [
            {
                "type": "imitation",
                "robot": self.robot.name,
                "start": start + first,
                "t_start": self.segmenter.t0 + (start + first) * self.segmenter.dt,
                "q": rows[first : first + IMITATION_MESSAGE_FRAMES].tolist(),
                "decision_delay_frames": delay,
            }
            for first in range(0, len(rows), IMITATION_MESSAGE_FRAMES)
        ]

    async def run(self, on_failure: Any) -> None:
        while (segment := await self.backlog.get()) is not None:
            try:
                messages = await self._imitate(segment)
            except Exception:  # a defect, not the client's: say so, log it, end the stream
                self.failure = _defect("imitating")
                on_failure(self.failure)
                return
            for message in messages:
                if message["type"] == "imitation":
                    message["latency_ms"] = (time.perf_counter() - segment.received) * 1e3
                try:
                    async with self.sending:
                        await _send(self.websocket, message)
                except (WebSocketDisconnect, OSError):  # the client went away
                    on_failure(None)
                    return
            if messages and messages[-1]["type"] == "imitation":
                self.timing.imitation_latency.add(time.perf_counter() - segment.received)


class _Sender:
    """Sends a stream's answers in order: each decided event once its identification is done
    (completed in decision order), each error event in its place. The frame path only
    :meth:`queue` s; identifications run on ``pool``, at most ``limit`` waiting. Each ended
    segment, identified, goes to the ``imitator`` if the stream imitates."""

    def __init__(
        self,
        websocket: WebSocket,
        segmenter: StreamSegmenter,
        pool: Executor,
        limit: int,
        timing: StreamTiming,
        sending: asyncio.Lock,
        imitator: _Imitator | None = None,
    ) -> None:
        self.websocket, self.segmenter, self.pool = websocket, segmenter, pool
        self.limit, self.timing = limit, timing
        self.sending, self.imitator = sending, imitator
        self.outbox: asyncio.Queue[_Outgoing | None] = asyncio.Queue()
        self.waiting: set[ConcurrentFuture[Any]] = set()  # identifications not yet sent
        self.failure: StreamEnd | None = None  # a defect of ours: the stream must close
        self.key = identifier_key(segmenter)

    def submit(self, pending: PendingEvent) -> ConcurrentFuture[tuple[IdentifiedSegment, float]]:
        """The identification of ``pending`` on the pool (a broken pool is replaced for the
        worker's next streams, and this stream ends with an internal error)."""
        try:
            if isinstance(self.pool, ProcessPoolExecutor):
                return self.pool.submit(_identify_in_process, self.key, pending)
            return self.pool.submit(_identify_timed, self.segmenter.identifier, pending)
        except BrokenExecutor:
            _renew_pool(self.websocket, self.pool)
            raise

    def queue_events(self, pending: list[PendingEvent], received: float) -> StreamEnd | None:
        """Queue decided events, their identifications submitted to the pool; why the stream
        must close if more than ``limit`` identifications would wait."""
        for event in pending:
            identification = None
            if event.needs_identification:
                if len(self.waiting) >= self.limit:
                    return StreamEnd(
                        f"the server falls behind the stream: {len(self.waiting)} "
                        "identifications wait (stream_max_identifications); the stream is "
                        "closed, retry later",
                        TRY_AGAIN_LATER,
                    )
                identification = self.submit(event)
                self.waiting.add(identification)
                self.timing.waiting_max = max(self.timing.waiting_max, len(self.waiting))
            decided = self.segmenter.n - 1
            self.outbox.put_nowait(_Outgoing(received, decided, event, identification))
        return None

    def queue_document(self, document: dict[str, Any], received: float) -> None:
        self.outbox.put_nowait(_Outgoing(received, document=document))

    def finish(self) -> None:
        """No more answers: :meth:`run` returns once the queued ones are sent."""
        self.outbox.put_nowait(None)

    def cancel(self) -> None:
        """Identifications not started are dropped (running ones finish on the pool)."""
        for identification in self.waiting:
            identification.cancel()

    async def run(self, on_failure: Any) -> None:
        while (outgoing := await self.outbox.get()) is not None:
            document = outgoing.document
            if outgoing.pending is not None:
                try:
                    document = await self._complete(outgoing)
                except Exception:  # a defect, not the client's: say so, log it, end the stream
                    self.failure = _defect("identifying")
                    on_failure(self.failure)
                    return
                overflow = self._imitate(outgoing, document)
                if overflow is not None:
                    self.failure = overflow
                    on_failure(overflow)
                    return
            assert document is not None
            try:
                async with self.sending:
                    await _send(self.websocket, document)
            except (WebSocketDisconnect, OSError):  # the client went away
                on_failure(None)
                return
            if outgoing.pending is not None:
                self.timing.event.add(time.perf_counter() - outgoing.received)

    async def _complete(self, outgoing: _Outgoing) -> dict[str, Any]:
        pending, identification = outgoing.pending, outgoing.identification
        assert pending is not None
        identified = None
        if identification is not None:
            try:
                identified, seconds = await asyncio.wrap_future(identification)
            except SotseqError as exc:  # the client's frames cannot be identified
                self.segmenter.skip(pending)
                return {"type": "error", "detail": one_line(str(exc))}
            except BrokenExecutor:
                _renew_pool(self.websocket, self.pool)
                raise
            finally:
                self.waiting.discard(identification)
            self.timing.identification.add(seconds)
        return self.segmenter.complete(pending, identified).to_json()

    def _imitate(self, outgoing: _Outgoing, document: dict[str, Any]) -> StreamEnd | None:
        """An ended segment's stack to the imitator, if the stream imitates (before its event
        is sent: the imitation starts at once)."""
        pending = outgoing.pending
        if self.imitator is None or pending is None or pending.type != "segment_ended":
            return None
        if "stack" not in document:  # its identification failed: the next segment covers it
            return None
        return self.imitator.queue(pending, document["stack"], outgoing.decided, outgoing.received)


async def _serve_stream(
    websocket: WebSocket,
    segmenter: StreamSegmenter,
    settings: ServiceSettings,
    imitator_robot: RobotModel | None = None,
) -> None:
    """Receive frames until ``end`` or disconnect; answer with the events they decide, in
    order, each once identified (:class:`_Sender`), and with ``imitator_robot``, the ended
    segments' imitations (:class:`_Imitator`).

    A malformed message is an ``error`` event and the stream goes on; a defect of ours closes
    it with a stream id in the log. See the module doc for what else ends a stream.
    """
    reader = _Reader(websocket, settings, segmenter.dt)
    timing = StreamTiming(imitating=imitator_robot is not None)
    lock = asyncio.Lock()  # one message at a time: events and imitations share the socket
    limit = settings.stream_max_identifications
    imitator = None
    if imitator_robot is not None:
        imitator = _Imitator(websocket, segmenter, imitator_robot, limit, timing, lock)
    pool = websocket.app.state.stream_pool
    sender = _Sender(websocket, segmenter, pool, limit, timing, lock, imitator)
    reading = asyncio.create_task(reader.run())
    sending = asyncio.create_task(sender.run(reader.stop))
    imitating = asyncio.create_task(imitator.run(reader.stop)) if imitator else None
    try:
        while (next_message := await reader.next()) is not None:
            received, read_at = next_message
            try:
                message = read_message(received, settings.stream_max_message_bytes)
                if message.get("type") == "end":
                    overflow = sender.queue_events(segmenter.close_pending(), read_at)
                    if overflow is not None:
                        reader.stop(overflow)
                        break
                    sender.finish()
                    await sending
                    if sender.failure is not None:
                        break
                    if imitator is not None and imitating is not None:
                        imitator.finish()
                        await imitating
                        if imitator.failure is not None:
                            break
                    await _send(
                        websocket, {"type": "closed", "frames": segmenter.n, **timing.summary()}
                    )
                    await websocket.close()
                    return
                t, q = frame_of(message)
                began = time.perf_counter()
                pending = segmenter.push_pending(t, q)
                timing.processing.add(time.perf_counter() - began)
                if imitator is not None and imitator.key is None and segmenter.n == 1:
                    imitator.start(segmenter.rows[-1])  # the first configuration
                overflow = sender.queue_events(pending, read_at)
                timing.frame.add(time.perf_counter() - read_at)
                if overflow is not None:
                    reader.stop(overflow)
                    break
            except SotseqError as exc:
                sender.queue_document({"type": "error", "detail": one_line(str(exc))}, read_at)
            except Exception:  # a defect, not the client's: say so, log it, end the stream
                stream_id = uuid.uuid4().hex
                logger.exception("stream %s failed", stream_id)
                detail = f"internal error; the stream is closed (quote stream id {stream_id})"
                reader.stop(StreamEnd(detail, INTERNAL_ERROR))
                break
        reason = reader.closing.result() if reader.closing.done() else None
        sending.cancel()
        if imitating is not None:
            imitating.cancel()
        if reason is not None:
            await _close_with_error(websocket, reason.detail, reason.code)
    finally:
        reading.cancel()
        sending.cancel()
        sender.cancel()
        if imitator is not None and imitating is not None:
            imitating.cancel()
            imitator.cancel()
