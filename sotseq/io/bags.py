"""ROS bags in: a ``sensor_msgs/msg/JointState`` topic, and the floating base, as a motion.

:func:`read_bag` reads ROS 1 bags (``.bag``), ROS 2 bags (a folder holding ``metadata.yaml``,
sqlite3 or mcap storage) and single ROS 2 storage files (``.mcap``, ``.db3``) with
``rosbags.highlevel.AnyReader`` — pure Python, no ROS install — and returns the motion with a
:class:`BagReport` of what it read and decided.

How a bag becomes a motion (the decisions, and why):

- **Stamps.** The messages' header stamps, which say when the joints were measured. If a
  header stamp is zero (a publisher that leaves it unset), the whole topic uses the bag's
  receive times instead, and the report says so. Stamps must increase strictly: a stamp equal
  to or before the previous one (two publishers on one topic, a clock jump) is an error naming
  the message, never sorted or dropped silently.
- **Joints.** Each message's names are mapped to the model's joints, through a joint map
  ``{"bag name": "model name"}`` for renamed joints; messages may list them in any order. A
  bag joint the model lacks (the finger joints a reduced model drops) is reported as extra
  and ignored, or refused with ``ignore_extra_joints``. A model joint the bag lacks is an error that
  names it and the bag's unmatched joints (a renamed joint shows up as both: map it), unless
  ``hold_missing`` holds it at the reference posture (reported).
- **Resampling.** Onto a uniform grid from the first stamp at ``rate`` (default: the topic's
  median rate), each frame interpolated on the configuration manifold between the two
  messages around it (:func:`pinocchio.interpolate`: linear for revolute and prismatic joints,
  along the angle for continuous ones, along SE(3) for the floating base). The samples are
  kept exactly; between two samples h seconds apart the error is at most max‖q̈‖ h²/8.
  Downsampling interpolates, it does not filter. Intervals longer than :data:`GAP_FACTOR`
  times the median are reported as gaps (and interpolated across).
- **Floating base.** From ``base_topic``: ``nav_msgs/Odometry``, ``geometry_msgs/PoseStamped``,
  ``PoseWithCovarianceStamped``, or ``tf2_msgs/TFMessage`` (the transforms whose child frame
  is ``base_frame``, default the model's root link; no chaining through the TF tree). The
  poses are interpolated along SE(3) at the grid's instants, on the span both topics cover.
  A pose of another model frame than the root link (``base_frame``, or an odometry's
  ``child_frame_id`` the model has) is carried to the root through the joints; a frame the
  model lacks is taken as the root link (reported). Without a base topic, the root is placed
  so that the feet (the frames of the robot's default contacts) stay where the reference
  posture has them, on the ground — lifted to z = 0 if the reference posture has them more
  than :data:`GROUND_TOLERANCE` below it: the base of a robot standing on both feet. The
  motion then declares the feet as contacts. The report gives how far the two feet's
  answers disagree: a motion that lifts a foot needs a base topic.
"""

from __future__ import annotations

import importlib
import logging
import os
import sqlite3
import stat
import struct
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore
from rosbags.typesys.store import Typestore

from sotseq.errors import BagError, BagTopicError, CandidateLibraryError, MotionTooLongError
from sotseq.io.files import read_json
from sotseq.motion import DT_RANGE, MAX_RESAMPLING_GROWTH, QUATERNION_TOLERANCE, Motion, make_motion
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import RobotModel, known_robots, load_robot

logger = logging.getLogger(__name__)

BAG_REPORT_SCHEMA = "sotseq/bag-report/v1"
DEFAULT_TOPIC = "/joint_states"
JOINT_STATE = "sensor_msgs/msg/JointState"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE = "geometry_msgs/msg/PoseStamped"
POSE_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF = "tf2_msgs/msg/TFMessage"
BASE_TYPES = (ODOMETRY, POSE, POSE_COVARIANCE, TF)
# The first bytes of each single-file format, and the suffix rosbags needs to read it.
BAG_SIGNATURES = {".bag": b"#ROSBAG V", ".mcap": b"\x89MCAP", ".db3": b"SQLite format 3\x00"}
BAG_SUFFIXES = tuple(BAG_SIGNATURES)
FORMAT_NAMES = {".bag": "ROS 1 bag", ".mcap": "MCAP file", ".db3": "ROS 2 SQLite file"}
GAP_FACTOR = 2.5  # a stamp interval above this many median intervals is a gap (≥ 2 lost)
GROUND_TOLERANCE = 0.01  # [m] reference feet lower than this below z = 0 are lifted onto it
FEET_DISAGREEMENT = 0.005  # [m] root estimates of the two feet farther apart: say so
MAX_LISTED = 8  # names a message lists before "… (n more)"
MAX_JOINT_MAP_BYTES = 2**20


def _decoder_errors() -> tuple[type[BaseException], ...]:
    """The errors of the SQLite and zstd libraries rosbags reads with (apsw and backports.zstd
    in rosbags 0.11, the standard library's in others), those installed."""
    errors: list[type[BaseException]] = [sqlite3.Error]
    for module, name in (
        ("apsw", "Error"),
        ("compression.zstd", "ZstdError"),
        ("backports.zstd", "ZstdError"),
    ):
        with suppress(ImportError):
            errors.append(getattr(importlib.import_module(module), name))
    return tuple(errors)


# What reading a damaged bag raises: rosbags' own errors, and — from deeper in its readers
# and decoders, found by truncating and corrupting bags of each storage byte by byte — SQLite
# and zstd errors, lz4's (RuntimeError) and bz2's (OSError), undecodable names
# (UnicodeDecodeError, a ValueError), absurd lengths (OverflowError, MemoryError),
# inconsistent records (AssertionError, KeyError, IndexError, struct.error, EOFError). They
# are caught around the rosbags calls only (:func:`_opened`, :func:`_messages`).
DAMAGED_BAG_ERRORS: tuple[type[BaseException], ...] = (
    AnyReaderError,
    Ros1ReaderError,
    Ros2ReaderError,
    SerdeError,
    TypesysError,
    *_decoder_errors(),
    RuntimeError,
    OSError,
    ValueError,
    OverflowError,
    MemoryError,
    AssertionError,
    KeyError,
    IndexError,
    struct.error,
    EOFError,
)


@dataclass(frozen=True)
class BagTopic:
    """A topic of the bag: its name, message type and message count."""

    name: str
    msgtype: str
    messages: int


