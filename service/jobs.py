"""Training jobs: run in a thread pool, their status kept as JSON files beside the models.

Status files (``<model_dir>/.jobs/<id>.json``, written atomically) let any uvicorn worker
answer ``GET /v1/jobs/{id}``, whichever worker runs the job. Each status names its *owner*,
the :class:`JobStore` that runs it, which holds an exclusive ``flock`` on
``.jobs/.owner-<owner>.lock`` for as long as its process lives: the kernel drops the lock
when the process dies, even by ``kill -9``, so a job whose owner's lock is free was
interrupted, and is marked so (``failed``, detail :data:`INTERRUPTED`) — at start-up, and
whenever a submission finds it in the way. Submissions are registered under a lock shared
by every worker (``.jobs/.registry.lock``): one job per model name at a time.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import threading
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from sotseq.errors import SotseqError
from sotseq.io.atomic import atomic_write, remove_temporaries

logger = logging.getLogger(__name__)

FINAL_STATES = ("done", "failed")
INTERRUPTED = "interrupted: the service stopped before the job ended; submit it again"
KEPT_JOBS = 200  # status files of ended jobs kept (the newest); older ones are deleted


class NameTakenError(Exception):
    """The model name exists, or a job queued or running trains it (a 409)."""


class QueueFullError(Exception):
    """As many jobs wait as the deployment allows (a 503)."""


class JobStore:
    """Queue training work and keep each job's status (queued → running → done | failed).

    Args:
        folder: where status files go (``<model_dir>/.jobs``).
        workers: jobs run at once.
        models: the model folder the jobs write to (default: ``folder``'s parent); the
            temporaries of writes a crash interrupted are deleted from it at start-up.
        kept: status files of ended jobs kept.
    """

    def __init__(
        self, folder: Path, workers: int, models: Path | None = None, kept: int = KEPT_JOBS
    ) -> None:
        self.folder = folder
        self.models = folder.parent if models is None else models
        self.workers = workers
        self.kept = kept
        self.pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sotseq-train")
        self.lock = threading.RLock()  # status files and the registry, within this process
        self.owner = uuid.uuid4().hex
        self._pending: dict[str, Future[None]] = {}  # queued or running here
        self.folder.mkdir(parents=True, exist_ok=True)
        self._owner_fd = os.open(self._owner_lock(self.owner), os.O_CREAT | os.O_RDWR, 0o644)
        fcntl.flock(self._owner_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with self._registry():
            for status in self._statuses():
                self._interrupt_if_orphaned(status)
            if not self._other_owners_alive():  # no one else writes: what is left is stale
                for stale in [*remove_temporaries(self.models), *remove_temporaries(folder)]:
                    logger.warning("removed %s, left by an interrupted write", stale.name)
            self._prune()

    # --- status files -----------------------------------------------------------------------

    def _path(self, job_id: str) -> Path:
        return self.folder / f"{job_id}.json"

    def _write(self, job_id: str, **fields: Any) -> None:
        with self.lock:
            status = self.get(job_id) or {}
            status.update(fields)
            with atomic_write(self._path(job_id), "w") as handle:
                json.dump(status, handle)

    def get(self, job_id: str) -> dict[str, Any] | None:
        """The job's status, or None for an unknown id."""
        try:
            uuid.UUID(job_id)
            status = json.loads(self._path(job_id).read_text())
        except (ValueError, OSError):
            return None
        return status if isinstance(status, dict) else None

    def _statuses(self) -> Iterator[dict[str, Any]]:
        for path in self.folder.glob("*.json"):
            status = self.get(path.stem)
            if status is not None and status.get("id") == path.stem:
                yield status

    def _prune(self) -> None:
        """Delete the status files of ended jobs but the newest :attr:`kept`."""
        ended = []
        for path in self.folder.glob("*.json"):
            status = self.get(path.stem)
            with contextlib.suppress(OSError):
                if status is None or status.get("status") in FINAL_STATES:
                    ended.append((path.stat().st_mtime, path))
        ended.sort(reverse=True)
        for _, path in ended[self.kept :]:
            path.unlink(missing_ok=True)

    # --- owners: which process runs a job, and whether it still lives -----------------------

    def _owner_lock(self, owner: str) -> Path:
        return self.folder / f".owner-{owner}.lock"

    def _owner_alive(self, owner: object) -> bool:
        """Whether the JobStore ``owner`` still holds its lock (a dead one's file is removed)."""
        if owner == self.owner:
            return True
        if not isinstance(owner, str) or not owner.isalnum():
            return False
        path = self._owner_lock(owner)
        try:
            fd = os.open(path, os.O_RDWR)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        else:
            path.unlink(missing_ok=True)
            return False
        finally:
            os.close(fd)

    def _other_owners_alive(self) -> bool:
        owners = [p.name[len(".owner-") : -len(".lock")] for p in self.folder.glob(".owner-*.lock")]
        alive = [owner for owner in owners if owner != self.owner and self._owner_alive(owner)]
        return bool(alive)

    def _interrupt_if_orphaned(self, status: dict[str, Any]) -> bool:
        """Mark a job whose owner died as failed (:data:`INTERRUPTED`); whether it was so."""
        if status.get("status") in FINAL_STATES or self._owner_alive(status.get("owner")):
            return False
        logger.warning("training job %s was interrupted", status["id"])
        self._write(status["id"], status="failed", detail=INTERRUPTED)
        return True

    @contextlib.contextmanager
    def _registry(self) -> Iterator[None]:
        """Hold the lock that every worker's JobStore on this folder takes to register jobs."""
        with self.lock, (self.folder / ".registry.lock").open("a") as handle:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(handle.fileno(), fcntl.LOCK_UN)

    # --- jobs ---------------------------------------------------------------------------------

    def submit(
        self,
        model: str,
        work: Callable[[Callable[[float], None]], None],
        exists: Callable[[], bool] = lambda: False,
        waiting: int | None = None,
    ) -> str:
        """Queue ``work(progress)``; it reports progress in [0, 1]. Returns the job id.

        ``exists()``: whether the model is stored already. ``waiting``: jobs that may wait for
        a worker (default: no bound).

        Raises:
            NameTakenError: the model exists, or a live job (of any worker) trains it.
            QueueFullError: ``waiting`` jobs wait already.
        """
        with self._registry():
            for status in self._statuses():
                if status.get("model") != model or self._interrupt_if_orphaned(status):
                    continue
                if status.get("status") not in FINAL_STATES:
                    raise NameTakenError(
                        f"model {model!r} is being trained (job {status['id']}); wait for it "
                        "to end, or choose another name"
                    )
            if exists():
                raise NameTakenError(f"model {model!r} exists; DELETE it first")
            if waiting is not None and len(self._pending) >= self.workers + waiting:
                raise QueueFullError(
                    f"the training queue is full ({len(self._pending)} jobs queued or "
                    "running); retry later"
                )
            job_id = str(uuid.uuid4())
            self._write(
                job_id,
                id=job_id,
                status="queued",
                model=model,
                progress=0.0,
                detail=None,
                owner=self.owner,
            )
            self._pending[job_id] = self.pool.submit(self._run, job_id, work)
        return job_id

    def _run(self, job_id: str, work: Callable[[Callable[[float], None]], None]) -> None:
        try:
            self._write(job_id, status="running")
            work(lambda fraction: self._write(job_id, progress=round(fraction, 4)))
        except SotseqError as exc:
            self._write(job_id, status="failed", detail=str(exc))
        except Exception:  # a job must end in a status, whatever happened
            logger.exception("training job %s failed", job_id)
            self._write(
                job_id, status="failed", detail=f"internal error (job {job_id}, in the log)"
            )
        else:
            self._write(job_id, status="done", progress=1.0)
        finally:
            with self.lock:
                self._pending.pop(job_id, None)
                self._prune()

    def shutdown(self) -> None:
        """Cancel the jobs still queued (marked :data:`INTERRUPTED`); running ones go on."""
        self.pool.shutdown(wait=False, cancel_futures=True)
        with self.lock:
            for job_id, future in list(self._pending.items()):
                if future.cancelled():
                    self._write(job_id, status="failed", detail=INTERRUPTED)
                    self._pending.pop(job_id, None)
