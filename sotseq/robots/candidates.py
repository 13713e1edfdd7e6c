"""Candidate libraries: the named tasks a recogniser may choose from, stored as data.

A library file is JSON::

    {"schema": "sotseq/candidates/v1", "robot": "talos",
     "candidates": [{"name": "right_hand", "kind": "frame_position",
                     "frame": "gripper_right_base_link"}, ...]}

Each robot of the registry ships one (``sotseq/data/candidates/<robot>.json``); users pass
their own file to override it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from typing import Any

from sotseq.errors import CandidateLibraryError, UnknownTaskError
from sotseq.io.files import read_json
from sotseq.robots.model import RobotModel
from sotseq.tasks import Task, build_task

CANDIDATES_SCHEMA = "sotseq/candidates/v1"


class CandidateLibrary:
    """An ordered, name-indexed set of tasks on one robot."""

    def __init__(self, robot: RobotModel, tasks: list[Task]) -> None:
        self.robot = robot
        self._tasks: dict[str, Task] = {}
        for task in tasks:
            if task.name in self._tasks:
                raise CandidateLibraryError(f"candidate name {task.name!r} appears twice")
            self._tasks[task.name] = task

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
        return CandidateLibrary(self.robot, [self[n] for n in names])

    def to_json(self) -> dict[str, Any]:
        return {
            "schema": CANDIDATES_SCHEMA,
            "robot": self.robot.name,
            "candidates": [task.spec() for task in self],
        }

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
        return cls(robot, [build_task(robot, spec) for spec in document["candidates"]])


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
