"""Where independent pieces of work run: here, one after another, or as tasks on Dask.

The library's loops over independent items — the seeds of an evaluation, the demonstrations a
training segments, the files of a batch — take an :class:`Engine` and call
``engine.map(function, items)``. ``function`` must be picklable (a module-level function or a
:func:`functools.partial` of one), and so must the items and the results.

- :class:`SerialEngine`: in this process, in order; what the library does when given none.
- :class:`DaskEngine`: each item a task on Dask distributed — a ``LocalCluster`` of worker
  processes with one thread each (:meth:`DaskEngine.local`), or the workers of an existing
  scheduler (:meth:`DaskEngine.connect`). Every task runs with single-threaded BLAS and
  OpenMP, so W workers use W cores and no more. A worker lost mid-task (killed, out of memory)
  has its tasks rerun on the others by Dask's scheduler, up to
  ``distributed.scheduler.allowed-failures`` times (3 by default); then that item fails with
  ``KilledWorker``.

Dask is imported only when a :class:`DaskEngine` is opened: it adds a second to the start of
every command otherwise.
"""

from __future__ import annotations

import functools
import logging
import os
import uuid
from abc import ABC, abstractmethod
from asyncio import CancelledError
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Generic, TypeVar, cast

from sotseq.errors import SotseqError

logger = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

DEFAULT_CONNECT_TIMEOUT = 5.0  # [s] to reach a scheduler, and for it to have a worker
LOCAL_WORKER_CONFIG = {
    # Dask's statistical profiler samples every task's stack every 10 ms: ~6 % of a worker's
    # throughput on identify jobs (3.6 against 3.4 files/s, medians of 6 alternating runs),
    # for a dashboard nobody looks at on a local cluster.
    "distributed.worker.profile.enabled": False,
}


class EngineError(SotseqError):
    """A compute engine cannot be opened: no scheduler at the address, no workers, bad sizes."""


@dataclass(frozen=True)
class Outcome(Generic[R]):
    """What became of item ``index``: its ``value``, or the ``error`` it raised."""

    index: int
    value: R | None = None
    error: BaseException | None = None


class Engine(ABC):
    """Runs ``function`` over items; one obligation, :meth:`completed`.

    An engine is a context manager: leaving it closes what it opened (a local cluster).
    """

    @property
    @abstractmethod
    def workers(self) -> int:
        """How many items run at the same time."""

    @abstractmethod
    def completed(
        self, function: Callable[[T], R], items: Sequence[T]
    ) -> Generator[Outcome[R], None, None]:
        """The outcome of ``function(item)`` for every item, in the order they finish.

        An item that raises yields its error and the others go on. Closing the generator
        early cancels the items not started yet.
        """

    def map(
        self,
        function: Callable[[T], R],
        items: Sequence[T],
        progress: Callable[[int], None] | None = None,
    ) -> list[R]:
        """``[function(item) for item in items]``, in the order of ``items``.

        ``progress`` is called with the number of items finished so far. The first error an
        item raises is raised here, and the items not finished yet are cancelled.
        """
        results: list[R | None] = [None] * len(items)
        outcomes = self.completed(function, items)
        try:
            for done, outcome in enumerate(outcomes, start=1):
                if outcome.error is not None:
                    raise outcome.error
                results[outcome.index] = outcome.value
                if progress is not None:
                    progress(done)
        finally:
            outcomes.close()
        return cast(list[R], results)

    def close(self) -> None:  # noqa: B027 (a hook: only engines that open something close it)
        """Release what the engine opened (nothing, unless said otherwise)."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


class SerialEngine(Engine):
    """Every item in this process, one after another, in order."""

    @property
    def workers(self) -> int:
        return 1

    def completed(
        self, function: Callable[[T], R], items: Sequence[T]
    ) -> Generator[Outcome[R], None, None]:
        for index, item in enumerate(items):
            try:
                value = function(item)
            except Exception as exc:
                yield Outcome(index, error=exc)
            else:
                yield Outcome(index, value=value)


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _single_threaded(function: Callable[[T], R], item: T) -> R:
    """``function(item)`` with BLAS and OpenMP held to one thread (on a Dask worker)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return function(item)


def _task_name(function: Callable[..., Any]) -> str:
    while isinstance(function, functools.partial):
        function = function.func
    return getattr(function, "__name__", "task").strip("_") or "task"


