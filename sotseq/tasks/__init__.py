"""Task kinds: one class per file, registered here by their ``kind`` key.

Adding a kind is one file with a :class:`~sotseq.tasks.task.Task` subclass (its per-frame
feature and Jacobian, and the same over a motion from :class:`KinematicArrays`), one line in
:data:`TASK_KINDS`, and one line in the Jacobian finite-difference test (the batched methods
are checked against the per-frame ones for every registered kind).
"""

from __future__ import annotations

import inspect
from typing import Any

from sotseq.errors import CandidateLibraryError, UnknownTaskKindError
from sotseq.robots.model import RobotModel
from sotseq.tasks.com_task import ComTask
from sotseq.tasks.frame_orientation_task import FrameOrientationTask
from sotseq.tasks.frame_pose_task import FramePoseTask
from sotseq.tasks.frame_position_task import FramePositionTask
from sotseq.tasks.gaze_task import GazeTask
from sotseq.tasks.posture_task import PostureTask
from sotseq.tasks.relative_position_task import RelativePositionTask
from sotseq.tasks.task import FrameTask, KinematicArrays, KinematicState, Task

TASK_KINDS: dict[str, type[Task]] = {
    cls.kind: cls
    for cls in (
        FramePositionTask,
        FrameOrientationTask,
        FramePoseTask,
        GazeTask,
        ComTask,
        RelativePositionTask,
        PostureTask,
    )
}


def build_task(robot: RobotModel, spec: dict[str, Any]) -> Task:
    """Build a task from a candidate-library entry ``{"name", "kind", <kind's arguments>}``.

    Raises:
        UnknownTaskKindError: ``kind`` is not registered.
        CandidateLibraryError: missing or unexpected arguments for the kind.
        UnknownFrameError / UnknownJointError: the entry names a frame or joint the robot lacks.
    """
    if not isinstance(spec, dict) or "name" not in spec or "kind" not in spec:
        raise CandidateLibraryError(f"a candidate needs 'name' and 'kind', got {spec!r}")
    kind = spec["kind"]
    if not isinstance(kind, str) or kind not in TASK_KINDS:
        raise UnknownTaskKindError(str(kind), TASK_KINDS)
    cls = TASK_KINDS[kind]
    arguments = {k: v for k, v in spec.items() if k not in ("name", "kind")}
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "robot", "name"}
    unexpected = set(arguments) - accepted
    if unexpected:
        raise CandidateLibraryError(
            f"candidate {spec['name']!r} ({kind}): unexpected fields {sorted(unexpected)}; "
            f"accepted: {sorted(accepted)}"
        )
    try:
        return cls(robot, str(spec["name"]), **arguments)
    except (TypeError, ValueError) as exc:
        raise CandidateLibraryError(f"candidate {spec['name']!r} ({kind}): {exc}") from exc


__all__ = [
    "TASK_KINDS",
    "ComTask",
    "FrameOrientationTask",
    "FramePoseTask",
    "FramePositionTask",
    "FrameTask",
    "GazeTask",
    "KinematicArrays",
    "KinematicState",
    "PostureTask",
    "RelativePositionTask",
    "Task",
    "build_task",
]
