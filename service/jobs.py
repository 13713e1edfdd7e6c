"""Training jobs: run in a thread pool, their status kept as JSON files beside the models.

Status files (``<model_dir>/.jobs/<id>.json``, written atomically) let any uvicorn worker
answer ``GET /v1/jobs/{id}``, whichever worker runs the job.
"""

from __future__ import annotations

import json
import logging
import threading
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from sotseq.errors import SotseqError
from sotseq.io.atomic import atomic_write

logger = logging.getLogger(__name__)


class JobStore:
    """Queue training work and keep each job's status (queued → running → done | failed)."""

    def __init__(self, folder: Path, workers: int) -> None:
        self.folder = folder
        self.pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sotseq-train")
        self.lock = threading.Lock()

    def _path(self, job_id: str) -> Path:
        return self.folder / f"{job_id}.json"

    def _write(self, job_id: str, **fields: Any) -> None:
        with self.lock:
            status = self.get(job_id) or {}
            status.update(fields)
            self.folder.mkdir(parents=True, exist_ok=True)
            with atomic_write(self._path(job_id), "w") as handle:
                json.dump(status, handle)

    def get(self, job_id: str) -> dict[str, Any] | None:
        """The job's status, or None for an unknown id."""
        try:
            uuid.UUID(job_id)
            return dict(json.loads(self._path(job_id).read_text()))
        except (ValueError, OSError):
            return None

    def submit(self, model: str, work: Callable[[Callable[[float], None]], None]) -> str:
        """Queue ``work(progress)``; it reports progress in [0, 1]. Returns the job id."""
        job_id = str(uuid.uuid4())
        self._write(job_id, id=job_id, status="queued", model=model, progress=0.0, detail=None)

        def run() -> None:
            self._write(job_id, status="running")
            try:
                work(lambda fraction: self._write(job_id, progress=round(fraction, 4)))
            except SotseqError as exc:
                self._write(job_id, status="failed", detail=str(exc))
            except Exception as exc:  # a job must end in a status, whatever happened
                logger.exception("training job %s failed", job_id)
                self._write(job_id, status="failed", detail=f"internal error: {exc!r}")
            else:
                self._write(job_id, status="done", progress=1.0)

        self.pool.submit(run)
        return job_id

    def shutdown(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