@dataclass(frozen=True)
class Gap:
    """An interval between two messages longer than :data:`GAP_FACTOR` median intervals.

    ``t_start``: [s] from the first stamp of the joint topic; ``duration``: [s].
    """

    t_start: float
    duration: float


@dataclass(frozen=True)
class BaseSource:
    """Where the floating base of the motion came from.

    Attributes:
        kind: ``topic`` (a pose topic), ``feet`` (placed from the feet), ``reference`` (held at
            the reference posture's root: no feet known), ``fixed`` (a fixed-base model).
        topic, msgtype, messages, gaps: the base topic read, if any.
        frame: the model frame the poses are of (``topic``), or the foot frames (``feet``).
        parent_frame: the frame the poses are expressed in (their header's ``frame_id``).
        stamps: ``header`` or ``receive`` (see :class:`BagReport`).
        lift: [m] the feet were lifted onto the ground by this much (``feet``).
        feet_disagreement: [m] largest distance between the roots the two feet give (``feet``).
    """

    kind: str
    topic: str | None = None
    msgtype: str | None = None
    messages: int = 0
    frame: str | None = None
    parent_frame: str | None = None
    stamps: str | None = None
    gaps: tuple[Gap, ...] = ()
    lift: float = 0.0
    feet_disagreement: float | None = None

    def describe(self) -> str:
        """One line: where the base came from."""
        if self.kind == "fixed":
            return "fixed-base model: no floating base"
        if self.kind == "reference":
            return "root held at the reference posture (the robot has no foot contacts)"
        if self.kind == "feet":
            lifted = f", lifted {self.lift:.3f} m onto the ground" if self.lift else ""
            agree = (
                f"; the feet agree to {self.feet_disagreement * 1000:.2g} mm"
                if self.feet_disagreement is not None
                else ""
            )
            return (
                f"placed from the feet ({self.frame}), held where the reference posture has "
                f"them{lifted}{agree}"
            )
        parent = f" in {self.parent_frame!r}" if self.parent_frame else ""
        return (
            f"{self.topic} ({self.msgtype}, {self.messages} messages, {self.stamps} stamps): "
            f"pose of {self.frame!r}{parent}"
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "topic": self.topic,
            "msgtype": self.msgtype,
            "messages": self.messages,
            "frame": self.frame,
            "parent_frame": self.parent_frame,
            "stamps": self.stamps,
            "gaps": [{"t_start": g.t_start, "duration": g.duration} for g in self.gaps],
            "lift_m": self.lift,
            "feet_disagreement_m": self.feet_disagreement,
            "description": self.describe(),
        }


@dataclass(frozen=True)
class BagReport:
    """What :func:`read_bag` read, and what it decided.

    Attributes:
        source: the bag (its path, or what the caller named it).
        storage: ``ROS 1 bag``, ``ROS 2 bag folder (mcap)``, ``MCAP file``…
        topics: every topic of the bag.
        topic: the joint topic read; ``messages`` its messages.
        stamps: ``header`` (the messages' header stamps) or ``receive`` (the bag's receive
            times, because header stamps were zero).
        start_time: [s] the first stamp (Unix time for a wall clock); motion time 0.
        topic_rate: [Hz] median message rate of the joint topic; ``rate`` the motion's.
        frames, duration: of the resampled motion [s].
        trimmed: [s] (start, end) of the span kept, from the first stamp, if the base topic
            covered less than the joint topic.
        gaps: intervals longer than :data:`GAP_FACTOR` medians.
        robot: the model; ``robot_guessed`` if chosen from the joint names.
        joints: model joints read from the bag; ``renamed`` the joint map entries used.
        extra: bag joints the model lacks (dropped with ``ignore_extra_joints``); ``held``:
            model joints held at the reference posture (``hold_missing``).
        base: where the floating base came from.
        notes: the decisions a user should know about, one sentence each.
    """

    source: str
    storage: str
    topics: tuple[BagTopic, ...]
    topic: str
    messages: int
    stamps: str
    start_time: float
    topic_rate: float
    rate: float
    frames: int
    duration: float
    trimmed: tuple[float, float] | None
    gaps: tuple[Gap, ...]
    robot: str
    robot_guessed: bool
    joints: tuple[str, ...]
    renamed: dict[str, str]
    extra: tuple[str, ...]
    held: tuple[str, ...]
    base: BaseSource
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The report as a JSON document (``sotseq/bag-report/v1``)."""
        return {
            "schema": BAG_REPORT_SCHEMA,
            "source": self.source,
            "storage": self.storage,
            "topics": [
                {"name": t.name, "msgtype": t.msgtype, "messages": t.messages} for t in self.topics
            ],
            "topic": self.topic,
            "messages": self.messages,
            "stamps": self.stamps,
            "start_time": self.start_time,
            "topic_rate_hz": self.topic_rate,
            "rate_hz": self.rate,
            "frames": self.frames,
            "duration": self.duration,
            "trimmed": list(self.trimmed) if self.trimmed else None,
            "gaps": [{"t_start": g.t_start, "duration": g.duration} for g in self.gaps],
            "robot": self.robot,
            "robot_guessed": self.robot_guessed,
            "joints": list(self.joints),
            "renamed": dict(self.renamed),
            "extra": list(self.extra),
            "held": list(self.held),
            "base": self.base.to_json(),
            "notes": list(self.notes),
        }


@dataclass(frozen=True, eq=False)
class BagImport:
    """A bag read by :func:`read_bag`: the motion, and the report of how."""

    motion: Motion
    report: BagReport


@dataclass(frozen=True)
class BagOptions:
    """How to read a bag (the keyword arguments of :func:`read_bag` but the robot and limit).

    ``joint_map``: a mapping, or the path of a JSON file holding one.
    """

    topic: str = DEFAULT_TOPIC
    base_topic: str | None = None
    base_frame: str | None = None
    rate: float | None = None
    joint_map: Mapping[str, str] | str | os.PathLike[str] | None = None
    hold_missing: bool = False
    ignore_extra_joints: bool = False
    contacts: tuple[str, ...] | None = None

    def read(
        self,
        path: str | os.PathLike[str],
        robot: str | None = None,
        max_frames: int | None = None,
        source: str | None = None,
    ) -> BagImport:
        """:func:`read_bag` with these options (its keyword arguments of the same names)."""
        options = {f.name: getattr(self, f.name) for f in fields(self)}
        return read_bag(path, robot=robot, max_frames=max_frames, source=source, **options)


# -- locating and opening ------------------------------------------------------------------------


def is_bag(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a bag, so a reader should hand it to :func:`read_bag`: a
    ``.bag``, ``.mcap`` or ``.db3`` file, a ``metadata.yaml``, a folder holding one, or a folder
    without a suffix (named like a bag folder; :func:`read_bag` says if it is none)."""
    path = Path(path)
    if path.suffix.lower() in BAG_SUFFIXES or path.name == "metadata.yaml":
        return True
    return path.is_dir() and (not path.suffix or (path / "metadata.yaml").is_file())


