"""``/v1/bvh`` and ``/v1/actions``: motion-capture recordings and the human actions in them."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

from service.dependencies import AppSettings, ComputeSlots
from service.errors import ERRORS
from service.inputs import motion_of, recording_of
from service.schemas import ActionsRequest, BvhIn
from sotseq.human.actions import (
    actions_to_json,
    recognise_actions,
    recording_trajectories,
    trajectories_from_context,
)
from sotseq.human.retarget import retarget
from sotseq.identification import prepare_identification
from sotseq.io.motion_files import motion_to_json
from sotseq.robots.model import load_robot

router = APIRouter(tags=["motion capture"])


@router.post("/bvh", responses=ERRORS)
def import_bvh(body: BvhIn, settings: AppSettings, compute: ComputeSlots) -> dict[str, Any]:
    """Retarget a BVH recording onto the human model: the motion (``sotseq/motion/v1``)
    and the retargeting error per joint."""
    recording, skeleton = recording_of(body, settings.max_frames)
    with compute:
        result = retarget(recording, load_robot("human"), skeleton)
    return {"motion": motion_to_json(result.motion), "retargeting": result.report()}


@router.post("/actions", responses=ERRORS)
def actions(body: ActionsRequest, settings: AppSettings, compute: ComputeSlots) -> dict[str, Any]:
    """Movements of a human motion or recording: reaches, punches, walking
    (``sotseq/actions/v1``), with the retargeting report for a retargeted recording."""
    if (body.motion is None) == (body.recording is None):
        raise HTTPException(422, "send exactly one of 'motion' and 'recording'")
    retargeting = None
    with compute:
        if body.recording is not None:
            recording, skeleton = recording_of(body.recording, settings.max_frames)
            trajectories, result = recording_trajectories(
                recording, load_robot("human"), skeleton, cartesian=body.cartesian
            )
            retargeting = result.report() if result is not None else None
        else:
            if body.cartesian:
                raise HTTPException(422, "'cartesian' applies to recordings only")
            assert body.motion is not None
            motion = motion_of(body.motion.document(), settings.max_frames)
            trajectories = trajectories_from_context(prepare_identification(motion))
        report = recognise_actions(trajectories)
    return {**actions_to_json(report), "retargeting": retargeting}
