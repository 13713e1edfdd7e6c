"""``POST /v1/segment``: a motion cut into labelled stack instances by a sequence model."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from service.compute import SEGMENTATION_SHARE, check_memory, off_loop
from service.dependencies import (
    AppSettings,
    ComputeSlots,
    ModelFolders,
    RequestDeadline,
    StoredModel,
    model_named,
)
from service.errors import COMPUTE_ERRORS
from service.inputs import identification_estimate, motion_of
from service.middleware import ParsedBodyRoute
from service.schemas import SegmentRequest
from sotseq.motion import Motion
from sotseq.sequences.segmentation import segmentation_to_json

router = APIRouter(tags=["recognition"], route_class=ParsedBodyRoute)


@router.post("/segment", responses=COMPUTE_ERRORS)
async def segment(
    body: SegmentRequest,
    settings: AppSettings,
    folders: ModelFolders,
    compute: ComputeSlots,
    deadline: RequestDeadline,
) -> dict[str, Any]:
    """Segment a motion into labelled stack instances (``sotseq/segments/v1``)."""

    def read() -> tuple[StoredModel, Motion]:
        stored = model_named(body.model, folders)
        return stored, motion_of(body.motion.document(), settings.max_frames)

    stored, motion = await off_loop(read, deadline, "reading the motion")
    estimate = round(SEGMENTATION_SHARE * identification_estimate(motion))
    check_memory(estimate, settings.max_request_bytes, "segmenting this motion")
    segmentation = await compute.run(
        lambda: stored.model.segment(motion), deadline, "the segmentation"
    )
    return segmentation_to_json(segmentation)
