"""Request documents read into library objects, within the deployment's ``max_frames``, and
the memory estimate of computing on them (:func:`service.compute.identification_bytes`)."""

from __future__ import annotations

from typing import Any

from service.compute import identification_bytes
from service.dependencies import robot_named
from service.schemas import BvhIn
from sotseq.human.bvh import Recording, parse_bvh
from sotseq.human.retarget import SkeletonMap, skeleton_map_named
from sotseq.io.motion_files import motion_from_json
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import load_robot


def motion_of(document: dict[str, Any], max_frames: int) -> Motion:
    """The motion of a ``sotseq/motion/v1`` document, whose robot must be a registry robot."""
    robot = document.get("robot", "talos")
    robot_named(robot if isinstance(robot, str) else str(robot))
    return motion_from_json(document, max_frames=max_frames)


def recording_of(body: BvhIn, max_frames: int) -> tuple[Recording, SkeletonMap | None]:
    """The uploaded BVH recording, and the skeleton map it names or carries (None: guess)."""
    recording = parse_bvh(body.bvh, "the uploaded BVH", body.units, body.up, max_frames=max_frames)
    if body.skeleton_map is None:
        return recording, None
    if isinstance(body.skeleton_map, str):
        return recording, skeleton_map_named(body.skeleton_map)
    return recording, SkeletonMap.from_json(body.skeleton_map, source="the request")


def identification_estimate(
    motion: Motion, library: CandidateLibrary | None = None, frames: int | None = None
) -> int:
    """Estimated peak bytes of identifying ``motion`` (or ``frames`` frames of its robot)
    against ``library`` (default: the robot's candidates)."""
    robot = load_robot(motion.robot)
    library = library if library is not None else load_candidates(robot)
    rows = sum(task.dim for task in library)
    return identification_bytes(frames if frames is not None else motion.n_frames, robot.nv, rows)


def recording_estimate(recording: Recording) -> int:
    """Estimated peak bytes of identifying a recording retargeted onto the human model."""
    human = load_robot("human")
    rows = sum(task.dim for task in load_candidates(human))
    return identification_bytes(int(recording.positions.shape[0]), human.nv, rows)
