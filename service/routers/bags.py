"""``POST /v1/bag``: the joint states of an uploaded ROS bag as a motion, and how it was read.

The body is the bag's bytes (``application/octet-stream``, within ``max_body_bytes``): a ROS 1
``.bag``, an ``.mcap`` file, or the ``.db3`` file of a ROS 2 SQLite bag folder (a folder is no
single upload; its metadata only repeats what the storage file holds). The options are query
parameters, as :func:`sotseq.io.bags.read_bag` takes them; the joint map is JSON text.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request

from service.dependencies import AppSettings, ComputeSlots, RequestDeadline
from service.errors import COMPUTE_ERRORS
from service.inputs import bag_of, joint_map_of
from service.middleware import UPLOAD_KEY, UPLOAD_TYPE, ParsedBodyRoute
from service.schemas import Problem
from sotseq.io.bags import DEFAULT_TOPIC, BagOptions
from sotseq.io.motion_files import motion_to_json

router = APIRouter(tags=["motion capture"], route_class=ParsedBodyRoute)

UPLOAD_PATH = "/bag"  # under /v1: the middleware reads its body as bytes, not JSON
BAG_BODY = {
    "requestBody": {
        "required": True,
        "description": "the bag: a ROS 1 .bag, an .mcap, or a ROS 2 SQLite .db3 file",
        "content": {UPLOAD_TYPE: {"schema": {"type": "string", "format": "binary"}}},
    }
}
Name = Annotated[str | None, Query(max_length=256)]


@router.post(
    UPLOAD_PATH,
    responses={**COMPUTE_ERRORS, 415: {"model": Problem, "description": "not octet-stream"}},
    openapi_extra=BAG_BODY,
)
async def import_bag(
    request: Request,
    settings: AppSettings,
    compute: ComputeSlots,
    deadline: RequestDeadline,
    topic: Annotated[str, Query(min_length=1, max_length=256)] = DEFAULT_TOPIC,
    robot: Annotated[str | None, Query(max_length=64)] = None,
    base_topic: Name = None,
    base_frame: Name = None,
    rate: Annotated[float | None, Query(ge=1.0, le=100_000.0, description="[Hz]")] = None,
    joint_map: Annotated[
        str | None, Query(max_length=65_536, description='JSON {"bag joint": "model joint"}')
    ] = None,
    hold_missing: bool = False,
    ignore_extra_joints: bool = False,
) -> dict[str, Any]:
    """Read a ROS bag's ``sensor_msgs/JointState`` topic (and the floating base) into a motion
    (``sotseq/motion/v1``) with the report of what was read (``sotseq/bag-report/v1``)."""
    data = request.scope.get("state", {}).get(UPLOAD_KEY)
    if not data:
        raise HTTPException(400, f"no bag: send its bytes as the body ({UPLOAD_TYPE})")
    options = BagOptions(
        topic=topic,
        base_topic=base_topic,
        base_frame=base_frame,
        rate=rate,
        joint_map=joint_map_of(joint_map),
        hold_missing=hold_missing,
        ignore_extra_joints=ignore_extra_joints,
    )

    def read() -> dict[str, Any]:
        result = bag_of(data, options, robot, settings.max_frames)
        return {"motion": motion_to_json(result.motion), "bag": result.report.to_json()}

    return await compute.run(read, deadline, "reading the bag")