def bag_suffix_of(head: bytes) -> str | None:
    """The suffix of the single-file format whose signature ``head`` starts with, if any."""
    for suffix, signature in BAG_SIGNATURES.items():
        if head.startswith(signature):
            return suffix
    return None


def _located(path: Path, source: str) -> tuple[Path, str]:
    """The path rosbags opens for ``path``, and the storage's name; or a :class:`BagError`."""
    if path.name == "metadata.yaml":
        path = path.parent
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise BagError(f"ROS bag {source} does not exist") from None
    except OSError as exc:
        raise BagError(f"cannot read ROS bag {source}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        if not (path / "metadata.yaml").is_file():
            raise BagError(
                f"{source} is a folder but not a ROS 2 bag (it has no metadata.yaml); pass the "
                "bag folder, or a .bag, .mcap or .db3 file"
            )
        storages = sorted({s for p in path.iterdir() for s in p.suffixes} & {".mcap", ".db3"})
        kinds = ", ".join("mcap" if s == ".mcap" else "sqlite3" for s in storages) or "no storage"
        return path, f"ROS 2 bag folder ({kinds})"
    if not stat.S_ISREG(mode):
        raise BagError(f"ROS bag {source} is not a regular file")
    try:
        with path.open("rb") as handle:
            head = handle.read(16)
    except OSError as exc:
        raise BagError(f"cannot read ROS bag {source}: {exc.strerror or exc}") from None
    if not head:
        raise BagError(f"ROS bag {source} is empty")
    found = bag_suffix_of(head)
    if found is None:
        raise BagError(
            f"{source} is not a ROS bag: it starts with {head[:12]!r}, not like a ROS 1 bag "
            "(#ROSBAG), an MCAP file or an SQLite file"
        )
    if path.suffix != found:  # rosbags picks its reader by the suffix
        article = "an" if FORMAT_NAMES[found][0] in "AEIMO" else "a"
        raise BagError(
            f"{source} holds {article} {FORMAT_NAMES[found]}: name it *{found} to read it"
        )
    return path, FORMAT_NAMES[found]


def _reason(error: BaseException) -> str:
    text = " ".join(str(error).split()) or type(error).__name__
    return text if len(text) <= 200 else text[:199] + "…"


def _damaged(source: str, error: BaseException) -> BagError:
    return BagError(f"cannot read ROS bag {source} (truncated or corrupt?): {_reason(error)}")


@contextmanager
def _opened(path: Path, source: str) -> Iterator[AnyReader]:
    """The bag open for reading; its damage as a :class:`BagError`."""
    ros2 = path.suffix != ".bag"
    store = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    try:
        reader = AnyReader([path], default_typestore=store)
        reader.open()
    except DAMAGED_BAG_ERRORS as exc:
        raise _damaged(source, exc) from None
    try:
        yield reader
    finally:
        with suppress(*DAMAGED_BAG_ERRORS):
            reader.close()


def _topics(reader: AnyReader) -> tuple[BagTopic, ...]:
    return tuple(
        BagTopic(name, info.msgtype or "(several types)", int(info.msgcount))
        for name, info in sorted(reader.topics.items())
    )


def _topic_listing(topics: Sequence[BagTopic]) -> str:
    if not topics:
        return "it has no topics"
    shown = ", ".join(f"{t.name} ({t.msgtype}, {t.messages})" for t in topics[:20])
    more = f", … ({len(topics) - 20} more)" if len(topics) > 20 else ""
    return f"its topics: {shown}{more}"


def _connections(
    reader: AnyReader,
    topics: Sequence[BagTopic],
    topic: str,
    accepted: Sequence[str],
    source: str,
    role: str,
) -> tuple[str, str, list[Connection]]:
    """The topic's name as stored, its message type and its connections."""
    by_name = {t.name: t for t in topics}
    types = {t.name: t.msgtype for t in topics}
    name = topic if topic in by_name or topic.startswith("/") else f"/{topic}"
    if name not in by_name:
        raise BagTopicError(
            f"{source} has no topic {topic!r}; {_topic_listing(topics)}", topic, types
        )
    msgtype = by_name[name].msgtype
    if msgtype not in accepted:
        fitting = [t.name for t in topics if t.msgtype in accepted]
        hint = f"; {role} topics here: {', '.join(fitting)}" if fitting else ""
        raise BagTopicError(
            f"topic {name} of {source} carries {msgtype}, not {' or '.join(accepted)}{hint}",
            topic,
            types,
        )
    if by_name[name].messages == 0:
        raise BagError(f"topic {name} of {source} has no messages")
    return name, msgtype, [c for c in reader.connections if c.topic == name]


def _deserializer(reader: AnyReader, msgtype: str, source: str) -> Any:
    """A function of a message's bytes to the message, by the bag's type definitions or, for a
    ROS 2 bag without them (SQLite bags before Iron), ROS 2 Humble's."""
    if msgtype in reader.typestore.fielddefs:
        return lambda raw: reader.deserialize(raw, msgtype)
    store: Typestore = get_typestore(Stores.ROS2_HUMBLE)
    if not reader.is2 or msgtype not in store.fielddefs:
        raise BagError(f"{source} carries no definition of the message type {msgtype}")
    return lambda raw: store.deserialize_cdr(raw, msgtype)


def _messages(
    reader: AnyReader, connections: list[Connection], msgtype: str, source: str
) -> Iterator[tuple[int, Any]]:
    """``(receive time [ns], message)`` of ``connections``, in the bag's order; the rosbags
    calls alone are guarded, so an error of ours is never taken for damage."""
    decode = _deserializer(reader, msgtype, source)
    iterator = reader.messages(connections=connections)
    while True:
        try:
            _, received, raw = next(iterator)
            message = decode(raw)
        except StopIteration:
            return
        except DAMAGED_BAG_ERRORS as exc:
            raise _damaged(source, exc) from None
        yield int(received), message


# -- the joint topic --------------------------------------------------------------------------


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


@dataclass
class _Samples:
    """Stamps [ns] of one topic's messages, header and receive, in the bag's order."""

    topic: str
    header: list[int] = field(default_factory=list)
    receive: list[int] = field(default_factory=list)

    def stamps(self, source: str) -> tuple[np.ndarray, str]:
        """``(n,)`` integer stamps [ns] and which ones (``header`` or ``receive``), checked to
        increase strictly."""
        header = np.array(self.header, dtype=np.int64)
        kind = "header"
        stamps = header
        if np.any(header == 0):
            kind, stamps = "receive", np.array(self.receive, dtype=np.int64)
            logger.info("%s: header stamps are zero; using the bag's receive times", self.topic)
        steps = np.diff(stamps)
        if np.any(steps <= 0):
            bad = int(np.argmax(steps <= 0)) + 1
            raise BagError(
                f"{kind} stamps of {self.topic} in {source} do not increase: message {bad} is "
                f"at {(stamps[bad] - stamps[0]) / 1e9:.6f} s, after "
                f"{(stamps[bad - 1] - stamps[0]) / 1e9:.6f} s (two publishers on the topic? "
                "a clock jump?)"
            )
        return stamps, kind


@dataclass
class _JointSamples(_Samples):
    """The joint topic's names (of its first message) and positions ``(n, joints)``."""

    names: tuple[str, ...] = ()
    rows: list[np.ndarray] = field(default_factory=list)
    orders: dict[tuple[str, ...], np.ndarray] = field(default_factory=dict)

    def add(self, message: Any, received: int, source: str) -> None:
        index = len(self.rows)
        names = tuple(str(n) for n in message.name)
        positions = np.asarray(message.position, dtype=float)
        where = f"message {index} of {self.topic} in {source}"
        if positions.shape != (len(names),):
            raise BagError(f"{where} has {len(names)} joint names but {positions.size} positions")
        if not self.rows:
            if not names:
                raise BagError(f"{where} names no joints")
            repeated = sorted({n for n in names if names.count(n) > 1})
            if repeated:
                raise BagError(f"{where} lists joint {repeated[0]!r} more than once")
            self.names = names
        elif names != self.names:
            order = self.orders.get(names)
            if order is None:
                if sorted(names) != sorted(self.names):
                    other = sorted(set(names) ^ set(self.names))
                    raise BagError(
                        f"{where} lists other joints than the first message ({_short(other)}): "
                        "read a topic with every joint in each message"
                    )
                position = {n: i for i, n in enumerate(names)}
                order = np.array([position[n] for n in self.names])
                self.orders[names] = order
            positions = positions[order]
        self.rows.append(positions)
        self.header.append(_stamp_ns(message.header))
        self.receive.append(received)


def _short(names: Sequence[str], limit: int = MAX_LISTED) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f", … ({len(names) - limit} more)" if len(names) > limit else "")