class DaskEngine(Engine):
    """Items as tasks on a Dask distributed cluster (module doc).

    Open one with :meth:`local` or :meth:`connect`; ``DaskEngine(client)`` wraps a client the
    caller owns (it is not closed with the engine).
    """

    def __init__(self, client: Any, cluster: Any = None, owns_client: bool = False) -> None:
        self.client = client
        self._cluster = cluster
        self._owns_client = owns_client
        self._settings: Any = None  # the dask config a local cluster runs with

    @classmethod
    def local(cls, workers: int | None = None) -> DaskEngine:
        """A ``LocalCluster`` of ``workers`` processes (default :func:`available_cores`), one
        thread each, Dask's profiler off, its dashboard (with bokeh) on a free port; closed
        with the engine."""
        count = available_cores() if workers is None else workers
        if count < 1:
            raise EngineError(f"a local cluster needs at least 1 worker, not {count}")
        import dask
        from distributed import Client, LocalCluster

        _quiet_dask()
        # held while the cluster lives: a nanny restarting a worker passes it this config again
        settings = dask.config.set(LOCAL_WORKER_CONFIG)
        try:
            cluster = LocalCluster(
                n_workers=count,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port: never another cluster's 8787
                silence_logs=logging.WARNING,
            )
            try:
                client = Client(cluster)
            except BaseException:
                cluster.close()
                raise
        except BaseException:
            settings.__exit__(None, None, None)
            raise
        logger.info("local Dask cluster of %d workers at %s", count, cluster.scheduler_address)
        engine = cls(client, cluster, owns_client=True)
        engine._settings = settings
        return engine

    @classmethod
    def connect(cls, address: str, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> DaskEngine:
        """The workers of the scheduler at ``address`` (``tcp://HOST:8786``).

        Fails within about ``timeout`` [s] if no scheduler answers there or it has no worker,
        and at once if a worker cannot import sotseq.

        Raises:
            EngineError: saying which of these it is.
        """
        from distributed import Client

        _quiet_dask()
        try:
            client = Client(address, timeout=timeout)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise EngineError(
                f"cannot reach a Dask scheduler at {address!r} within {timeout:g} s: "
                f"{' '.join(str(exc).split())}"
            ) from None
        engine = cls(client, owns_client=True)
        try:
            engine._check_workers(address, timeout)
        except BaseException:
            client.close()
            raise
        return engine

    def _check_workers(self, address: str, timeout: float) -> None:
        """Wait for a worker, then make sure every worker runs sotseq (and which version)."""
        from sotseq import __version__

        try:
            self.client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise EngineError(
                f"the Dask scheduler at {address} has no worker (waited {timeout:g} s); start "
                f"some with `dask worker {address}` where sotseq is installed"
            ) from None
        try:
            versions = self.client.run(_sotseq_version)
        except Exception as exc:
            raise EngineError(
                f"the Dask workers of {address} cannot run sotseq (install sotseq "
                f"{__version__} there): {type(exc).__name__}: {' '.join(str(exc).split())}"
            ) from None
        other = {worker: v for worker, v in versions.items() if v != __version__}
        if other:
            logger.warning("workers run another sotseq than %s: %s", __version__, other)

    @property
    def workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    @property
    def address(self) -> str:
        """The scheduler's address."""
        return str(self.client.scheduler.address)

    def completed(
        self, function: Callable[[T], R], items: Sequence[T]
    ) -> Generator[Outcome[R], None, None]:
        from distributed import as_completed

        name = _task_name(function)
        futures = self.client.map(
            functools.partial(_single_threaded, function),
            list(items),
            key=[f"{name}-{i}-{uuid.uuid4().hex}" for i in range(len(items))],
        )
        pending = {future.key: (i, future) for i, future in enumerate(futures)}
        del futures
        try:
            for future in as_completed([future for _, future in pending.values()]):
                index, _ = pending.pop(future.key)
                try:
                    value = future.result()
                except (Exception, CancelledError) as exc:  # the remote error, or KilledWorker
                    yield Outcome(index, error=exc)
                else:
                    yield Outcome(index, value=value)
                finally:
                    future.release()
        finally:
            if pending:
                self.client.cancel([future for _, future in pending.values()])

    def close(self) -> None:
        try:
            if self._owns_client:
                self.client.close()
            if self._cluster is not None:
                self._cluster.close()
        finally:
            if self._settings is not None:
                self._settings.__exit__(None, None, None)
                self._settings = None


def _quiet_dask() -> None:
    """Dask's own INFO messages (a scheduler started, a worker registered) only when ours are
    shown too (``sotseq -v``); its warnings (a worker lost and restarted) always."""
    if not logger.isEnabledFor(logging.INFO):
        logging.getLogger("distributed").setLevel(logging.WARNING)


def _sotseq_version() -> str:
    from sotseq import __version__

    return __version__


def open_engine(
    scheduler: str | None = None,
    workers: int | None = None,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
) -> Engine:
    """The engine the options ask for: the workers of ``scheduler`` if given, a local cluster
    of ``workers`` processes if given, else :class:`SerialEngine`.

    Raises:
        EngineError: both are given (``workers`` sizes a local cluster only), or the engine
            cannot be opened.
    """
    if scheduler is not None and workers is not None:
        raise EngineError(
            "give a scheduler or a number of local workers, not both: a scheduler's cluster "
            "runs the tasks on its own workers"
        )
    if scheduler is not None:
        return DaskEngine.connect(scheduler, timeout=connect_timeout)
    if workers is not None:
        return DaskEngine.local(workers)
    return SerialEngine()
