"""Exceptions raised by sotseq.

Every error the library raises on bad input is a :class:`SotseqError`. Subclasses carry the
context a user needs to fix the input (the unknown name and the known ones, the width expected
and the width received). The CLI turns them into one line on stderr and a non-zero exit; the
service into a 4xx response whose ``detail`` is ``str(error)``.
"""

from __future__ import annotations

from collections.abc import Iterable


class SotseqError(Exception):
    """Root of every error sotseq raises on purpose."""


def _listing(names: Iterable[str], limit: int = 12) -> str:
    names = sorted(names)
    shown = ", ".join(names[:limit])
    return shown + (f", … ({len(names) - limit} more)" if len(names) > limit else "")


class UnknownNameError(SotseqError):
    """A name (robot, frame, task, scenario…) that is not among the known ones."""

    what = "name"

    def __init__(self, name: str, known: Iterable[str]) -> None:
        self.name = name
        self.known = sorted(known)
        super().__init__(f"unknown {self.what} {name!r}; known: {_listing(self.known)}")


class UnknownRobotError(UnknownNameError):
    what = "robot"


class UnknownFrameError(UnknownNameError):
    what = "frame"


class UnknownJointError(UnknownNameError):
    what = "joint"


class UnknownTaskError(UnknownNameError):
    what = "task"


class UnknownTaskKindError(UnknownNameError):
    what = "task kind"


class UnknownScenarioError(UnknownNameError):
    what = "scenario"


class RobotDataError(SotseqError):
    """The robot description files cannot be found or loaded."""


class CandidateLibraryError(SotseqError):
    """A candidate library file is malformed."""


class MotionError(SotseqError):
    """A motion (joint trajectory) is malformed: shape, values, timing or joint names."""


class MotionTooLongError(MotionError):
    """A motion has more frames than the caller's limit (the service's ``max_frames``)."""


class MotionFileError(MotionError):
    """A motion file cannot be read or written (format, missing fields, corrupt content)."""


class ControllerError(SotseqError):
    """The stack-of-tasks controller was given an inconsistent stack or schedule."""


class ScenarioError(SotseqError):
    """A scenario could not be generated with the requested settings."""
