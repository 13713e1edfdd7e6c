"""The sotseq REST service: a thin FastAPI layer over the library's public functions.

:func:`create_app` builds one application from its settings, with the routers of
:mod:`service.routers`; :func:`run` serves it with uvicorn. Every
:class:`~sotseq.errors.SotseqError` becomes a 4xx whose ``detail`` is the library's message
(400 for bad input, 404 for unknown resources in the path, 413 for too-long motions and
bodies); pydantic rejects ill-typed bodies with 422 (:mod:`service.errors`). Bodies are read
strictly before any route sees them (:class:`~service.middleware.StrictBody`), every response
carries an ``X-Request-ID``, and an unexpected exception is a logged JSON 500 with that id
(:class:`~service.middleware.RequestIds`). Heavy requests compute off the event loop within a
deadline and a memory estimate (:mod:`service.compute`).
"""

from __future__ import annotations

import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from threadpoolctl import threadpool_limits

from service.compute import ComputePool
from service.errors import install_error_handlers
from service.jobs import JobStore
from service.middleware import RequestIds, StrictBody
from service.responses import FiniteJSONResponse
from service.routers import (
    bags,
    health,
    identification,
    mocap,
    models,
    robots,
    segmentation,
    stream,
)
from service.settings import ServiceSettings
from sotseq import __version__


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
    app.state.compute = ComputePool(settings.compute_slots)
    app.state.streams = 0  # open WebSocket streams (changed on the event loop only)
    # BLAS threads gain nothing on identification's small matrices (measured: same wall time,
    # twice the CPU), and steal the cores other requests and workers need. (Process-wide.)
    threadpool_limits(limits=settings.blas_threads, user_api="blas")
    uploads = frozenset({f"/v1{bags.UPLOAD_PATH}"})  # bodies read as bytes (a ROS bag)
    app.add_middleware(StrictBody, limit=settings.max_body_bytes, upload_paths=uploads)
    app.add_middleware(RequestIds)  # added last: the outermost, around everything else
    install_error_handlers(app)
    app.include_router(health.router)
    for resource in (robots, identification, segmentation, mocap, bags, models, stream):
        app.include_router(resource.router, prefix="/v1")
    return app


def run(host: str, port: int, settings: ServiceSettings | None = None) -> None:
    """Serve with uvicorn (``sotseq serve``).

    On SIGTERM uvicorn stops accepting, waits ``shutdown_timeout`` seconds for the requests in
    flight, then cancels them; computations still running are daemon threads, abandoned as
    the process exits.
    """
    import uvicorn

    settings = settings or ServiceSettings()
    options: dict[str, Any] = {
        "host": host,
        "port": port,
        "timeout_graceful_shutdown": settings.shutdown_timeout,
        # a stream message beyond this closes the connection (1009) before the app sees it;
        # up to it, a long message is the stream's own error event (stream_max_message_bytes)
        "ws_max_size": max(settings.stream_max_message_bytes * 4, 2**20),
    }
    if settings.workers > 1:  # each worker builds its app from the environment
        os.environ["SOTSEQ_MODEL_DIR"] = str(settings.model_dir)
        uvicorn.run("service.app:create_app", factory=True, workers=settings.workers, **options)
    else:
        uvicorn.run(create_app(settings), **options)


__all__ = ["create_app", "run"]
