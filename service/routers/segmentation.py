"""``POST /v1/segment``: a motion cut into labelled stack instances by a sequence model."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from service.dependencies import AppSettings, ComputeSlots, ModelFolders, model_named
from service.errors import ERRORS
from service.inputs import motion_of
from service.schemas import SegmentRequest
from sotseq.sequences.segmentation import segmentation_to_json

router = APIRouter(tags=["recognition"])


@router.post("/segment", responses=ERRORS)
def segment(
    body: SegmentRequest, settings: AppSettings, folders: ModelFolders, compute: ComputeSlots
) -> dict[str, Any]:
    """Segment a motion into labelled stack instances (``sotseq/segments/v1``)."""
    model = model_named(body.model, folders).model
    motion = motion_of(body.motion.document(), settings.max_frames)
    with compute:
        segmentation = model.segment(motion)
    return segmentation_to_json(segmentation)
