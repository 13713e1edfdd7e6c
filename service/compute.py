"""Heavy work bounded in time and memory: compute slots, the request deadline, memory estimates.

A request that computes (identify, segment, bvh, actions, imitate) runs its work off the event
loop in a daemon thread (:func:`off_loop`), and its heaviest part holding one of the app's
compute slots (:meth:`ComputePool.run`). Both are bounded by the request's :class:`Deadline`
(``request_timeout`` seconds from the moment the route starts):

- waiting for a slot longer than the deadline is a 503 (``Retry-After``);
- a computation still running at the deadline is a 503 too. Python cannot stop a thread, and
  the library has no cancellation hooks, so the computation **finishes in the background and
  holds its slot until then**; its result is discarded. The slot count therefore still bounds
  the work in progress (and its memory); a deadline only frees the client and its connection.
- the threads are daemons: a server shutting down (SIGTERM) does not wait for them.

Before computing, :func:`check_memory` compares an estimate of the request's peak memory
(:func:`identification_bytes`) with ``max_request_bytes``: 413 with the figures beyond it.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

from fastapi import HTTPException

T = TypeVar("T")

# Peak bytes of identification per frame: the kinematics sweep keeps every candidate's
# (T, f, nv) Jacobian and the projections (T, nv, nv) arrays, a few of each alive at once.
# Measured (peak RSS growth of `identify_stack` on boxing, Talos: nv = 38, its 12 default
# candidates of 69 rows; 1 000, 4 000, 16 000 frames): 49–50 KiB per frame, linear in frames.
# The estimate BYTES_PER_NV2 · nv² + BYTES_PER_ROW_NV · rows · nv gives 53 KiB for it.
# Segmentation identifies segment after segment: measured 27–30 KiB per frame.
BYTES_PER_NV2 = 2 * 8  # two (nv, nv) float64 arrays per frame
BYTES_PER_ROW_NV = 12  # 1.5 copies of the stacked task Jacobians (rows × nv float64)
BYTES_FIXED = 16 * 2**20  # per request: model data, the library, arenas
SEGMENTATION_SHARE = 0.6  # of the identification estimate (measured 0.56–0.6)
# Imitation simulates the imitator frame after frame and keeps its (T, nq) configurations and
# the report's per-frame errors: measured (peak RSS growth of `imitate` then
# `imitation_report`, boxing segments from Talos onto G1, 4 001 and 8 001 frames) 8.2 and
# 12.2 MiB, about 1 KiB per frame more; the estimate gives 24 and 32 MiB.
IMITATION_BYTES_PER_FRAME = 2 * 2**10


@dataclass
class Deadline:
    """``seconds`` [s] from now; :meth:`remaining` counts down to 0."""

    seconds: float
    end: float = field(init=False)

    def __post_init__(self) -> None:
        self.end = time.monotonic() + self.seconds

    def remaining(self) -> float:
        return max(0.0, self.end - time.monotonic())


def _deadline_passed(deadline: Deadline, what: str) -> HTTPException:
    return HTTPException(
        503,
        f"{what} did not finish within the request deadline of {deadline.seconds:g} s "
        "(request_timeout); it finishes in the background and its result is discarded",
        headers={"Retry-After": str(max(1, round(deadline.seconds)))},
    )


def _start_daemon(
    work: Callable[[], T], done: Callable[[T | None, BaseException | None], None]
) -> None:
    def target() -> None:
        try:
            result = work()
        except BaseException as exc:  # handed to the request, re-raised there
            done(None, exc)
        else:
            done(result, None)

    threading.Thread(target=target, name="sotseq-compute", daemon=True).start()


async def _await_thread(
    work: Callable[[], T], deadline: Deadline, what: str, finished: Callable[[], None] | None
) -> T:
    """Run ``work`` in a daemon thread; its result, or 503 at the deadline."""
    loop = asyncio.get_running_loop()
    future: asyncio.Future[T] = loop.create_future()

    def settle(result: T | None, error: BaseException | None) -> None:
        if future.done():
            return
        if error is not None:
            future.set_exception(error)
        else:
            future.set_result(result)  # type: ignore[arg-type]

    def done(result: T | None, error: BaseException | None) -> None:
        if finished is not None:
            finished()
        with contextlib.suppress(RuntimeError):  # a closed loop: the server stopped meanwhile
            loop.call_soon_threadsafe(settle, result, error)

    try:
        _start_daemon(work, done)
    except BaseException:  # no thread (the process is out of them): give the slot back
        if finished is not None:
            finished()
        raise
    try:
        return await asyncio.wait_for(asyncio.shield(future), timeout=deadline.remaining())
    except TimeoutError:
        future.add_done_callback(_discard)
        raise _deadline_passed(deadline, what) from None


def _discard(future: asyncio.Future[Any]) -> None:
    if not future.cancelled():
        future.exception()  # retrieved: no "exception never retrieved" warning


async def off_loop(work: Callable[[], T], deadline: Deadline, what: str) -> T:
    """``work()`` off the event loop, without a slot (parsing, validation), within ``deadline``."""
    return await _await_thread(work, deadline, what, None)


@dataclass
class _Waiter:
    loop: asyncio.AbstractEventLoop
    future: asyncio.Future[None]
    granted: bool = False
    abandoned: bool = False


class ComputePool:
    """``slots`` computations at once, shared by every thread and event loop of the process.

    A slot is taken on the event loop (:meth:`acquire`, first come first served, within a
    timeout) and given back from whichever thread the computation ran in (:meth:`release`).
    """

    def __init__(self, slots: int) -> None:
        self.slots = slots
        self.busy = 0
        self._lock = threading.Lock()
        self._waiters: deque[_Waiter] = deque()

    @property
    def waiting(self) -> int:
        return len(self._waiters)

    async def acquire(self, timeout: float) -> bool:
        """Take a slot within ``timeout`` [s]; False if none came free in time."""
        loop = asyncio.get_running_loop()
        with self._lock:
            if self.busy < self.slots and not self._waiters:
                self.busy += 1
                return True
            waiter = _Waiter(loop, loop.create_future())
            self._waiters.append(waiter)
        try:
            await asyncio.wait_for(asyncio.shield(waiter.future), timeout=timeout)
        except TimeoutError:
            with self._lock:
                if not waiter.granted:
                    waiter.abandoned = True
                    self._waiters.remove(waiter)
                return waiter.granted
        except asyncio.CancelledError:  # the request was cancelled (disconnect, shutdown)
            with self._lock:
                granted = waiter.granted
                if not granted:
                    waiter.abandoned = True
                    self._waiters.remove(waiter)
            if granted:  # handed over meanwhile: pass it on
                self.release()
            raise
        return True

    def release(self) -> None:
        """Give a slot back (from any thread): to the first waiter, or to the pool."""
        with self._lock:
            while self._waiters:
                waiter = self._waiters.popleft()
                if waiter.abandoned:
                    continue
                waiter.granted = True
                try:
                    waiter.loop.call_soon_threadsafe(_wake, waiter.future)
                except RuntimeError:  # its loop has closed; try the next waiter
                    continue
                return
            self.busy -= 1

    async def run(self, work: Callable[[], T], deadline: Deadline, what: str) -> T:
        """``work()`` in a daemon thread holding a slot, within ``deadline`` (503 beyond).

        Past the deadline the thread goes on and keeps its slot until it returns.
        """
        if not await self.acquire(deadline.remaining()):
            raise HTTPException(
                503,
                f"all {self.slots} compute slot(s) stayed busy for the request deadline of "
                f"{deadline.seconds:g} s ({self.waiting} request(s) waiting); retry later",
                headers={"Retry-After": str(max(1, round(deadline.seconds)))},
            )
        return await _await_thread(work, deadline, what, self.release)


def _wake(future: asyncio.Future[None]) -> None:
    if not future.done():
        future.set_result(None)


def identification_bytes(frames: int, nv: int, rows: int) -> int:
    """Estimated peak memory [bytes] of identifying ``frames`` frames of a robot with ``nv``
    velocity coordinates against candidates of ``rows`` task rows in all (see the constants)."""
    per_frame = BYTES_PER_NV2 * nv * nv + BYTES_PER_ROW_NV * rows * nv
    return BYTES_FIXED + frames * per_frame


def imitation_bytes(frames: int) -> int:
    """Estimated peak memory [bytes] of imitating ``frames`` frames (the simulation and its
    report; recognising the stack first is an identification)."""
    return BYTES_FIXED + frames * IMITATION_BYTES_PER_FRAME


def check_memory(estimate: int, limit: int, what: str) -> None:
    """413 if ``estimate`` [bytes] is beyond ``limit`` (``max_request_bytes``)."""
    if estimate > limit:
        raise HTTPException(
            413,
            f"{what} would need about {estimate / 2**20:.0f} MiB, beyond the limit of "
            f"{limit / 2**20:.0f} MiB per request (max_request_bytes); send fewer frames "
            "or candidates",
        )
