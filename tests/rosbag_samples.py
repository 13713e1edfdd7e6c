"""Real ROS bags written with ``rosbags``' writers from simulated motions (tests only).

:func:`write_bag` publishes a motion's joints as ``sensor_msgs/msg/JointState`` (the joint
list in a given order, at given stamps) and, optionally, its free-flyer root as one of the base
topics sotseq reads, to a ROS 1 bag, a ROS 2 bag folder (sqlite3 or mcap storage) or a single
storage file. Stamps are integers [ns]; a message's header stamp is its receive time unless
the builder is given another.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

JOINT_STATE = "sensor_msgs/msg/JointState"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE = "geometry_msgs/msg/PoseStamped"
POSE_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF = "tf2_msgs/msg/TFMessage"
TF_DEFINITION = "geometry_msgs/TransformStamped[] transforms"
START_NS = 1_700_000_000 * 10**9  # a plausible wall-clock start [ns]

KINDS = ("ros1", "sqlite3", "mcap")


def typestore_of(kind: str) -> Typestore:
    """The type store a bag of ``kind`` is written with (ROS 1 Noetic lacks tf2_msgs)."""
    if kind != "ros1":
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(TF_DEFINITION, TF))
    return store


@dataclass
class Topic:
    """One topic to write: its messages ``(receive time [ns], message)``."""

    name: str
    msgtype: str
    messages: list[tuple[int, Any]] = field(default_factory=list)


class BagMessages:
    """Build messages of one type store (``kind``): joint states and base poses."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.store = typestore_of(kind)
        self.types = self.store.types

    def header(self, stamp_ns: int, frame: str = "") -> Any:
        time = self.types["builtin_interfaces/msg/Time"](
            sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9
        )
        if self.kind == "ros1":
            return self.types["std_msgs/msg/Header"](seq=0, stamp=time, frame_id=frame)
        return self.types["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def joint_state(self, stamp_ns: int, names: Sequence[str], positions: np.ndarray) -> Any:
        empty = np.zeros(0)
        return self.types[JOINT_STATE](
            header=self.header(stamp_ns),
            name=list(names),
            position=np.asarray(positions, dtype=np.float64),
            velocity=empty,
            effort=empty,
        )

    def pose(self, xyzquat: np.ndarray) -> Any:
        point = self.types["geometry_msgs/msg/Point"](*map(float, xyzquat[:3]))
        quaternion = self.types["geometry_msgs/msg/Quaternion"](*map(float, xyzquat[3:7]))
        return self.types["geometry_msgs/msg/Pose"](position=point, orientation=quaternion)

    def base(self, msgtype: str, stamp_ns: int, xyzquat: np.ndarray, child: str) -> Any:
        header = self.header(stamp_ns, "odom")
        covariance = self.types["geometry_msgs/msg/PoseWithCovariance"]
        if msgtype == POSE:
            return self.types[POSE](header=header, pose=self.pose(xyzquat))
        if msgtype == POSE_COVARIANCE:
            pose = covariance(pose=self.pose(xyzquat), covariance=np.zeros(36))
            return self.types[POSE_COVARIANCE](header=header, pose=pose)
        if msgtype == ODOMETRY:
            twist = self.types["geometry_msgs/msg/TwistWithCovariance"](
                twist=self.types["geometry_msgs/msg/Twist"](
                    linear=self.types["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0),
                    angular=self.types["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0),
                ),
                covariance=np.zeros(36),
            )
            pose = covariance(pose=self.pose(xyzquat), covariance=np.zeros(36))
            return self.types[ODOMETRY](header=header, child_frame_id=child, pose=pose, twist=twist)
        assert msgtype == TF, msgtype
        vector = self.types["geometry_msgs/msg/Vector3"](*map(float, xyzquat[:3]))
        rotation = self.types["geometry_msgs/msg/Quaternion"](*map(float, xyzquat[3:7]))
        transform = self.types["geometry_msgs/msg/Transform"](translation=vector, rotation=rotation)
        other = self.types["geometry_msgs/msg/TransformStamped"](
            header=self.header(stamp_ns, "base_link"),
            child_frame_id="some_sensor",
            transform=self.types["geometry_msgs/msg/Transform"](
                translation=self.types["geometry_msgs/msg/Vector3"](0.1, 0.0, 0.0),
                rotation=self.types["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0),
            ),
        )
        stamped = self.types["geometry_msgs/msg/TransformStamped"](
            header=header, child_frame_id=child, transform=transform
        )
        return self.types[TF](transforms=[other, stamped])


def bag_path(folder: Path, kind: str, name: str = "motion", single_file: bool = False) -> Path:
    """Where :func:`write_topics` writes: ``name.bag``, a ``name`` folder, or the folder's
    storage file when ``single_file``."""
    if kind == "ros1":
        return folder / f"{name}.bag"
    if single_file:
        return folder / name / f"{name}.{'mcap' if kind == 'mcap' else 'db3'}"
    return folder / name


def write_topics(folder: Path, kind: str, topics: Sequence[Topic], name: str = "motion") -> Path:
    """Write ``topics`` to a bag of ``kind`` in ``folder``; the bag's path (a file for ROS 1,
    a folder for ROS 2)."""
    store = typestore_of(kind)
    path = bag_path(folder, kind, name)
    serialize = store.serialize_ros1 if kind == "ros1" else store.serialize_cdr
    if kind == "ros1":
        writer: Any = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer:
        for topic in topics:
            connection = writer.add_connection(topic.name, topic.msgtype, typestore=store)
            for received, message in topic.messages:
                writer.write(connection, received, serialize(message, topic.msgtype))
    return path


def joint_topic(
    kind: str,
    motion: Any,
    frames: Sequence[int],
    stamps_ns: Sequence[int],
    order: Sequence[int],
    topic: str = "/joint_states",
    names: Sequence[str] | None = None,
    header_ns: Sequence[int] | None = None,
) -> Topic:
    """``motion``'s joints at ``frames`` as JointState messages received at ``stamps_ns`` (and
    stamped so, or ``header_ns``), the joints listed in ``order`` (indices into
    ``motion.joint_names``), named ``names`` (default the motion's)."""
    build = BagMessages(kind)
    joint_names = list(names or motion.joint_names)
    root = motion.q.shape[1] - len(motion.joint_names)
    listed = [joint_names[i] for i in order]
    headers = list(header_ns if header_ns is not None else stamps_ns)
    messages = [
        (stamp, build.joint_state(header, listed, motion.q[frame, root:][list(order)]))
        for frame, stamp, header in zip(frames, stamps_ns, headers, strict=True)
    ]
    return Topic(topic, JOINT_STATE, messages)


def base_topic(
    kind: str,
    poses: np.ndarray,
    stamps_ns: Sequence[int],
    msgtype: str = ODOMETRY,
    topic: str = "/odom",
    child: str = "base_link",
) -> Topic:
    """Poses ``(n, 7)`` (x y z qx qy qz qw) of the frame ``child`` as ``msgtype`` messages."""
    build = BagMessages(kind)
    messages = [
        (stamp, build.base(msgtype, stamp, pose, child))
        for pose, stamp in zip(poses, stamps_ns, strict=True)
    ]
    return Topic(topic, msgtype, messages)


def uneven_frames(n_frames: int, seed: int, steps: Sequence[int] = (1, 2, 2, 3)) -> np.ndarray:
    """Indices ``0 = f_0 < f_1 < …`` of a motion's frames, spaced by steps drawn from
    ``steps`` (median 2: half the motion's rate, intervals from 0.5× to 1.5× the median)."""
    rng = np.random.default_rng(seed)
    frames = [0]
    while True:
        step = int(rng.choice(steps))
        if frames[-1] + step >= n_frames:
            return np.array(frames)
        frames.append(frames[-1] + step)


def stamps_of(frames: np.ndarray, dt: float, start_ns: int = START_NS) -> list[int]:
    """Stamps [ns] of ``frames`` of a motion sampled every ``dt`` [s]."""
    return [start_ns + round(float(f) * dt * 1e9) for f in frames]