# -- the base topic ---------------------------------------------------------------------------


@dataclass
class _BaseSamples(_Samples):
    """Poses ``(n, 7)`` (x y z qx qy qz qw) of one frame from a base topic."""

    msgtype: str = ""
    child: str | None = None  # TF: the child frame to keep
    poses: list[tuple[float, ...]] = field(default_factory=list)
    frames: set[str] = field(default_factory=set)  # child frames seen (TF, odometry)
    first_child: str | None = None  # odometry: the first message's child frame
    parents: set[str] = field(default_factory=set)

    def add(self, message: Any, received: int) -> None:
        if self.msgtype == TF:
            for transform in message.transforms:
                child = str(transform.child_frame_id).lstrip("/")
                self.frames.add(child)
                if child == self.child:
                    t, r = transform.transform.translation, transform.transform.rotation
                    self._append(transform.header, received, (t.x, t.y, t.z, r.x, r.y, r.z, r.w))
            return
        if self.msgtype == ODOMETRY:
            child = str(message.child_frame_id).lstrip("/")
            self.frames.add(child)
            if self.first_child is None:
                self.first_child = child
            pose = message.pose.pose
        elif self.msgtype == POSE_COVARIANCE:
            pose = message.pose.pose
        else:
            pose = message.pose
        p, r = pose.position, pose.orientation
        self._append(message.header, received, (p.x, p.y, p.z, r.x, r.y, r.z, r.w))

    def _append(self, header: Any, received: int, pose: tuple[float, ...]) -> None:
        self.header.append(_stamp_ns(header))
        self.receive.append(received)
        self.parents.add(str(header.frame_id).lstrip("/"))
        self.poses.append(tuple(float(v) for v in pose))

    def checked_poses(self, source: str) -> np.ndarray:
        """``(n, 7)`` finite poses with unit quaternions (normalised)."""
        poses = np.array(self.poses, dtype=float).reshape(-1, 7)
        bad = ~np.all(np.isfinite(poses), axis=1)
        if np.any(bad):
            raise BagError(
                f"pose {int(np.argmax(bad))} of {self.topic} in {source} has NaN or infinite values"
            )
        with np.errstate(over="ignore"):  # a corrupt 1e300: an infinite norm, refused below
            norms = np.linalg.norm(poses[:, 3:], axis=1)
        worst = int(np.argmax(np.abs(norms - 1.0)))
        if abs(norms[worst] - 1.0) > QUATERNION_TOLERANCE:
            raise BagError(
                f"orientation of pose {worst} of {self.topic} in {source} has norm "
                f"{norms[worst]:.4g}, not 1"
                + (" (the topic carries no orientation)" if norms[worst] == 0 else "")
            )
        poses[:, 3:] /= norms[:, None]
        return poses


# -- joints and robots ------------------------------------------------------------------------


def load_joint_map(
    source: Mapping[str, str] | str | os.PathLike[str] | None,
) -> dict[str, str]:
    """A joint map ``{"bag joint name": "model joint name"}`` from a mapping or a JSON file.

    Raises:
        BagError: not an object of non-empty names, two bag joints mapped to one model joint.
    """
    if source is None:
        return {}
    where = "the joint map"
    if isinstance(source, str | os.PathLike):
        where = f"joint map {source}"
        document: Any = read_json(source, "joint map", BagError, limit=MAX_JOINT_MAP_BYTES)
    else:
        document = source
    if not isinstance(document, Mapping):
        raise BagError(f'{where} must be a JSON object {{"bag joint name": "model joint name"}}')
    mapping: dict[str, str] = {}
    for key, value in document.items():
        if not (isinstance(key, str) and isinstance(value, str) and key and value):
            raise BagError(f"{where} maps {key!r} to {value!r}: both must be non-empty names")
        mapping[key] = value
    targets: dict[str, str] = {}
    for key, value in mapping.items():
        if value in targets:
            raise BagError(f"{where} maps both {targets[value]!r} and {key!r} to {value!r}")
        targets[value] = key
    return mapping


