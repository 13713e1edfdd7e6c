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
    listed = 12  # names the message shows before "… (n more)"

    def __init__(self, name: str, known: Iterable[str]) -> None:
        self.name = name
        self.known = sorted(known)
        listing = _listing(self.known, self.listed)
        super().__init__(f"unknown {self.what} {name!r}; known: {listing}")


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
    listed = 100  # a short list to choose from: show it whole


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


class BagError(MotionFileError):
    """A ROS bag cannot be read into a motion: unreadable or corrupt, a bad topic, bad stamps,
    joints that do not fit the model."""


class BagTopicError(BagError):
    """The topic asked for is absent from the bag, or carries another message type.

    Attributes:
        topic: the topic asked for.
        topics: every topic of the bag and its message type.
    """

    def __init__(self, message: str, topic: str, topics: dict[str, str]) -> None:
        self.topic = topic
        self.topics = dict(topics)
        super().__init__(message)


class ControllerError(SotseqError):
    """The stack-of-tasks controller was given an inconsistent stack or schedule."""


class IdentificationError(SotseqError):
    """Identification cannot run as asked (a weighted identification without its reference)."""


class ImitationError(SotseqError):
    """A recognised stack cannot be imitated on the robot asked for (a candidate it lacks,
    another robot's document, a task no mapping carries)."""


class ScenarioError(SotseqError):
    """A scenario could not be generated with the requested settings."""


class OptionalDependencyError(SotseqError):
    """An optional package a feature needs (the pink peer controller, its QP solver) is missing.

    Attributes:
        package: the distribution to install (``pin-pink``, ``daqp``, ``meshcat``…).
        feature: what needs it.
        extra: the sotseq extras that install it (``test``, ``view``).
    """

    def __init__(self, package: str, feature: str, detail: str = "", extra: str = "test") -> None:
        self.package = package
        self.feature = feature
        self.extra = extra
        hint = f"pip install {package!r} (or the {extra!r} extras: pip install 'sotseq[{extra}]')"
        super().__init__(f"{feature} needs {package}{f' ({detail})' if detail else ''}: {hint}")


class ViewError(SotseqError):
    """A view of motions cannot be made as asked: an animation file of another type, an MP4
    without ffmpeg, a frame outside the motion, a viewer server that cannot start."""
