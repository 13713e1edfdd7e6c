"""Request documents read into library objects, within the deployment's ``max_frames``, and
the memory estimate of computing on them (:func:`service.compute.identification_bytes`)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from service.compute import identification_bytes, imitation_bytes
from service.dependencies import robot_named
from service.schemas import BvhIn
from sotseq.errors import BagError
from sotseq.human.bvh import Recording, parse_bvh
from sotseq.human.retarget import SkeletonMap, skeleton_map_named
from sotseq.io.bags import BagImport, BagOptions, bag_suffix_of
from sotseq.io.files import parse_json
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


def imitation_estimate(motion: Motion, recognising: bool) -> int:
    """Estimated peak bytes of imitating ``motion``, after ``recognising`` its stack or
    segments (an identification, whose arrays are freed before the imitation runs)."""
    imitating = imitation_bytes(motion.n_frames)
    return max(identification_estimate(motion), imitating) if recognising else imitating


def recording_estimate(recording: Recording) -> int:
    """Estimated peak bytes of identifying a recording retargeted onto the human model."""
    human = load_robot("human")
    rows = sum(task.dim for task in load_candidates(human))
    return identification_bytes(int(recording.positions.shape[0]), human.nv, rows)


UPLOADED_BAG = "the uploaded bag"


def joint_map_of(text: str | None) -> dict[str, str] | None:
    """The joint map a request carries as JSON text (never a path: the service reads no file
    a client names)."""
    if text is None:
        return None
    document = parse_json(text, "the joint_map parameter", BagError)
    if not isinstance(document, dict):
        raise BagError('joint_map must be a JSON object {"bag joint name": "model joint name"}')
    return document


def bag_of(
    data: bytes | bytearray, options: BagOptions, robot: str | None, max_frames: int
) -> BagImport:
    """The motion of an uploaded bag, a single file — a ROS 1 bag, an MCAP file, or a ROS 2
    SQLite file (the ``.db3`` of a bag folder) — written to a temporary file, read, deleted.
    ``robot`` must be a registry robot (None: guessed from the joint names)."""
    if robot is not None:
        robot_named(robot)
    suffix = bag_suffix_of(bytes(data[:16]))
    if suffix is None:
        raise BagError(
            "the upload is not a ROS bag: send a ROS 1 .bag, an .mcap file, or the .db3 file of "
            "a ROS 2 SQLite bag"
        )
    with tempfile.TemporaryDirectory(prefix="sotseq-bag-") as folder:
        path = Path(folder) / f"upload{suffix}"
        path.write_bytes(data)
        return options.read(path, robot=robot, max_frames=max_frames, source=UPLOADED_BAG)
