"""``/v1/bvh`` and ``/v1/actions``: motion-capture recordings and the human actions in them."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

from service.compute import check_memory, off_loop
from service.dependencies import AppSettings, ComputeSlots, RequestDeadline
from service.errors import COMPUTE_ERRORS
from service.inputs import identification_estimate, motion_of, recording_estimate, recording_of
from service.middleware import ParsedBodyRoute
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

router = APIRouter(tags=["motion capture"], route_class=ParsedBodyRoute)


@router.post("/bvh", responses=COMPUTE_ERRORS)
async def import_bvh(
    body: BvhIn, settings: AppSettings, compute: ComputeSlots, deadline: RequestDeadline
) -> dict[str, Any]:
    """Retarget a BVH recording onto the human model: the motion (``sotseq/motion/v1``)
    and the retargeting error per joint."""
    recording, skeleton = await off_loop(
        lambda: recording_of(body, settings.max_frames), deadline, "reading the BVH recording"
    )

    def convert() -> dict[str, Any]:
        result = retarget(recording, load_robot("human"), skeleton)
        return {"motion": motion_to_json(result.motion), "retargeting": result.report()}

    return await compute.run(convert, deadline, "the retargeting")


@router.post("/actions", responses=COMPUTE_ERRORS)
async def actions(
    body: ActionsRequest, settings: AppSettings, compute: ComputeSlots, deadline: RequestDeadline
) -> dict[str, Any]:
    """Movements of a human motion or recording: reaches, punches, walking
    (``sotseq/actions/v1``), with the retargeting report for a retargeted recording."""
    if (body.motion is None) == (body.recording is None):
        raise HTTPException(422, "send exactly one of 'motion' and 'recording'")
    if body.recording is not None:
        recording = body.recording
        parsed, skeleton = await off_loop(
            lambda: recording_of(recording, settings.max_frames),
            deadline,
            "reading the BVH recording",
        )
        check_memory(
            recording_estimate(parsed), settings.max_request_bytes, "analysing this recording"
        )
        cartesian = body.cartesian

        def recognise() -> dict[str, Any]:
            trajectories, result = recording_trajectories(
                parsed, load_robot("human"), skeleton, cartesian=cartesian
            )
            retargeting = result.report() if result is not None else None
            return {**actions_to_json(recognise_actions(trajectories)), "retargeting": retargeting}

        return await compute.run(recognise, deadline, "the action recognition")
    if body.cartesian:
        raise HTTPException(422, "'cartesian' applies to recordings only")
    assert body.motion is not None
    document = body.motion.document()
    motion = await off_loop(
        lambda: motion_of(document, settings.max_frames), deadline, "reading the motion"
    )
    check_memory(
        identification_estimate(motion), settings.max_request_bytes, "analysing this motion"
    )

    def recognise_motion() -> dict[str, Any]:
        trajectories = trajectories_from_context(prepare_identification(motion))
        return {**actions_to_json(recognise_actions(trajectories)), "retargeting": None}

    return await compute.run(recognise_motion, deadline, "the action recognition")
