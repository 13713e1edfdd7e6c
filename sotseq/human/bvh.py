"""Motion-capture recordings in BVH: read them into world joint positions in sotseq's frame.

A BVH file is parsed by ``bvhio`` (its transform hierarchy gives every joint's world position
per frame). ``bvhio`` trusts its input — a file that ends before its reader expects sends it
into an endless loop — so :func:`check_bvh_text` first checks the whole layout, on the lines
``bvhio`` will read (:func:`bvh_lines`: one line-splitting rule for both): the joint grammar,
the channels, and exactly ``Frames`` lines of one plain number per channel after ``Frame
Time``. ``bvhio`` is then given that text with its tokens joined by single spaces, so what was
checked is what is parsed. Files are read bounded (:func:`sotseq.io.files.read_bounded`).

Positions are returned in metres in sotseq's world (Z up). BVH files are usually Y up with
the actor facing +Z, so ``up="y"`` maps (x, y, z) to (z, x, y): the actor then faces +x with
its left on +y, as the robots do. The unit is read from the stature (the height span of the
skeleton's joints in its first frame, ankle or toe to head joint): the first of metres,
centimetres, millimetres and inches that makes it a plausible adult's (1.2–2.2 m). Files in
other units (the CMU conversions use about 1/0.45 inch) are scaled to
:data:`NOMINAL_STATURE`; pass ``units`` to override. Retargeting rescales to the model anyway.
"""

from __future__ import annotations

import io
import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sotseq.errors import MotionTooLongError, SotseqError, UnknownJointError
from sotseq.io.files import decode_text, read_bounded

MAX_BVH_BYTES = 200 * 2**20
MIN_FRAME_TIME = 1e-4  # [s] 10 kHz
MAX_FRAME_TIME = 1.0  # [s] 1 Hz
NOMINAL_STATURE = 1.50  # [m] joint height span (ankle to head joint) of a 1.7 m adult
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}
UNIT_SCALE_RANGE = (1e-6, 1e3)  # [m per file unit] micrometres to kilometres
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


MAX_JOINT_DEPTH = 64  # nesting of JOINT blocks; a skeleton is a dozen deep
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$", re.ASCII)


def _plain_numbers(values: list[str]) -> bool:
    """Whether every value is a plain decimal number that stays finite as a double."""
    return all(map(_NUMBER.match, values)) and all(math.isfinite(float(v)) for v in values)


def bvh_lines(text: str) -> list[tuple[int, str]]:
    """The non-blank lines of a BVH text as ``(line number, stripped line)``.

    One rule for every reader: lines end at ``\\n``, ``\\r\\n`` or ``\\r`` — the universal
    newlines with which ``bvhio`` reads its file — and a line's tokens are ``line.split()``.
    (``str.splitlines`` would also break at form feeds, ``\\x1c``–``\\x1e``, ``\\x85`` and
    U+2028, and the layout checked would not be the one parsed.)
    """
    rows = []
    for number, line in enumerate(io.StringIO(text, newline=None), start=1):
        stripped = line.strip()
        if stripped:
            rows.append((number, stripped))
    return rows


class _Lines:
    """A cursor over :func:`bvh_lines`, raising :class:`BvhError` at a line that does not fit."""

    def __init__(self, rows: list[tuple[int, str]], source: str) -> None:
        self.rows = rows
        self.source = source
        self.index = 0

    def next(self, what: str) -> list[str]:
        if self.index >= len(self.rows):
            raise BvhError(f"{self.source} ends where {what} should follow")
        self.index += 1
        return self.rows[self.index - 1][1].split()

    def fail(self, message: str) -> BvhError:
        number = self.rows[min(self.index, len(self.rows)) - 1][0]
        return BvhError(f"{self.source}, line {number}: {message}")

    def expect(self, tokens: list[str], what: str) -> None:
        if self.next(what) != tokens:
            raise self.fail(f"expected {' '.join(tokens)!r} ({what})")

    def offset(self) -> None:
        tokens = self.next("OFFSET x y z")
        if tokens[0] != "OFFSET" or len(tokens) != 4 or not _plain_numbers(tokens[1:]):
            raise self.fail("expected 'OFFSET x y z' with three finite numbers")


def _check_joint(lines: _Lines, depth: int) -> int:
    """Check one joint block after its ``ROOT``/``JOINT`` line; return its channel count.

    The grammar ``bvhio`` parses: ``{``, ``OFFSET x y z``, ``CHANNELS n name…``, then any
    number of ``JOINT name`` blocks and ``End Site { OFFSET x y z }``, then ``}``.
    """
    if depth > MAX_JOINT_DEPTH:
        raise lines.fail(f"joints nest more than {MAX_JOINT_DEPTH} deep")
    lines.expect(["{"], "the joint's opening brace")
    lines.offset()
    tokens = lines.next("CHANNELS n …")
    if (
        tokens[0] != "CHANNELS"
        or len(tokens) < 2
        or not tokens[1].isascii()
        or not tokens[1].isdigit()
    ):
        raise lines.fail("expected 'CHANNELS n' followed by n channel names")
    names = tokens[2:]
    if int(tokens[1]) != len(names):
        raise lines.fail(f"CHANNELS declares {tokens[1]} channels but names {len(names)}")
    unknown = [n for n in names if n not in CHANNEL_NAMES]
    if unknown:
        raise lines.fail(f"unknown channel {unknown[0]!r}; known: {', '.join(CHANNEL_NAMES)}")
    channels = len(names)
    while True:
        tokens = lines.next("JOINT, End Site or '}'")
        if tokens[0] == "JOINT" and len(tokens) >= 2:
            channels += _check_joint(lines, depth + 1)
        elif tokens == ["End", "Site"]:
            lines.expect(["{"], "the end site's opening brace")
            lines.offset()
            lines.expect(["}"], "the end site's closing brace")
        elif tokens == ["}"]:
            return channels
        else:
            raise lines.fail("expected 'JOINT name', 'End Site' or '}'")


