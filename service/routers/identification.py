"""``POST /v1/identify``: the stack of tasks behind one motion."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from service.compute import check_memory, off_loop
from service.dependencies import AppSettings, ComputeSlots, RequestDeadline
from service.errors import COMPUTE_ERRORS
from service.inputs import identification_estimate, motion_of
from service.middleware import ParsedBodyRoute
from service.schemas import IdentifyRequest
from sotseq.identification import IdentificationSettings, identify_stack, stack_to_json
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import load_robot

router = APIRouter(tags=["recognition"], route_class=ParsedBodyRoute)


@router.post("/identify", responses=COMPUTE_ERRORS)
async def identify(
    body: IdentifyRequest, settings: AppSettings, compute: ComputeSlots, deadline: RequestDeadline
) -> dict[str, Any]:
    """Recognise the stack of tasks of a motion (``sotseq/stack/v1``)."""

    def read() -> tuple[Motion, CandidateLibrary]:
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
        return motion, library

    motion, library = await off_loop(read, deadline, "reading the motion")
    estimate = identification_estimate(motion, library)
    check_memory(estimate, settings.max_request_bytes, "identifying this motion")
    identification = IdentificationSettings(
        window=body.window, noise_std=body.noise_std, family=body.family
    )
    stack = await compute.run(
        lambda: identify_stack(motion, library, settings=identification),
        deadline,
        "the identification",
    )
    return stack_to_json(stack)
