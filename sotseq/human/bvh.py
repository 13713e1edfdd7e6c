"""Motion-capture recordings in BVH: read them into world joint positions in sotseq's frame.

A BVH file is parsed by ``bvhio`` (its transform hierarchy gives every joint's world position
per frame). ``bvhio`` trusts its input — a file with fewer frame lines than it declares sends
its reader into an endless loop — so :func:`check_bvh_text` first checks the layout itself:
the ``HIERARCHY`` and ``MOTION`` sections, balanced braces, the channel count, and exactly
``Frames`` lines of one finite number per channel after ``Frame Time``.

Positions are returned in metres in sotseq's world (Z up). BVH files are usually Y up with
the actor facing +Z, so ``up="y"`` maps (x, y, z) to (z, x, y): the actor then faces +x with
its left on +y, as the robots do. The unit is read from the stature (the height span of the
skeleton's joints in its first frame, ankle or toe to head joint): the first of metres,
centimetres, millimetres and inches that makes it a plausible adult's (1.2–2.2 m). Files in
other units (the CMU conversions use about 1/0.45 inch) are scaled to
:data:`NOMINAL_STATURE`; pass ``units`` to override. Retargeting rescales to the model anyway.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sotseq.errors import MotionTooLongError, SotseqError, UnknownJointError

MAX_BVH_BYTES = 200 * 2**20
MIN_FRAME_TIME = 1e-4  # [s] 10 kHz
MAX_FRAME_TIME = 1.0  # [s] 1 Hz
NOMINAL_STATURE = 1.50  # [m] joint height span (ankle to head joint) of a 1.7 m adult
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}
PLAUSIBLE_STATURE = (1.2, 2.2)  # [m]
UP_AXES = ("y", "z")
CHANNEL_NAMES = tuple(f"{axis}{kind}" for kind in ("position", "rotation") for axis in "XYZ")


class BvhError(SotseqError):
    """A BVH file cannot be read: missing, malformed, or with absurd timing or units."""


@dataclass(frozen=True)
class Recording:
    """Joint positions of a motion-capture recording, in metres in sotseq's world (Z up).

    Attributes:
        source: the file it was read from.
        joint_names: the skeleton's joints, parents before children (BVH order).
        parents: index of each joint's parent in ``joint_names`` (−1 for the root).
        positions: ``(frames, joints, 3)`` world positions [m].
        frame_time: [s] between frames.
        units: how file units were turned into metres (``"cm"``, ``"nominal stature"``…).
        unit_scale: metres per file unit.
    """

    source: str
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    positions: np.ndarray
    frame_time: float
    units: str
    unit_scale: float

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        return (self.n_frames - 1) * self.frame_time

    def joint(self, name: str) -> np.ndarray:
        """``(frames, 3)`` positions of joint ``name``."""
        try:
            return self.positions[:, self.joint_names.index(name)]
        except ValueError:
            raise UnknownJointError(name, self.joint_names) from None


_MOTION_LINE = re.compile(r"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def check_bvh_text(text: str, source: str = "BVH") -> tuple[int, float]:
    """Check a BVH file's layout; return its frame count and frame time.

    Raises:
        BvhError: with the first problem found (section, braces, channel count, frame count,
            frame time, non-numeric or non-finite values).
    """
    parts = _MOTION_LINE.split(text, maxsplit=1)
    tokens = parts[0].split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise BvhError(f"{source} is not a BVH file: it must start with HIERARCHY")
    if len(parts) < 2:
        raise BvhError(f"{source} has no MOTION section")
    motion = parts[1]
    if "ROOT" not in tokens:
        raise BvhError(f"{source} has no ROOT joint")
    if tokens.count("{") != tokens.count("}"):
        raise BvhError(f"{source}: unbalanced braces in the HIERARCHY section")
    channels = 0
    for i, token in enumerate(tokens):
        if token == "CHANNELS":
            try:
                count = int(tokens[i + 1])
            except (IndexError, ValueError):
                raise BvhError(f"{source}: a CHANNELS line has no channel count") from None
            unknown = [n for n in tokens[i + 2 : i + 2 + count] if n not in CHANNEL_NAMES]
            if unknown:
                raise BvhError(
                    f"{source}: unknown channel {unknown[0]!r}; known: {', '.join(CHANNEL_NAMES)}"
                )
            channels += count
    if channels == 0:
        raise BvhError(f"{source} declares no channels")
    lines = motion.strip().splitlines()
    frames_line = lines[0].split() if lines else []
    if len(frames_line) != 2 or frames_line[0] != "Frames:" or not frames_line[1].isdigit():
        raise BvhError(f"{source}: MOTION must begin with 'Frames: N'")
    frames = int(frames_line[1])
    time_line = lines[1].split() if len(lines) > 1 else []
    if (
        len(time_line) != 3
        or time_line[:2] != ["Frame", "Time:"]
        or not _NUMBER.match(time_line[2])
    ):
        raise BvhError(f"{source}: 'Frame Time: T' must follow the frame count")
    frame_time = float(time_line[2])
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise BvhError(
            f"{source}: frame time {frame_time:g} s is outside "
            f"[{MIN_FRAME_TIME:g}, {MAX_FRAME_TIME:g}] s"
        )
    if frames < 2:
        raise BvhError(f"{source} has {frames} frame(s); a motion needs at least 2")
    rows = [line.split() for line in lines[2:] if line.strip()]
    if len(rows) != frames:
        raise BvhError(f"{source} declares {frames} frames but holds {len(rows)} frame lines")
    short = next((i for i, row in enumerate(rows) if len(row) != channels), None)
    if short is not None:
        raise BvhError(
            f"{source}: frame {short} holds {len(rows[short])} values; the skeleton has "
            f"{channels} channels"
        )
    values = [value for row in rows for value in row]
    try:
        numbers = np.array(values, dtype=float)
    except ValueError:
        raise BvhError(f"{source}: the MOTION data holds a non-numeric value") from None
    if not np.all(np.isfinite(numbers)):
        raise BvhError(f"{source}: the MOTION data holds a non-finite value")
    return frames, frame_time


def _world_positions(path: Path) -> tuple[list[str], list[int], np.ndarray]:
    import bvhio

    root = bvhio.readAsHierarchy(str(path))
    joints = [joint for joint, _, _ in root.layout()]
    index = {id(joint): i for i, joint in enumerate(joints)}
    parents = [index.get(id(joint.Parent), -1) if joint.Parent else -1 for joint in joints]
    positions = np.empty((len(root.Keyframes), len(joints), 3))
    for frame in range(len(root.Keyframes)):
        root.loadPose(frame, recursive=True)
        for i, joint in enumerate(joints):
            positions[frame, i] = tuple(joint.PositionWorld)
    return [joint.Name for joint in joints], parents, positions


def _unit_scale(
    stature: float, extent: float, units: str | float, source: str
) -> tuple[str, float]:
    if not isinstance(units, str):
        scale = float(units)
        if not (math.isfinite(scale) and scale > 0):
            raise BvhError(f"unit scale must be a positive number of metres, not {units!r}")
        return f"{scale:g} m per unit", scale
    if units in UNITS:
        return units, UNITS[units]
    if units != "auto":
        raise BvhError(f"unknown units {units!r}; known: auto, {', '.join(UNITS)}")
    if not stature > 1e-3 * extent:  # float32 joint positions: a flat skeleton is ~1e-6 tall
        raise BvhError(f"{source}: the skeleton has no height in its first frame")
    low, high = PLAUSIBLE_STATURE
    for name, scale in UNITS.items():
        if low <= stature * scale <= high:
            return name, scale
    return "nominal stature", NOMINAL_STATURE / stature


def _recording(
    path: Path, source: str, frame_time: float, units: str | float, up: str
) -> Recording:
    try:
        names, parents, raw = _world_positions(path)
    except (SyntaxError, ValueError, IndexError, KeyError, TypeError) as exc:
        raise BvhError(f"malformed BVH file {source}: {exc}") from None
    if len(set(names)) != len(names):
        raise BvhError(f"{source}: joint names are not unique")
    world = raw[..., [2, 0, 1]] if up == "y" else raw
    stature = float(np.ptp(world[0, :, 2]))
    extent = float(np.max(np.ptp(world[0], axis=0)))
    unit_name, scale = _unit_scale(stature, extent, units, source)
    return Recording(
        source=source,
        joint_names=tuple(names),
        parents=tuple(parents),
        positions=world * scale,
        frame_time=frame_time,
        units=unit_name,
        unit_scale=scale,
    )


def _check_up(up: str) -> None:
    if up not in UP_AXES:
        raise BvhError(f"unknown up axis {up!r}; known: {', '.join(UP_AXES)}")


def read_bvh(path: str | os.PathLike[str], units: str | float = "auto", up: str = "y") -> Recording:
    """Read a BVH file into world joint positions [m], Z up.

    Args:
        path: the ``.bvh`` file.
        units: ``"auto"`` (from the stature), one of :data:`UNITS`, or metres per file unit.
        up: the file's up axis, ``"y"`` (BVH's usual convention) or ``"z"``.

    Raises:
        BvhError: missing, oversized or malformed file; absurd frame time; unknown units or up
            axis.
    """
    path = Path(path)
    _check_up(up)
    try:
        size = path.stat().st_size
        if size > MAX_BVH_BYTES:
            raise BvhError(f"{path} is {size} bytes; the limit is {MAX_BVH_BYTES}")
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise BvhError(f"BVH file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BvhError(f"cannot read BVH file {path}: {exc}") from None
    _, frame_time = check_bvh_text(text, source=str(path))
    return _recording(path, str(path), frame_time, units, up)


def parse_bvh(
    text: str,
    source: str = "the BVH document",
    units: str | float = "auto",
    up: str = "y",
    max_frames: int | None = None,
) -> Recording:
    """A BVH document given as text (an upload), read as :func:`read_bvh` reads a file.

    Raises:
        BvhError: as :func:`read_bvh`.
        MotionTooLongError: more frames than ``max_frames``.
    """
    _check_up(up)
    frames, frame_time = check_bvh_text(text, source=source)
    if max_frames is not None and frames > max_frames:
        raise MotionTooLongError(f"{source} has {frames} frames; the limit is {max_frames}")
    with tempfile.TemporaryDirectory(prefix="sotseq-bvh-") as folder:  # bvhio reads files only
        path = Path(folder) / "upload.bvh"
        path.write_text(text, encoding="utf-8")
        return _recording(path, source, frame_time, units, up)
