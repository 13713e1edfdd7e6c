"""Service settings, read from the environment (``SOTSEQ_*``) by pydantic-settings."""

from __future__ import annotations

from pathlib import Path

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
        compute_slots: identify/segment requests computed at once per worker (the rest wait);
            streams are not held back by it.
        blas_threads: BLAS threads per worker process.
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
