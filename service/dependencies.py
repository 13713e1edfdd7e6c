"""What routes get through ``Depends``: their app's state, the API key check, lookups by name.

Each app made by :func:`service.app.create_app` keeps its own settings, training jobs and
compute slots in ``app.state``; the dependencies read them from the app serving the request
(or the WebSocket), so two apps with different settings in one process share none of them.
"""

from __future__ import annotations

import secrets
from pathlib import Path
from typing import Annotated, NamedTuple

from fastapi import Depends, Header, HTTPException
from starlette.requests import HTTPConnection

from service.compute import ComputePool, Deadline
from service.jobs import JobStore
from service.settings import ServiceSettings
from sotseq.errors import UnknownRobotError
from sotseq.robots.model import RobotModel, known_robots, load_robot
from sotseq.sequences.sequence_model import (
    MODELS_DIR,
    ModelFileError,
    SequenceModel,
    UnknownModelError,
    find_model,
    load_model,
)


async def get_settings(connection: HTTPConnection) -> ServiceSettings:
    """The settings of the app serving the request."""
    settings: ServiceSettings = connection.app.state.settings
    return settings


async def get_jobs(connection: HTTPConnection) -> JobStore:
    """The app's training jobs."""
    jobs: JobStore = connection.app.state.jobs
    return jobs


async def get_compute_slots(connection: HTTPConnection) -> ComputePool:
    """The app's compute slots: run the heavy part of a request with ``await slots.run(...)``."""
    slots: ComputePool = connection.app.state.compute
    return slots


async def get_deadline(connection: HTTPConnection) -> Deadline:
    """The request's deadline: ``request_timeout`` seconds from now (its body is read)."""
    settings: ServiceSettings = connection.app.state.settings
    return Deadline(settings.request_timeout)


AppSettings = Annotated[ServiceSettings, Depends(get_settings)]
TrainingJobs = Annotated[JobStore, Depends(get_jobs)]
ComputeSlots = Annotated[ComputePool, Depends(get_compute_slots)]
RequestDeadline = Annotated[Deadline, Depends(get_deadline)]


async def get_model_folders(settings: AppSettings) -> list[Path]:
    """Where models are looked up: the model directory, then the models shipped with sotseq."""
    return [settings.model_dir, MODELS_DIR]


ModelFolders = Annotated[list[Path], Depends(get_model_folders)]


async def require_key(
    settings: AppSettings, x_api_key: Annotated[str | None, Header()] = None
) -> None:
    """401 unless the request carries the configured API key (none configured: no check)."""
    if settings.api_key is None:
        return
    expected = settings.api_key.get_secret_value().encode()
    if x_api_key is None or not secrets.compare_digest(x_api_key.encode(), expected):
        raise HTTPException(401, "missing or wrong API key (send it as X-API-Key)")


def robot_named(name: str, in_path: bool = False) -> RobotModel:
    """Registry robots only: a service never loads a URDF path a client names.

    An unknown name is an :class:`UnknownRobotError` (a 400), or a 404 if it is in the URL path.
    """
    if name not in known_robots():
        error = UnknownRobotError(name, known_robots())
        if in_path:
            raise HTTPException(404, str(error))
        raise error
    return load_robot(name)


def robot_in_path(name: str) -> RobotModel:
    """The robot named by the URL path (404 if unknown)."""
    return robot_named(name, in_path=True)


RobotInPath = Annotated[RobotModel, Depends(robot_in_path)]


class StoredModel(NamedTuple):
    """A sequence model found by name, and its file."""

    name: str
    model: SequenceModel
    path: Path


def model_named(name: str, folders: list[Path], in_path: bool = False) -> StoredModel:
    """The model called ``name`` in ``folders``; unknown is a 400, or a 404 in the URL path."""
    try:
        path = find_model(name, folders)
    except UnknownModelError as exc:
        raise HTTPException(404 if in_path else 400, str(exc)) from None
    except ModelFileError as exc:
        raise HTTPException(400, str(exc)) from None
    return StoredModel(name, load_model(path, source=f"{name}.json"), path)


def model_in_path(name: str, folders: ModelFolders) -> StoredModel:
    """The model named by the URL path (404 if unknown)."""
    return model_named(name, folders, in_path=True)


ModelInPath = Annotated[StoredModel, Depends(model_in_path)]
