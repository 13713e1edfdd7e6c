"""``/v1/models`` and ``/v1/jobs``: sequence models, and the jobs that train them.

Training and deleting need the API key when one is configured; shipped models are read-only.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException
from fastapi.responses import Response

from service.dependencies import (
    AppSettings,
    ModelFolders,
    TrainingJobs,
    require_key,
)
from service.errors import ERRORS
from service.inputs import motion_of
from service.jobs import NameTakenError, QueueFullError
from service.middleware import ParsedBodyRoute
from service.schemas import Job, ModelInfo, Problem, TrainRequest
from sotseq.sequences.sequence_model import (
    MODELS_DIR,
    ModelFileError,
    SequenceModel,
    UnknownModelError,
    check_training_inputs,
    delete_model,
    find_model,
    known_models,
    load_model,
    model_path,
    train_model,
)

logger = logging.getLogger(__name__)

router = APIRouter(tags=["models"], route_class=ParsedBodyRoute)


def shipped(path: Path) -> bool:
    """Whether the model file ``path`` is one shipped with sotseq (read-only)."""
    return path.parent.resolve() == MODELS_DIR.resolve()


def info(name: str, model: SequenceModel, path: Path) -> dict[str, Any]:
    """The listing entry of a model (:class:`~service.schemas.ModelInfo`)."""
    return {
        "name": name,
        "robot": model.robot,
        "labels": list(model.labels),
        "effectors": list(model.effectors),
        "supervised": model.supervised,
        "shipped": shipped(path),
        "metadata": model.metadata,
    }


def model_file(name: str, folders: ModelFolders) -> Path:
    """The file of the model named by the URL path, unread: 400 invalid name, 404 unknown."""
    try:
        return find_model(name, folders)
    except UnknownModelError as exc:
        raise HTTPException(404, str(exc)) from None
    except ModelFileError as exc:
        raise HTTPException(400, str(exc)) from None


ModelFile = Annotated[Path, Depends(model_file)]


def read_model(name: str, path: Path) -> SequenceModel:
    """The model in ``path``; ModelFileError naming the model, never the server's folders."""
    return load_model(path, source=f"{name}.json")


@router.get("/models", response_model=list[ModelInfo])
def models(folders: ModelFolders) -> list[dict[str, Any]]:
    """Models in the model directory and shipped with the package; a file that cannot be
    read is listed with only its name, ``shipped`` and the ``error`` that reading gave."""
    listing = []
    for name in known_models(folders):
        try:
            path = find_model(name, folders)
        except ModelFileError:  # deleted since it was listed
            continue
        try:
            listing.append(info(name, read_model(name, path), path))
        except ModelFileError as exc:
            logger.warning("model %s cannot be read: %s", name, exc)
            listing.append({"name": name, "shipped": shipped(path), "error": str(exc)})
    return listing


@router.get(
    "/models/{name}",
    responses={404: {"model": Problem}, 409: {"model": Problem}, **ERRORS},
)
def model(name: str, path: ModelFile) -> dict[str, Any]:
    """The model file (``sotseq/sequence-model/v1``); 409 if it is corrupt (DELETE it)."""
    try:
        return read_model(name, path).to_json()
    except ModelFileError as exc:
        raise HTTPException(
            409, f"model {name!r} cannot be read ({exc}); DELETE it and train it again"
        ) from None


@router.post(
    "/models",
    status_code=202,
    response_model=Job,
    dependencies=[Depends(require_key)],
    responses={
        401: {"model": Problem},
        409: {"model": Problem},
        503: {"model": Problem, "description": "the training queue is full"},
        **ERRORS,
    },
)
def train(
    body: TrainRequest, settings: AppSettings, folders: ModelFolders, jobs: TrainingJobs
) -> dict[str, Any]:
    """Train a model from demonstrations, as a job (poll ``status_url``).

    Everything the training needs is checked first (400 with the reason); 409 if the name
    exists or a job trains it already; 503 if the training queue is full.
    """
    motions = [motion_of(demo.document(), settings.max_frames) for demo in body.demonstrations]
    check_training_inputs(motions, body.name, body.labels, body.states, body.effectors)
    destination = model_path(body.name, settings.model_dir)

    def work(progress: Callable[[float], None]) -> None:
        trained = train_model(
            motions,
            body.name,
            labelled=body.labels,
            states=body.states,
            effectors=body.effectors,
            seed=body.seed,
            progress=lambda done: progress(done / len(motions)),
        )
        trained.save(destination, overwrite=False)

    try:
        job_id = jobs.submit(
            body.name,
            work,
            exists=lambda: body.name in known_models(folders),
            waiting=settings.training_queue,
        )
    except NameTakenError as exc:
        raise HTTPException(409, str(exc)) from None
    except QueueFullError as exc:
        raise HTTPException(503, str(exc), headers={"Retry-After": "30"}) from None
    return job_status(job_id, jobs)


@router.get("/jobs/{job_id}", response_model=Job, responses={404: {}})
def job_status(job_id: str, jobs: TrainingJobs) -> dict[str, Any]:
    status = jobs.get(job_id)
    if status is None:
        raise HTTPException(404, f"unknown job {job_id[:64]!r}")
    return {**status, "status_url": f"/v1/jobs/{job_id}"}


@router.delete(
    "/models/{name}",
    status_code=204,
    dependencies=[Depends(require_key)],
    responses={401: {"model": Problem}, 403: {"model": Problem}, 404: {"model": Problem}},
)
def delete(name: str, path: ModelFile, settings: AppSettings) -> Response:
    """Delete a trained model, corrupt or not (shipped models cannot be deleted)."""
    if path.parent.resolve() != settings.model_dir.resolve():
        raise HTTPException(403, f"model {name!r} is shipped with sotseq and cannot be deleted")
    with contextlib.suppress(UnknownModelError):  # deleted meanwhile: the same outcome
        delete_model(name, settings.model_dir)
    return Response(status_code=204)
