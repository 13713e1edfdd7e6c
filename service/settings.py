"""Service settings, read from the environment (``SOTSEQ_*``) by pydantic-settings."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict


class ServiceSettings(BaseSettings):
    """What an operator sets for a deployment; every field is ``SOTSEQ_<NAME>`` in the env.

    Attributes:
        model_dir: where trained models are written and looked up first (then the models
            shipped with the package, which cannot be deleted).
        max_frames: longest motion accepted by one request.
        max_body_bytes: largest request body accepted (413 beyond).
        api_key: when set, ``POST /v1/models`` and ``DELETE /v1/models/{name}`` need it in the
            ``X-API-Key`` header.
        workers: uvicorn worker processes for ``sotseq serve``.
        training_workers: training jobs run at once (the rest wait in the queue).
        training_queue: training jobs that may wait for a free training worker (each holds
            its demonstrations in memory); a submission beyond is refused with 503.
        compute_slots: identify/segment/bvh/actions/imitate requests computed at once per
            worker (the rest wait, up to ``request_timeout``); streams are not held back by it.
        blas_threads: BLAS threads per worker process.
        request_timeout: [s] deadline of an identify/segment/bvh/actions/imitate request, from the
            moment its body is read: waiting for a compute slot or computing beyond it is a
            503. A computation past its deadline finishes in the background, holding its
            slot (threads cannot be stopped); only its answer is dropped.
        max_request_bytes: estimated peak memory one identify/segment/actions/imitate request may
            need (frames × the robot's and candidates' per-frame arrays, see
            :mod:`service.compute`); 413 beyond, before any computing. With
            ``compute_slots`` it bounds the memory of the work in progress.
        shutdown_timeout: [s] ``sotseq serve`` waits for in-flight requests on SIGTERM before
            it cancels them and exits (computations in progress are abandoned).
        max_streams: WebSocket streams open at once per worker; one more gets an ``error``
            event and close code 1013 (try again later).
        stream_idle_timeout: [s] a stream receiving no message for this long is closed
            (``error`` event, code 1008).
        stream_max_message_bytes: largest stream message read; a longer one is an ``error``
            event and the stream goes on.
        stream_max_backlog: messages received but not yet processed on one stream (10 000:
            50 s at 200 Hz, ~10 MB); beyond, a client sending faster than the stream's rate
            gets a "too fast" ``error`` event (a server falling behind says so) and close
            code 1013, instead of a keepalive timeout.
        stream_pool: where a worker's streams identify their segments: ``process`` (a pool
            of processes; the frames, segmented on the event loop, never wait for the GIL)
            or ``thread``.
        stream_pool_size: processes (or threads) of that pool, shared by the worker's
            streams.
        stream_max_identifications: identifications one stream may have waiting, and
            imitations (``imitate=``); beyond (the pool cannot keep up with the segments it
            decides), an ``error`` event "the server falls behind" and close code 1013.
    """

    # An empty variable (SOTSEQ_API_KEY= in a compose file) means unset, not an empty key.
    model_config = SettingsConfigDict(env_prefix="SOTSEQ_", extra="ignore", env_ignore_empty=True)

    model_dir: Path = Path("models")
    max_frames: int = Field(default=120_000, ge=2)
    max_body_bytes: int = Field(default=64 * 2**20, ge=1024)
    api_key: SecretStr | None = None
    workers: int = Field(default=1, ge=1)
    training_workers: int = Field(default=1, ge=1)
    training_queue: int = Field(default=4, ge=0)
    compute_slots: int = Field(default=1, ge=1)
    blas_threads: int = Field(default=1, ge=1)
    request_timeout: float = Field(default=60.0, gt=0, le=3600)
    max_request_bytes: int = Field(default=2 * 2**30, ge=2**20)
    shutdown_timeout: int = Field(default=3, ge=0, le=600)
    max_streams: int = Field(default=32, ge=1)
    stream_idle_timeout: float = Field(default=60.0, gt=0)
    stream_max_message_bytes: int = Field(default=64 * 2**10, ge=1024)
    stream_max_backlog: int = Field(default=10_000, ge=10)
    stream_pool: Literal["process", "thread"] = "process"
    stream_pool_size: int = Field(default=1, ge=1)
    stream_max_identifications: int = Field(default=64, ge=1)
