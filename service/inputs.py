"""Request documents read into library objects, within the deployment's ``max_frames``."""

from __future__ import annotations

from typing import Any

from service.dependencies import robot_named
from service.schemas import BvhIn
from sotseq.human.bvh import Recording, parse_bvh
from sotseq.human.retarget import SkeletonMap, skeleton_map_named
from sotseq.io.motion_files import motion_from_json
from sotseq.motion import Motion


def motion_of(document: dict[str, Any], max_frames: int) -> Motion:
    """The motion of a ``sotseq/motion/v1`` document, whose robot must be a registry robot."""
    robot_named(document.get("robot", "talos"))
    return motion_from_json(document, max_frames=max_frames)


def recording_of(body: BvhIn, max_frames: int) -> tuple[Recording, SkeletonMap | None]:
    """The uploaded BVH recording, and the skeleton map it names or carries (None: guess)."""
    recording = parse_bvh(body.bvh, "the uploaded BVH", body.units, body.up, max_frames=max_frames)
    if body.skeleton_map is None:
        return recording, None
    if isinstance(body.skeleton_map, str):
        return recording, skeleton_map_named(body.skeleton_map)
    return recording, SkeletonMap.from_json(body.skeleton_map, source="the request")