def _guess_robot(names: set[str], source: str, topic: str) -> RobotModel:
    """The registry robot with most of its joints among ``names``."""
    best: tuple[float, str] = (0.0, "")
    for candidate in known_robots():
        joints = load_robot(candidate).joint_names
        share = len(names.intersection(joints)) / len(joints)
        best = max(best, (share, candidate))
    if best[0] == 0:
        raise BagError(
            f"the joints of {topic} in {source} ({_short(sorted(names), 4)}) are those of no "
            f"known robot ({', '.join(known_robots())}): name the robot (--robot NAME or a "
            "URDF), and map renamed joints with a joint map"
        )
    return load_robot(best[1])


@dataclass(frozen=True)
class _JointLayout:
    """Where each bag column goes in the model's ``q``, and what the model's joints lack."""

    columns: list[tuple[int, int, int]]  # (bag column, idx_q, nq of the joint: 1 or 2)
    joints: tuple[str, ...]
    extra: tuple[str, ...]
    held: tuple[str, ...]
    renamed: dict[str, str]


def _layout(
    robot: RobotModel,
    bag_names: Sequence[str],
    joint_map: dict[str, str],
    hold_missing: bool,
    ignore_extra_joints: bool,
    where: str,
    guessed: bool,
) -> _JointLayout:
    model = robot.model
    known = robot.joint_names
    unknown_targets = sorted(set(joint_map.values()) - set(known))
    if unknown_targets:
        raise BagError(
            f"the joint map names {unknown_targets[0]!r}, which robot {robot.name!r} does not "
            f"have; its joints: {_short(known)}"
        )
    mapped = [joint_map.get(n, n) for n in bag_names]
    repeated = sorted({n for n in mapped if mapped.count(n) > 1})
    if repeated:
        sources = [b for b, m in zip(bag_names, mapped, strict=True) if m == repeated[0]]
        raise BagError(f"{where}: bag joints {' and '.join(sources)} both map to {repeated[0]!r}")
    extra = tuple(b for b, m in zip(bag_names, mapped, strict=True) if m not in known)
    robot_text = f"robot {robot.name!r}" + (" (guessed from the joint names)" if guessed else "")
    hint = "map renamed joints with a joint map (--joint-map FILE)"
    present = set(mapped)
    missing = [n for n in known if n not in present]
    if missing and not hold_missing:
        unmatched = f"; its joints the model lacks: {_short(list(extra))}" if extra else ""
        raise BagError(
            f"{where} lacks {len(missing)} of the {len(known)} joints of {robot_text}: "
            f"{_short(missing)}"
            f"{unmatched}; {hint}, or hold them at the reference posture (--hold-missing)"
        )
    if not present.intersection(known):
        raise BagError(f"{where} has none of the joints of {robot_text}; {hint}")
    if extra and not ignore_extra_joints:
        raise BagError(
            f"{where} has joints {robot_text} lacks: {_short(list(extra))}; {hint}, or drop "
            "them (--ignore-extra-joints)"
        )
    columns = []
    for column, name in enumerate(mapped):
        if name not in known:
            continue
        joint = model.joints[model.getJointId(name)]
        if not (joint.nv == 1 and joint.nq in (1, 2)):
            raise BagError(
                f"joint {name!r} of {robot.name} is a {joint.shortname()} joint: a JointState "
                "position cannot set it"
            )
        columns.append((column, int(joint.idx_q), int(joint.nq)))
    renamed = {b: m for b, m in zip(bag_names, mapped, strict=True) if b != m}
    return _JointLayout(
        columns, tuple(n for n in known if n in present), extra, tuple(missing), renamed
    )


def _configurations(robot: RobotModel, layout: _JointLayout, positions: np.ndarray) -> np.ndarray:
    """``(n, nq)``: the bag's positions in the model's layout, the root at the identity, held
    joints at the reference posture. A continuous joint (nq = 2) is (cos θ, sin θ)."""
    q = np.tile(robot.reference_posture, (positions.shape[0], 1))
    if robot.has_free_flyer:
        q[:, :7] = (0, 0, 0, 0, 0, 0, 1)
    for column, index, width in layout.columns:
        if width == 1:
            q[:, index] = positions[:, column]
        else:
            q[:, index] = np.cos(positions[:, column])
            q[:, index + 1] = np.sin(positions[:, column])
    return q


# -- resampling -------------------------------------------------------------------------------


def _gaps(times: np.ndarray, median: float) -> tuple[Gap, ...]:
    steps = np.diff(times)
    return tuple(
        Gap(float(times[i]), float(steps[i])) for i in np.flatnonzero(steps > GAP_FACTOR * median)
    )


