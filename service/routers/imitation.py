"""``POST /v1/imitate``: a teacher's motion run on another robot by the stack recognised on it."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

from service.compute import check_memory, off_loop
from service.dependencies import AppSettings, ComputeSlots, RequestDeadline, robot_named
from service.errors import IMITATION_ERRORS
from service.inputs import imitation_estimate, motion_of
from service.middleware import ParsedBodyRoute
from service.responses import finite
from service.schemas import ImitateRequest, ImitateResponse
from sotseq.identification import Stack, stack_to_json
from sotseq.imitation import TargetMapping, imitate, imitation_report, recognise
from sotseq.io.motion_files import motion_to_json
from sotseq.motion import Motion
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import RobotModel, load_robot
from sotseq.sequences.segmentation import segmentation_to_json

router = APIRouter(tags=["imitation"], route_class=ParsedBodyRoute)

RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"model": ImitateResponse, "description": "the imitated motion and its report"},
    **IMITATION_ERRORS,
}


def recognised_document(motion: Motion, mode: str) -> dict[str, Any]:
    """The stack or segments document recognised on ``motion`` (:func:`recognise`), as the
    client gets it (JSON: unidentifiable values are null), so that sending it back as
    ``stack`` imitates exactly the same."""
    source = recognise(motion, mode)
    document = stack_to_json(source) if isinstance(source, Stack) else segmentation_to_json(source)
    result: dict[str, Any] = finite(document)
    return result


@router.post("/imitate", response_model=None, responses=RESPONSES)
async def imitate_motion(
    body: ImitateRequest, settings: AppSettings, compute: ComputeSlots, deadline: RequestDeadline
) -> dict[str, Any]:
    """Recognise the stack of tasks, or the segments, of the teacher's motion (or take the
    ``stack`` sent) and run it on the robot ``on``: the imitator's motion, on the teacher's
    clock, the document recognised, and the report (``sotseq/imitation-report/v1``)."""
    if body.stack is not None and body.mode is not None:
        raise HTTPException(422, "send 'mode' (to recognise) or 'stack' (recognised), not both")

    def read() -> tuple[Motion, RobotModel, TargetMapping]:
        motion = motion_of(body.motion.document(), settings.max_frames)
        load_candidates(load_robot(motion.robot)).check(list(motion.contacts))
        imitator = robot_named(body.on)
        return motion, imitator, TargetMapping(body.mapping.frame, body.mapping.scale)

    motion, imitator, mapping = await off_loop(read, deadline, "reading the motion")
    estimate = imitation_estimate(motion, recognising=body.stack is None)
    check_memory(estimate, settings.max_request_bytes, "imitating this motion")

    def run() -> dict[str, Any]:
        if body.stack is not None:
            source, recognised = body.stack, None
        else:
            source = recognised = recognised_document(motion, body.mode or "auto")
        imitation = imitate(source, motion, imitator, mapping)
        return {
            "motion": motion_to_json(imitation.motion),
            "stack": recognised,
            "report": imitation_report(imitation),
        }

    return await compute.run(run, deadline, "the imitation")
