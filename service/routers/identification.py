"""``POST /v1/identify``: the stack of tasks behind one motion."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from service.dependencies import AppSettings, ComputeSlots
from service.errors import ERRORS
from service.inputs import motion_of
from service.schemas import IdentifyRequest
from sotseq.identification import IdentificationSettings, identify_stack, stack_to_json
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import load_robot

router = APIRouter(tags=["recognition"])


@router.post("/identify", responses=ERRORS)
def identify(body: IdentifyRequest, settings: AppSettings, compute: ComputeSlots) -> dict[str, Any]:
    """Recognise the stack of tasks of a motion (``sotseq/stack/v1``)."""
    motion = motion_of(body.motion.document(), settings.max_frames)
    robot = load_robot(motion.robot)
    if body.library is None:
        library = load_candidates(robot)
    else:
        library = CandidateLibrary.from_json(robot, body.library, source="the request")
    if body.candidates is not None:
        library.check(body.candidates)
        library = library.subset(body.candidates)
    library.check(list(motion.contacts))
    identification = IdentificationSettings(window=body.window, noise_std=body.noise_std)
    with compute:
        stack = identify_stack(motion, library, settings=identification)
    return stack_to_json(stack)