def _brackets(times: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each grid instant, the sample before it and the fraction ``u ∈ [0, 1]`` of the way
    to the next one."""
    before = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 2)
    fraction = (grid - times[before]) / (times[before + 1] - times[before])
    return before, np.clip(fraction, 0.0, 1.0)


def interpolate_configurations(
    model: pin.Model, times: np.ndarray, q: np.ndarray, grid: np.ndarray
) -> np.ndarray:
    """``q: (n, nq)`` sampled at ``times: (n,)`` [s], at the instants ``grid: (m,)`` within
    them: each row on the geodesic between the two samples around it (``pinocchio.interpolate``).

    Returns ``(m, nq)``.
    """
    before, fraction = _brackets(times, grid)
    out = np.empty((len(grid), q.shape[1]))
    for k, (i, u) in enumerate(zip(before, fraction, strict=True)):
        out[k] = pin.interpolate(model, q[i], q[i + 1], float(u))
    return out


def _interpolate_poses(times: np.ndarray, poses: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """``poses: (n, 7)`` at ``times``, along SE(3) at ``grid``: ``(m, 7)``."""
    group = pin.liegroups.SE3()
    before, fraction = _brackets(times, grid)
    out = np.empty((len(grid), 7))
    for k, (i, u) in enumerate(zip(before, fraction, strict=True)):
        out[k] = group.interpolate(poses[i], poses[i + 1], float(u))
    return out


def _grid(
    times: np.ndarray,
    median: float,
    step: float,
    span: tuple[float, float],
    where: str,
    max_frames: int | None,
) -> np.ndarray:
    """The instants [s] of the uniform grid: ``times[0] + k·step`` within ``span``."""
    first = int(np.ceil((span[0] - times[0]) / step - 1e-9))
    last = int(np.floor((span[1] - times[0]) / step + 1e-9))
    count = last - first + 1
    if count < 2:
        raise BagError(
            f"{where} spans {span[1] - span[0]:.6g} s: less than two frames at {1 / step:.6g} Hz"
        )
    # The frames the samples would give at this rate without their gaps: a bag whose stamps
    # jump (a clock reset, a paused recording) must not become millions of frames.
    expected = (len(times) - 1) * median / step + 1
    if count > MAX_RESAMPLING_GROWTH * expected:
        gap = int(np.argmax(np.diff(times)))
        raise BagError(
            f"{where} has a gap of {times[gap + 1] - times[gap]:.6g} s at {times[gap]:.6g} s: "
            f"resampling its {len(times)} messages at {1 / step:.6g} Hz would give {count} frames"
        )
    if max_frames is not None and count > max_frames:
        raise MotionTooLongError(
            f"{where} resampled at {1 / step:.6g} Hz has {count} frames; the limit is {max_frames}"
        )
    return times[0] + np.arange(first, last + 1) * step


# -- the floating base --------------------------------------------------------------------------


def _root_frame(robot: RobotModel) -> str:
    """The model's root link: the first body frame on the root joint."""
    for frame in robot.model.frames:
        if frame.parentJoint == 1 and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    return str(robot.model.frames[1].name)


def _placements_in_root(robot: RobotModel, q: np.ndarray, frames: Sequence[int]) -> np.ndarray:
    """``(m, len(frames))`` placements (:class:`pinocchio.SE3`) of ``frames`` relative to the
    root joint at each row of ``q: (m, nq)`` (its root at the identity): one kinematics pass
    per row, none if every frame is on the root joint."""
    model = robot.model
    placements = np.empty((len(q), len(frames)), dtype=object)
    if all(model.frames[f].parentJoint == 1 for f in frames):
        for j, f in enumerate(frames):
            placements[:, j] = [model.frames[f].placement] * len(q)
        return placements
    data = model.createData()
    for k, row in enumerate(q):
        pin.forwardKinematics(model, data, row)
        for j, f in enumerate(frames):
            placements[k, j] = pin.updateFramePlacement(model, data, f).copy()
    return placements


def _root_from_topic(robot: RobotModel, q: np.ndarray, poses: np.ndarray, frame: str) -> np.ndarray:
    """Root configurations ``(m, 7)`` from the poses ``(m, 7)`` of the model frame ``frame``
    (carried to the root through the joints of ``q: (m, nq)`` when it is not the root link)."""
    frame_id = robot.frame_id(frame)
    placement = robot.model.frames[frame_id]
    if placement.parentJoint == 1 and placement.placement.isIdentity():
        return poses
    offsets = _placements_in_root(robot, q, [frame_id])[:, 0]
    root = np.empty_like(poses)
    for k, (pose, offset) in enumerate(zip(poses, offsets, strict=True)):
        root[k] = pin.SE3ToXYZQUAT(pin.XYZQUATToSE3(pose) * offset.inverse())
    return root


def _foot_frames(robot: RobotModel) -> list[str]:
    """The frames of the robot's default contacts (its feet), from its candidate library."""
    try:
        library = load_candidates(robot)
    except CandidateLibraryError:
        return []
    frames = []
    for name in robot.default_contacts:
        frame = getattr(library[name], "frame", None) if name in library else None
        if isinstance(frame, str):
            frames.append(frame)
    return frames


def _root_from_feet(
    robot: RobotModel, q: np.ndarray, feet: Sequence[str]
) -> tuple[np.ndarray, float, float]:
    """Root configurations ``(m, 7)`` that keep each foot where the reference posture has it
    (lifted onto z = 0 if it is below), averaged over the feet (translations, and rotations in
    the tangent space of the first); the lift [m], and the largest distance [m] between the
    roots two feet give (0 when the motion keeps both planted as in the reference)."""
    model = robot.model
    data = model.createData()
    ids = [robot.frame_id(f) for f in feet]
    pin.framesForwardKinematics(model, data, robot.reference_posture)
    reference = [data.oMf[i].copy() for i in ids]
    lowest = min(float(m.translation[2]) for m in reference)
    lift = -lowest if lowest < -GROUND_TOLERANCE else 0.0
    for placement in reference:
        placement.translation = placement.translation + np.array([0.0, 0.0, lift])
    in_root = _placements_in_root(robot, q, ids)
    root = np.empty((len(q), 7))
    disagreement = 0.0
    for k in range(len(q)):
        estimates = [ref * foot.inverse() for ref, foot in zip(reference, in_root[k], strict=True)]
        first = estimates[0].rotation
        turn = np.mean([pin.log3(first.T @ e.rotation) for e in estimates], axis=0)
        translations = np.array([e.translation for e in estimates])
        root[k] = pin.SE3ToXYZQUAT(pin.SE3(first @ pin.exp3(turn), translations.mean(axis=0)))
        spread = translations[:, None, :] - translations[None, :, :]
        disagreement = max(disagreement, float(np.max(np.linalg.norm(spread, axis=2))))
    return root, lift, disagreement


# -- reading ----------------------------------------------------------------------------------


def _checked_rate(rate: float | None) -> float | None:
    if rate is None:
        return None
    low, high = round(1 / DT_RANGE[1]), round(1 / DT_RANGE[0])  # [Hz]: 1 to 100 000
    if not (np.isfinite(rate) and low <= rate <= high):
        raise BagError(f"rate must be in [{low:g}, {high:g}] Hz, got {rate}")
    return float(rate)


def _read_joints(
    reader: AnyReader, connections: list[Connection], topic: str, source: str, limit: int | None
) -> _JointSamples:
    samples = _JointSamples(topic)
    for received, message in _messages(reader, connections, JOINT_STATE, source):
        samples.add(message, received, source)
        if limit is not None and len(samples.rows) > limit:
            raise MotionTooLongError(
                f"topic {topic} of {source} has more than {limit} messages, "
                f"{MAX_RESAMPLING_GROWTH} per frame of the limit on motions"
            )
    if len(samples.rows) < 2:
        raise BagError(f"topic {topic} of {source} has one message; a motion needs two")
    return samples


def _read_base(
    reader: AnyReader,
    connections: list[Connection],
    topic: str,
    msgtype: str,
    child: str | None,
    source: str,
) -> _BaseSamples:
    samples = _BaseSamples(topic, msgtype=msgtype, child=child)
    for received, message in _messages(reader, connections, msgtype, source):
        samples.add(message, received)
    if len(samples.poses) < 2:
        if msgtype == TF:
            raise BagError(
                f"topic {topic} of {source} has {len(samples.poses)} transform(s) of the child "
                f"frame {child!r}; its child frames: {_short(sorted(samples.frames))} "
                "(--base-frame)"
            )
        raise BagError(f"topic {topic} of {source} has one pose; the base needs two")
    return samples


@dataclass
class _Read:
    """What one pass over the bag gives: the topics, the joint samples, the robot and its
    joint layout, the base samples (if a base topic is read)."""

    topics: tuple[BagTopic, ...]
    joints: _JointSamples
    robot: RobotModel
    guessed: bool
    layout: _JointLayout
    base: _BaseSamples | None


def _read(
    location: Path,
    name: str,
    topic: str,
    robot: RobotModel | None,
    base_topic: str | None,
    base_frame: str | None,
    mapping: dict[str, str],
    hold_missing: bool,
    ignore_extra_joints: bool,
    limit: int | None,
) -> _Read:
    with _opened(location, name) as reader:
        topics = _topics(reader)
        joint_topic, _, joint_connections = _connections(
            reader, topics, topic, (JOINT_STATE,), name, "JointState"
        )
        base = None
        if base_topic is not None:
            base = _connections(reader, topics, base_topic, BASE_TYPES, name, "pose")
            if base[0] == joint_topic:
                raise BagError(f"the base topic and the joint topic are both {joint_topic}")
        joints = _read_joints(reader, joint_connections, joint_topic, name, limit)
        mapped = {mapping.get(n, n) for n in joints.names}
        chosen = robot or _guess_robot(mapped, name, joint_topic)
        where = f"topic {joint_topic} of {name}"
        layout = _layout(
            chosen, joints.names, mapping, hold_missing, ignore_extra_joints, where, robot is None
        )
        base_samples = None
        if base is not None:
            if not chosen.has_free_flyer:
                raise BagError(f"robot {chosen.name!r} has a fixed base: no base topic applies")
            child = (base_frame or _root_frame(chosen)) if base[1] == TF else None
            base_samples = _read_base(reader, base[2], base[0], base[1], child, name)
    return _Read(topics, joints, chosen, robot is None, layout, base_samples)


def _checked_positions(joints: _JointSamples, stamps: np.ndarray) -> np.ndarray:
    """``(n, joints)`` positions, refused if one is NaN or infinite."""
    positions = np.array(joints.rows, dtype=float)
    if not np.all(np.isfinite(positions)):
        row, col = (int(i) for i in np.argwhere(~np.isfinite(positions))[0])
        raise BagError(
            f"position of joint {joints.names[col]!r} is {positions[row, col]} in message {row} "
            f"of {joints.topic} ({(stamps[row] - stamps[0]) / 1e9:.6f} s)"
        )
    return positions


def read_bag(
    path: str | os.PathLike[str],
    topic: str = DEFAULT_TOPIC,
    *,
    robot: str | None = None,
    base_topic: str | None = None,
    base_frame: str | None = None,
    rate: float | None = None,
    joint_map: Mapping[str, str] | str | os.PathLike[str] | None = None,
    hold_missing: bool = False,
    ignore_extra_joints: bool = False,
    contacts: Sequence[str] | None = None,
    max_frames: int | None = None,
    source: str | None = None,
) -> BagImport:
    """Read the joint trajectory of a ROS bag as a :class:`Motion` (see the module doc).

    The steps are named functions (:func:`_read`, :func:`_step`, :func:`_common_span`,
    :func:`_grid`, :func:`interpolate_configurations`, :func:`_fill_base`,
    :func:`_feet_contacts`); what stays here is their sequence and the report's assembly, one
    field per line, which splitting would only scatter.

    Args:
        path: a ``.bag`` file, a ROS 2 bag folder (or its ``metadata.yaml``), an ``.mcap`` or a
            ``.db3`` file.
        topic: the ``sensor_msgs/msg/JointState`` topic.
        robot: registry name or URDF path; None: the registry robot whose joints the topic has.
        base_topic: the floating base's Odometry, PoseStamped, PoseWithCovarianceStamped or
            TFMessage topic; None: placed from the feet (free-flyer models).
        base_frame: the model frame the base poses are of (TF: the child frame to follow);
            default the root link (odometry: its ``child_frame_id`` if the model has it).
        rate: [Hz] of the motion; default the topic's median rate.
        joint_map: ``{"bag name": "model name"}``, or a JSON file of one.
        hold_missing: hold the model joints the bag lacks at the reference posture.
        ignore_extra_joints: drop bag joints the model lacks (reported); else they are an
            error.
        contacts: candidate names held in contact; default the feet when the base is placed
            from them, else none.
        max_frames: refuse motions longer than this (after resampling), and topics of more
            than :data:`~sotseq.motion.MAX_RESAMPLING_GROWTH` times as many messages.
        source: what messages and the report call the bag (default: its path).

    Raises:
        BagTopicError: no such topic, or one of another message type.
        BagError: an unreadable, truncated or corrupt bag; an empty topic; stamps that do not
            increase; NaN positions; joints that do not fit the model; bad options.
        MotionTooLongError: beyond ``max_frames``.
        MotionError: joint values :func:`~sotseq.motion.make_motion` refuses.
    """
    name = source or str(path)
    location, storage = _located(Path(path), name)
    mapping = load_joint_map(joint_map)
    step_rate = _checked_rate(rate)
    model = load_robot(robot) if robot is not None else None
    if model is not None and base_topic is not None and not model.has_free_flyer:
        raise BagError(f"robot {model.name!r} has a fixed base: no base topic applies")
    limit = None if max_frames is None else MAX_RESAMPLING_GROWTH * max_frames
    read = _read(
        location, name, topic, model, base_topic, base_frame, mapping, hold_missing,
        ignore_extra_joints, limit,
    )  # fmt: skip
    joints, chosen, layout = read.joints, read.robot, read.layout
    stamps, stamp_kind = joints.stamps(name)
    positions = _checked_positions(joints, stamps)
    times = (stamps - stamps[0]) / 1e9
    median = float(np.median(np.diff(stamps))) / 1e9  # of the integer stamps: exact steps
    where = f"topic {joints.topic} of {name}"
    step = _step(median, step_rate, where)
    notes: list[str] = []
    if stamp_kind == "receive":
        notes.append(f"{joints.topic}: header stamps are zero, the bag's receive times are used")
    span, base_track = _common_span(read, times, stamps[0], name, notes)
    grid = _grid(times, median, step, span, where, max_frames)
    q = interpolate_configurations(
        chosen.model, times, _configurations(chosen, layout, positions), grid
    )
    base = _fill_base(chosen, q, grid, base_track, base_frame, notes)
    if base.kind == "feet":
        contacts = _feet_contacts(read, chosen, contacts, notes)
    if read.guessed:
        notes.append(f"robot {chosen.name!r} guessed from the joint names")
    motion = make_motion(chosen, q, dt=step, contacts=tuple(contacts or ()), max_frames=max_frames)
    report = BagReport(
        source=name,
        storage=storage,
        topics=read.topics,
        topic=joints.topic,
        messages=len(joints.rows),
        stamps=stamp_kind,
        start_time=int(stamps[0]) / 1e9,
        topic_rate=1 / median,
        rate=1 / step,
        frames=motion.n_frames,
        duration=motion.duration,
        trimmed=span if span != (float(times[0]), float(times[-1])) else None,
        gaps=_gaps(times, median),
        robot=chosen.source,
        robot_guessed=read.guessed,
        joints=layout.joints,
        renamed=layout.renamed,
        extra=layout.extra,
        held=layout.held,
        base=base,
        notes=tuple(notes),
    )
    for note in notes:
        logger.info("%s: %s", name, note)
    return BagImport(motion, report)


def _feet_contacts(
    read: _Read, robot: RobotModel, contacts: Sequence[str] | None, notes: list[str]
) -> Sequence[str]:
    """The contacts of a motion whose base was placed from the feet (default: the robot's
    feet); pose topics the bag has and the read did not use are noted."""
    poses = [t.name for t in read.topics if t.msgtype in BASE_TYPES]
    if poses:
        notes.append(
            f"the base is placed from the feet, but the bag has pose topics ({_short(poses)}): "
            "read one as the base with base_topic (--base-topic)"
        )
    return robot.default_contacts if contacts is None else contacts


def _step(median: float, rate: float | None, where: str) -> float:
    """[s] the motion's step: ``1 / rate``, else the topic's median interval (in range)."""
    if rate is not None:
        return 1 / rate
    if not DT_RANGE[0] <= median <= DT_RANGE[1]:
        raise BagError(
            f"{where} has a median interval of {median:.6g} s, outside [{DT_RANGE[0]:g}, "
            f"{DT_RANGE[1]:g}] s: give the rate"
        )
    return median


def _common_span(
    read: _Read, times: np.ndarray, start: int, name: str, notes: list[str]
) -> tuple[tuple[float, float], _BaseTrack | None]:
    """The time span [s] the joints and the base topic (if any) both cover, and the base's
    track; a trimmed span is noted."""
    span = (float(times[0]), float(times[-1]))
    if read.base is None:
        return span, None
    track = _BaseTrack.of(read.base, start, name)
    common = track.common_span(span, read.joints.topic)
    if common != span:
        notes.append(
            f"trimmed to {common[0]:.3f}–{common[1]:.3f} s, the span {read.base.topic} covers"
        )
    return common, track


@dataclass(frozen=True)
class _BaseTrack:
    """A base topic's checked poses ``(n, 7)`` at its times ``(n,)`` [s] from the first joint
    stamp."""

    samples: _BaseSamples
    times: np.ndarray
    poses: np.ndarray
    stamps: str

    @classmethod
    def of(cls, samples: _BaseSamples, origin: int, source: str) -> _BaseTrack:
        stamps, kind = samples.stamps(source)
        return cls(samples, (stamps - origin) / 1e9, samples.checked_poses(source), kind)

    def common_span(self, span: tuple[float, float], joint_topic: str) -> tuple[float, float]:
        """The part of ``span`` [s] this topic covers too."""
        common = (max(span[0], float(self.times[0])), min(span[1], float(self.times[-1])))
        if common[1] <= common[0]:
            raise BagError(
                f"the base topic {self.samples.topic} covers {self.times[0]:.3f}–"
                f"{self.times[-1]:.3f} s and {joint_topic} {span[0]:.3f}–{span[1]:.3f} s (from "
                "its first stamp): no common span"
            )
        return common


def _fill_base(
    robot: RobotModel,
    q: np.ndarray,
    grid: np.ndarray,
    track: _BaseTrack | None,
    base_frame: str | None,
    notes: list[str],
) -> BaseSource:
    """Fill the root columns of ``q: (m, nq)`` at the instants ``grid`` (in place), from the
    base topic or the feet, and say where they came from."""
    if not robot.has_free_flyer:
        return BaseSource("fixed")
    if track is None:
        feet = _foot_frames(robot)
        if not feet:
            q[:, :7] = robot.reference_posture[:7]
            notes.append("no base topic and no foot contacts: the root is held at the reference")
            return BaseSource("reference")
        q[:, :7], lift, disagreement = _root_from_feet(robot, q, feet)
        if disagreement > FEET_DISAGREEMENT:
            notes.append(
                f"the feet disagree on the root by up to {disagreement * 100:.1f} cm: the motion "
                "moves a foot; give the base topic (--base-topic)"
            )
        return BaseSource("feet", frame=", ".join(feet), lift=lift, feet_disagreement=disagreement)
    samples = track.samples
    child = samples.first_child if samples.msgtype == ODOMETRY else None
    frame = base_frame or child or _root_frame(robot)
    model_frame = frame
    if not robot.model.existFrame(frame):
        model_frame = _root_frame(robot)
        notes.append(
            f"{frame!r} is not a frame of {robot.name}: its poses are taken as the root link's "
            f"({model_frame})"
        )
    poses = _interpolate_poses(track.times, track.poses, grid)
    q[:, :7] = _root_from_topic(robot, q, poses, model_frame)
    gaps = _gaps(track.times, float(np.median(np.diff(track.times))))
    if gaps:
        notes.append(f"{len(gaps)} gap(s) in {samples.topic}: interpolated across")
    return BaseSource(
        "topic",
        topic=samples.topic,
        msgtype=samples.msgtype,
        messages=len(samples.poses),
        frame=frame,
        parent_frame=", ".join(sorted(samples.parents)) or None,
        stamps=track.stamps,
        gaps=gaps,
    )
