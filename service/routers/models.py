"""``/v1/models`` and ``/v1/jobs``: sequence models, and the jobs that train them.

Training and deleting need the API key when one is configured; shipped models are read-only.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Depends, HTTPException
from fastapi.responses import Response

from service.dependencies import (
    AppSettings,
    ModelFolders,
    ModelInPath,
    TrainingJobs,
    require_key,
)
from service.errors import ERRORS
from service.inputs import motion_of
from service.schemas import Job, ModelInfo, Problem, TrainRequest
from sotseq.errors import SotseqError
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import load_robot
from sotseq.sequences.sequence_model import (
    MODELS_DIR,
    SequenceModel,
    find_model,
    known_models,
    load_model,
    train_model,
)

logger = logging.getLogger(__name__)

router = APIRouter(tags=["models"])


def info(name: str, model: SequenceModel, path: Path) -> dict[str, Any]:
    """The listing entry of a model (:class:`~service.schemas.ModelInfo`)."""
    return {
        "name": name,
        "robot": model.robot,
        "labels": list(model.labels),
        "effectors": list(model.effectors),
        "supervised": model.supervised,
        "shipped": path.parent.resolve() == MODELS_DIR.resolve(),
        "metadata": model.metadata,
    }


@router.get("/models", response_model=list[ModelInfo])
def models(folders: ModelFolders) -> list[dict[str, Any]]:
    """Models in the model directory and shipped with the package (corrupt files skipped)."""
    listing = []
    for name in known_models(folders):
        try:
            path = find_model(name, folders)
            listing.append(info(name, load_model(path), path))
        except SotseqError as exc:
            logger.warning("skipping model %s: %s", name, exc)
    return listing


@router.get("/models/{name}", responses={404: {"model": Problem}, **ERRORS})
def model(stored: ModelInPath) -> dict[str, Any]:
    """The model file (``sotseq/sequence-model/v1``)."""
    return stored.model.to_json()


@router.post(
    "/models",
    status_code=202,
    response_model=Job,
    dependencies=[Depends(require_key)],
    responses={401: {"model": Problem}, 409: {"model": Problem}, **ERRORS},
)
def train(
    body: TrainRequest, settings: AppSettings, folders: ModelFolders, jobs: TrainingJobs
) -> dict[str, Any]:
    """Train a model from demonstrations, as a job (poll ``status_url``)."""
    if body.name in known_models(folders):
        raise HTTPException(409, f"model {body.name!r} exists; DELETE it first")
    if not body.labels and body.states is None:
        raise HTTPException(400, "unlabelled training needs 'states'")
    motions = [motion_of(demo.document(), settings.max_frames) for demo in body.demonstrations]
    if body.labels:
        for i, motion in enumerate(motions):
            if not motion.truth or not motion.truth.get("segments"):
                raise HTTPException(400, f"demonstration {i} has no labelled segments")
    load_candidates(load_robot(motions[0].robot)).check(body.effectors)
    model_dir = settings.model_dir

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
        model_dir.mkdir(parents=True, exist_ok=True)
        trained.save(model_dir / f"{body.name}.json")

    return job_status(jobs.submit(body.name, work), jobs)


@router.get("/jobs/{job_id}", response_model=Job, responses={404: {}})
def job_status(job_id: str, jobs: TrainingJobs) -> dict[str, Any]:
    status = jobs.get(job_id)
    if status is None:
        raise HTTPException(404, f"unknown job {job_id!r}")
    return {**status, "status_url": f"/v1/jobs/{job_id}"}


@router.delete(
    "/models/{name}",
    status_code=204,
    dependencies=[Depends(require_key)],
    responses={401: {"model": Problem}, 403: {"model": Problem}, 404: {"model": Problem}},
)
def delete(stored: ModelInPath, settings: AppSettings) -> Response:
    """Delete a trained model (shipped models cannot be deleted)."""
    if stored.path.parent.resolve() != settings.model_dir.resolve():
        raise HTTPException(
            403, f"model {stored.name!r} is shipped with sotseq and cannot be deleted"
        )
    stored.path.unlink(missing_ok=True)
    return Response(status_code=204)
