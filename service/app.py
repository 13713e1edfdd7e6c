"""The sotseq REST service: a thin FastAPI layer over the library's public functions.

:func:`create_app` builds one application from its settings, with the routers of
:mod:`service.routers`; :func:`run` serves it with uvicorn. Every
:class:`~sotseq.errors.SotseqError` becomes a 4xx whose ``detail`` is the library's message
(400 for bad input, 404 for unknown resources in the path, 413 for too-long motions and
bodies); pydantic rejects ill-typed bodies with 422. Heavy requests are plain ``def``
endpoints, which FastAPI runs in its thread pool.
"""

from __future__ import annotations

import os
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from threadpoolctl import threadpool_limits

from service.errors import library_error
from service.jobs import JobStore
from service.middleware import BodyLimit
from service.responses import FiniteJSONResponse
from service.routers import health, identification, mocap, models, robots, segmentation, stream
from service.settings import ServiceSettings
from sotseq import __version__
from sotseq.errors import SotseqError


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """On shutdown, cancel the training jobs still queued."""
    yield
    app.state.jobs.shutdown()


def create_app(settings: ServiceSettings | None = None) -> FastAPI:
    """The ASGI application; ``settings`` default to the environment (``SOTSEQ_*``).

    Its state (settings, training jobs, compute slots) lives in ``app.state``, read by the
    dependencies of :mod:`service.dependencies`.
    """
    settings = settings or ServiceSettings()
    app = FastAPI(
        title="sotseq",
        version=__version__,
        description="Recognise the stack of tasks, and sequences of stacks, behind humanoid "
        "motions. Motions are `sotseq/motion/v1` documents; see README.md.",
        lifespan=lifespan,
        default_response_class=FiniteJSONResponse,
    )
    app.state.settings = settings
    app.state.jobs = JobStore(settings.model_dir / ".jobs", settings.training_workers)
    # Identifications at once per worker: more only interleave (the GIL, and each one's
    # (T, nv, nv) arrays evicting the others' from cache) — measured 3× less throughput.
    app.state.compute = threading.BoundedSemaphore(settings.compute_slots)
    # BLAS threads gain nothing on identification's small matrices (measured: same wall time,
    # twice the CPU), and steal the cores other requests and workers need. (Process-wide.)
    threadpool_limits(limits=settings.blas_threads, user_api="blas")
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.exception_handler(SotseqError)(library_error)
    app.include_router(health.router)
    for resource in (robots, identification, segmentation, mocap, models, stream):
        app.include_router(resource.router, prefix="/v1")
    return app


def run(host: str, port: int, settings: ServiceSettings | None = None) -> None:
    """Serve with uvicorn (``sotseq serve``)."""
    import uvicorn

    settings = settings or ServiceSettings()
    if settings.workers > 1:  # each worker builds its app from the environment
        os.environ["SOTSEQ_MODEL_DIR"] = str(settings.model_dir)
        uvicorn.run(
            "service.app:create_app", factory=True, host=host, port=port, workers=settings.workers
        )
    else:
        uvicorn.run(create_app(settings), host=host, port=port)


__all__ = ["create_app", "run"]
