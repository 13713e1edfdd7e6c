"""The sotseq REST service: a thin FastAPI layer over the library's public functions.

:func:`create_app` builds one application from its settings, with the routers of
:mod:`service.routers`; :func:`run` serves it with uvicorn. Every
:class:`~sotseq.errors.SotseqError` becomes a 4xx whose ``detail`` is the library's message
(400 for bad input, 404 for unknown resources in the path, 413 for too-long motions and
bodies); pydantic rejects ill-typed bodies with 422 (:mod:`service.errors`). Bodies are read
strictly before any route sees them (:class:`~service.middleware.StrictBody`), every response
carries an ``X-Request-ID``, and an unexpected exception is a logged JSON 500 with that id
(:class:`~service.middleware.RequestIds`). Heavy requests compute off the event loop within a
deadline and a memory estimate (:mod:`service.compute`). Several workers (``SOTSEQ_WORKERS``)
run under gunicorn, each on its own ``SO_REUSEPORT`` socket (:func:`run`).
"""

from __future__ import annotations

import socket
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from gunicorn.app.base import BaseApplication
from threadpoolctl import threadpool_limits
from uvicorn_worker import UvicornWorker

from service.compute import ComputePool
from service.errors import install_error_handlers
from service.jobs import JobStore
from service.middleware import RequestIds, SpreadConnections, StrictBody
from service.responses import FiniteJSONResponse
from service.routers import (
    bags,
    health,
    identification,
    imitation,
    mocap,
    models,
    robots,
    segmentation,
    stream,
)
from service.settings import ServiceSettings
from sotseq import __version__
from sotseq.errors import SotseqError


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start the streams' pool (a pool process takes a second to import the library); on
    shutdown, cancel the training jobs and stream identifications still queued."""
    app.state.stream_pool.submit(int)
    yield
    app.state.jobs.shutdown()
    app.state.stream_pool.shutdown(wait=False, cancel_futures=True)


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
    # The streams' identifications, off the event loop (service.routers.stream).
    app.state.stream_pool = stream.stream_pool(settings)
    # BLAS threads gain nothing on identification's small matrices (measured: same wall time,
    # twice the CPU), and steal the cores other requests and workers need. (Process-wide.)
    threadpool_limits(limits=settings.blas_threads, user_api="blas")
    uploads = frozenset({f"/v1{bags.UPLOAD_PATH}"})  # bodies read as bytes (a ROS bag)
    app.add_middleware(StrictBody, limit=settings.max_body_bytes, upload_paths=uploads)
    if settings.workers > 1:  # (run: each worker on its own SO_REUSEPORT socket)
        app.add_middleware(SpreadConnections, compute=app.state.compute)
    app.add_middleware(RequestIds)  # added last: the outermost, around everything else
    install_error_handlers(app)
    app.include_router(health.router)
    for resource in (robots, identification, segmentation, imitation, mocap, bags, models, stream):
        app.include_router(resource.router, prefix="/v1")
    return app


def run(host: str, port: int, settings: ServiceSettings | None = None) -> None:
    """Serve with uvicorn (``sotseq serve``); with ``workers`` > 1, under gunicorn.

    One worker is uvicorn in this process. Several are gunicorn's arbiter here and its
    uvicorn workers (``uvicorn-worker``), each listening on its own ``SO_REUSEPORT`` socket
    (gunicorn's ``reuse_port``): the kernel spreads new connections over the workers. One
    socket shared by all, as uvicorn's ``--workers`` does, lets whichever worker wakes first
    accept every connection that arrived at once (measured: 16 simultaneous clients on one
    of two workers). The kernel's split is random, and keep-alive connections stay where they
    landed: a worker whose computations queue closes its connections after answering, for
    its clients to be spread again (:class:`~service.middleware.SpreadConnections`). Each
    worker builds its own application from ``settings`` after the fork.

    On SIGTERM the server stops accepting, waits ``shutdown_timeout`` seconds for the
    requests in flight, then cancels them; computations still running are daemon threads,
    abandoned as the process exits.

    Raises:
        ServiceError: the address cannot be listened on (several workers).
    """
    import uvicorn

    settings = settings or ServiceSettings()
    options: dict[str, Any] = {
        "timeout_graceful_shutdown": settings.shutdown_timeout,
        # a stream message beyond this closes the connection (1009) before the app sees it;
        # up to it, a long message is the stream's own error event (stream_max_message_bytes)
        "ws_max_size": max(settings.stream_max_message_bytes * 4, 2**20),
    }
    if settings.workers == 1:
        uvicorn.run(create_app(settings), host=host, port=port, **options)
        return
    _check_address(host, port)
    _Gunicorn(settings, host, port, options).run()


class ServiceError(SotseqError):
    """The service cannot start (its address is taken)."""


def _check_address(host: str, port: int) -> None:
    """Fail now if ``host:port`` cannot be listened on, instead of in every worker: the
    workers' ``SO_REUSEPORT`` sockets would otherwise join another such server's silently."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        with socket.create_server((host, port), family=family):
            pass
    except OSError as exc:
        raise ServiceError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None


class _Gunicorn(BaseApplication):
    """gunicorn serving :func:`create_app` in ``settings.workers`` uvicorn workers."""

    def __init__(
        self, settings: ServiceSettings, host: str, port: int, options: dict[str, Any]
    ) -> None:
        address = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"  # an IPv6 host
        self.settings, self.address, self.options = settings, address, options
        super().__init__()

    def load_config(self) -> None:
        # uvicorn's own settings, as the one-worker server gets them
        config = {**UvicornWorker.CONFIG_KWARGS, **self.options}
        worker = type("SotseqUvicornWorker", (UvicornWorker,), {"CONFIG_KWARGS": config})
        for name, value in {
            "bind": [self.address],
            "workers": self.settings.workers,
            "worker_class": worker,
            "reuse_port": True,
            "graceful_timeout": self.settings.shutdown_timeout,
            "control_socket_disable": True,  # one per user's home: servers would share it
            "keepalive": 5,  # [s] idle keep-alive connections are kept, as uvicorn's default
        }.items():
            self.cfg.set(name, value)

    def load(self) -> FastAPI:  # in each worker, after the fork
        return create_app(self.settings)


__all__ = ["create_app", "run"]
