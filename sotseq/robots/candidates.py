"""Candidate libraries: the named tasks a recogniser may choose from, stored as data.

A library file is JSON::

    {"schema": "sotseq/candidates/v1", "robot": "talos",
     "candidates": [{"name": "right_hand", "kind": "frame_position",
                     "frame": "gripper_right_base_link"}, ...],
     "arms": {"right_hand": {"shoulder": "arm_right_2_joint", "elbow": "arm_right_4_joint"}}}

``arms`` (optional) names, for a hand candidate, the model joints at its shoulder and elbow:
the body geometry :mod:`sotseq.human.actions` reads to tell an arm's extension (a punch
straightens the elbow) from any fast hand movement.

Each robot of the registry ships one (``sotseq/data/candidates/<robot>.json``); users pass
their own file to override it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from typing import Any

from sotseq.errors import CandidateLibraryError, UnknownJointError, UnknownTaskError
from sotseq.io.files import read_json
from sotseq.robots.model import RobotModel
from sotseq.tasks import Task, build_task

CANDIDATES_SCHEMA = "sotseq/candidates/v1"
ARM_JOINTS = ("shoulder", "elbow")


class CandidateLibrary:
    """An ordered, name-indexed set of tasks on one robot."""

    def __init__(
        self,
        robot: RobotModel,
        tasks: list[Task],
        arms: dict[str, dict[str, str]] | None = None,
    ) -> None:
        self.robot = robot
        self._tasks: dict[str, Task] = {}
        for task in tasks:
            if task.name in self._tasks:
                raise CandidateLibraryError(f"candidate name {task.name!r} appears twice")
            self._tasks[task.name] = task
        self.arms: dict[str, dict[str, str]] = {}
        for hand, joints in (arms or {}).items():
            self._check_arm(hand, joints)
            self.arms[hand] = dict(joints)

    def _check_arm(self, hand: str, joints: Any) -> None:
        if hand not in self._tasks or getattr(self._tasks[hand], "frame_index", None) is None:
            raise CandidateLibraryError(f"arms: {hand!r} is not a frame candidate of the library")
        if not isinstance(joints, dict) or set(joints) != set(ARM_JOINTS):
            raise CandidateLibraryError(
                f"arms: {hand!r} needs exactly the joints {', '.join(ARM_JOINTS)}"
            )
        for joint in joints.values():
            if not isinstance(joint, str) or not self.robot.model.existJointName(joint):
                raise UnknownJointError(str(joint), self.robot.model.names[1:])

    def arm_joints(self, hand: str) -> tuple[int, int] | None:
        """Model joint indices (shoulder, elbow) of a hand candidate, if the library names them."""
        joints = self.arms.get(hand)
        if joints is None:
            return None
        model = self.robot.model
        return model.getJointId(joints["shoulder"]), model.getJointId(joints["elbow"])

    @property
    def names(self) -> list[str]:
        return list(self._tasks)

    def __getitem__(self, name: str) -> Task:
        try:
            return self._tasks[name]
        except KeyError:
            raise UnknownTaskError(name, self._tasks) from None

    def __contains__(self, name: object) -> bool:
        return name in self._tasks

    def __iter__(self) -> Iterator[Task]:
        return iter(self._tasks.values())

    def __len__(self) -> int:
        return len(self._tasks)

    def check(self, names: Sequence[str]) -> None:
        """Raise :class:`UnknownTaskError` (listing the known names) for a name not here."""
        for name in names:
            if name not in self._tasks:
                raise UnknownTaskError(name, self._tasks)

    def subset(self, names: list[str]) -> CandidateLibrary:
        arms = {hand: joints for hand, joints in self.arms.items() if hand in names}
        return CandidateLibrary(self.robot, [self[n] for n in names], arms)

    def to_json(self) -> dict[str, Any]:
        document: dict[str, Any] = {
            "schema": CANDIDATES_SCHEMA,
            "robot": self.robot.name,
            "candidates": [task.spec() for task in self],
        }
        if self.arms:
            document["arms"] = {hand: dict(joints) for hand, joints in self.arms.items()}
        return document

    @classmethod
    def from_json(cls, robot: RobotModel, document: Any, source: str = "") -> CandidateLibrary:
        where = f" in {source}" if source else ""
        if not isinstance(document, dict) or not isinstance(document.get("candidates"), list):
            raise CandidateLibraryError(f"a candidate library needs a 'candidates' list{where}")
        schema = document.get("schema", CANDIDATES_SCHEMA)
        if schema != CANDIDATES_SCHEMA:
            raise CandidateLibraryError(
                f"unsupported candidate library schema {schema!r}{where}; "
                f"expected {CANDIDATES_SCHEMA!r}"
            )
        arms = document.get("arms", {})
        if not isinstance(arms, dict):
            raise CandidateLibraryError(f"'arms' must be an object{where}")
        return cls(robot, [build_task(robot, spec) for spec in document["candidates"]], arms)


def load_candidates(
    robot: RobotModel, path: str | os.PathLike[str] | None = None
) -> CandidateLibrary:
    """The candidate library in ``path``, or the robot's default one.

    Raises:
        CandidateLibraryError: no file given and the robot has no default; unreadable file.
    """
    if path is None:
        if robot.candidates_path is None:
            raise CandidateLibraryError(
                f"robot {robot.name!r} has no default candidate library; pass a file"
            )
        path = robot.candidates_path
    document = read_json(path, "candidate library", CandidateLibraryError)
    return CandidateLibrary.from_json(robot, document, source=str(path))