def _check_frames(lines: _Lines, channels: int) -> tuple[int, float]:
    """Check the ``MOTION`` section; return the frame count and the frame time [s]."""
    source = lines.source
    lines.expect(["MOTION"], "the MOTION section after the hierarchy")
    tokens = lines.next("'Frames: N'")
    if (
        len(tokens) != 2
        or tokens[0] != "Frames:"
        or not (tokens[1].isascii() and tokens[1].isdigit())
    ):
        raise lines.fail("MOTION must begin with 'Frames: N'")
    frames = int(tokens[1])
    tokens = lines.next("'Frame Time: T'")
    if len(tokens) != 3 or tokens[:2] != ["Frame", "Time:"] or not _NUMBER.match(tokens[2]):
        raise lines.fail("'Frame Time: T' must follow the frame count")
    frame_time = float(tokens[2])
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise BvhError(
            f"{source}: frame time {frame_time:g} s is outside "
            f"[{MIN_FRAME_TIME:g}, {MAX_FRAME_TIME:g}] s"
        )
    if frames < 2:
        raise BvhError(f"{source} has {frames} frame(s); a motion needs at least 2")
    rows = lines.rows[lines.index :]
    if len(rows) != frames:
        raise BvhError(f"{source} declares {frames} frames but holds {len(rows)} frame lines")
    for frame, (number, line) in enumerate(rows):
        values = line.split()
        if len(values) != channels:
            raise BvhError(
                f"{source}: frame {frame} (line {number}) holds {len(values)} values; the "
                f"skeleton has {channels} channels"
            )
        if not _plain_numbers(values):
            raise BvhError(
                f"{source}: frame {frame} (line {number}) holds a non-numeric or non-finite value"
            )
    return frames, frame_time


def check_bvh_text(text: str, source: str = "BVH") -> tuple[int, float]:
    """Check a BVH text's whole layout, line by line as ``bvhio`` reads it.

    Returns its frame count and frame time [s]. A text that passes is parsed by ``bvhio``
    without reaching the end of the file early (where its reader loops for ever).

    Raises:
        BvhError: with the first problem found and its line: the sections, the joint grammar
            and its depth, channel names and counts, the frame count, the frame time, and
            exactly ``Frames`` lines of one plain decimal number per channel.
    """
    lines = _Lines(bvh_lines(text), source)
    if not lines.rows or lines.next("HIERARCHY") != ["HIERARCHY"]:
        raise BvhError(f"{source} is not a BVH file: it must start with HIERARCHY")
    tokens = lines.next("the ROOT joint")
    if tokens[0] != "ROOT" or len(tokens) < 2:
        raise lines.fail("the first joint must be 'ROOT name'")
    channels = _check_joint(lines, depth=1)
    if channels == 0:
        raise BvhError(f"{source} declares no channels")
    return _check_frames(lines, channels)


def _canonical_text(text: str) -> str:
    """The text ``bvhio`` is given: :func:`bvh_lines` with tokens joined by single spaces."""
    return "".join(" ".join(line.split()) + "\n" for _, line in bvh_lines(text))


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
        low, high = UNIT_SCALE_RANGE
        if not (math.isfinite(scale) and low <= scale <= high):
            raise BvhError(
                f"unit scale must be a positive number of metres per unit in [{low:g}, {high:g}], "
                f"not {units!r}"
            )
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
        path: the ``.bvh`` file (a regular file of at most :data:`MAX_BVH_BYTES`).
        units: ``"auto"`` (from the stature), one of :data:`UNITS`, or metres per file unit.
        up: the file's up axis, ``"y"`` (BVH's usual convention) or ``"z"``.

    Raises:
        BvhError: missing, oversized, not a regular file, not UTF-8, or malformed; absurd
            frame time; unknown units or up axis.
    """
    data = read_bounded(path, MAX_BVH_BYTES, "BVH file", BvhError)
    return parse_bvh(decode_text(data, f"BVH file {path}", BvhError), str(path), units, up)


def parse_bvh(
    text: str,
    source: str = "the BVH document",
    units: str | float = "auto",
    up: str = "y",
    max_frames: int | None = None,
) -> Recording:
    """A BVH document given as text (an upload, or a file's content).

    Raises:
        BvhError: as :func:`read_bvh`.
        MotionTooLongError: more frames than ``max_frames``.
    """
    _check_up(up)
    frames, frame_time = check_bvh_text(text, source=source)
    if max_frames is not None and frames > max_frames:
        raise MotionTooLongError(f"{source} has {frames} frames; the limit is {max_frames}")
    with tempfile.TemporaryDirectory(prefix="sotseq-bvh-") as folder:  # bvhio reads files only
        path = Path(folder) / "checked.bvh"
        path.write_text(_canonical_text(text), encoding="utf-8")
        return _recording(path, source, frame_time, units, up)
