"""Motion files: JSON, NPZ and CSV readers and writers (``sotseq/motion/v1``).

NPZ (the reference contract, kept stable):
    ``q`` (T × nq float, pinocchio order), ``dt`` (scalar [s]), ``robot`` (registry name or URDF
    path), optional ``joint_names`` (the joint order of ``q``'s columns after the root),
    optional ``contacts`` (candidate names), optional ``truth`` (a JSON string:
    ``{"segments": [{"t_start", "t_end", "label", "tasks": [{"name", "kind", "frame",
    "target", "gain", "priority", "held"}]}]}``), ``schema``. Read with ``allow_pickle=False``.
JSON:
    an object with the same fields; ``timestamps`` [s] may replace ``dt``.
CSV:
    ``# robot: NAME`` and optional ``# contacts: a,b`` comment lines, then a header row
    ``time,<columns>`` and one row per frame. Columns are joint names; the free-flyer root, if
    present, is ``root_x, root_y, root_z, root_qx, root_qy, root_qz, root_qw``.
ROS bags (read only):
    a ``.bag``, ``.mcap`` or ``.db3`` file, or a ROS 2 bag folder: its ``/joint_states`` topic
    (or the :class:`~sotseq.io.bags.BagOptions` given), read by :func:`sotseq.io.bags.read_bag`.

Every reader ends in :func:`sotseq.motion.make_motion`, so files get the same validation as any
other input. Writers are atomic.
"""

from __future__ import annotations

import csv
import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from sotseq.errors import MotionFileError
from sotseq.io.atomic import atomic_write
from sotseq.io.bags import BAG_SUFFIXES, BagOptions, is_bag
from sotseq.io.files import MAX_MOTION_FILE_BYTES, decode_text, parse_json, read_bounded
from sotseq.io.json_stream import load_json_stream
from sotseq.motion import MOTION_SCHEMA, Motion, make_motion
from sotseq.robots.model import load_robot

ROOT_COLUMNS = ("root_x", "root_y", "root_z", "root_qx", "root_qy", "root_qz", "root_qw")
FORMATS = (".npz", ".json", ".csv")


def check_motion_path(path: str | os.PathLike[str]) -> str:
    """The format (suffix) of a motion file name; :class:`MotionFileError` if unsupported."""
    return _format(Path(path))


def _format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise MotionFileError(
            f"unsupported motion file {path.name!r}: expected one of {', '.join(FORMATS)}"
        )
    return suffix


def motion_to_json(motion: Motion) -> dict[str, Any]:
    """The JSON document of a motion (``schema: sotseq/motion/v1``)."""
    document: dict[str, Any] = {
        "schema": MOTION_SCHEMA,
        "robot": motion.robot,
        "dt": motion.dt,
        "joint_names": list(motion.joint_names),
        "q": motion.q.tolist(),
    }
    if motion.contacts:
        document["contacts"] = list(motion.contacts)
    if motion.truth is not None:
        document["truth"] = motion.truth
    return document


def motion_from_json(
    document: Any, robot: str | None = None, max_frames: int | None = None
) -> Motion:
    """Validate a JSON document (as :func:`motion_to_json` writes it) into a :class:`Motion`.

    ``robot`` overrides the document's robot. Raises :class:`MotionFileError` for missing or
    ill-typed fields and the errors of :func:`make_motion` for bad values.
    """
    if not isinstance(document, dict):
        raise MotionFileError("a motion document must be a JSON object")
    schema = document.get("schema", MOTION_SCHEMA)
    if schema != MOTION_SCHEMA:
        raise MotionFileError(f"unsupported motion schema {schema!r}; expected {MOTION_SCHEMA!r}")
    robot_name = robot or document.get("robot")
    if not robot_name or not isinstance(robot_name, str):
        raise MotionFileError("the motion names no robot: add 'robot' or pass one")
    if "q" not in document:
        raise MotionFileError("the motion has no 'q' field")
    truth = document.get("truth")
    if truth is not None and not isinstance(truth, dict):
        raise MotionFileError("'truth' must be an object")
    return make_motion(
        load_robot(robot_name),
        document["q"],
        dt=document.get("dt"),
        timestamps=document.get("timestamps"),
        joint_names=document.get("joint_names"),
        contacts=_names(document.get("contacts", []), "contacts"),
        truth=truth,
        max_frames=max_frames,
    )


def _names(value: Any, field: str) -> list[str]:
    if not isinstance(value, list | tuple | np.ndarray) or not all(
        isinstance(v, str | np.str_) for v in value
    ):
        raise MotionFileError(f"'{field}' must be a list of names")
    return [str(v) for v in value]


def _write_npz(motion: Motion, path: Path) -> None:
    arrays: dict[str, Any] = {
        "schema": np.array(MOTION_SCHEMA),
        "robot": np.array(motion.robot),
        "q": motion.q,
        "dt": np.array(motion.dt),
        "joint_names": np.array(motion.joint_names, dtype=str),
        "contacts": np.array(motion.contacts, dtype=str),
    }
    if motion.truth is not None:
        arrays["truth"] = np.array(json.dumps(motion.truth))
    with atomic_write(path) as handle:
        np.savez_compressed(handle, **arrays)


def _npz_arrays(data: bytes, path: Path) -> dict[str, np.ndarray]:
    """The arrays of an NPZ archive, refused before loading if they would unpack too large."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            unpacked = sum(info.file_size for info in archive.infolist())
        if unpacked > MAX_MOTION_FILE_BYTES:
            raise MotionFileError(
                f"NPZ motion {path} unpacks to {unpacked} bytes; the limit is "
                f"{MAX_MOTION_FILE_BYTES}"
            )
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            return {key: archive[key] for key in archive.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise MotionFileError(f"cannot read NPZ motion {path}: {exc}") from None


def _read_npz(data: bytes, path: Path, robot: str | None, max_frames: int | None) -> Motion:
    content = _npz_arrays(data, path)
    document: dict[str, Any] = {}
    for key in ("schema", "robot"):
        if key in content:
            document[key] = str(content[key])
    if "q" in content:
        document["q"] = content["q"]
    if "dt" in content:
        document["dt"] = content["dt"].item() if content["dt"].size == 1 else content["dt"]
    if "timestamps" in content:
        document["timestamps"] = content["timestamps"]
    for key in ("joint_names", "contacts"):
        if key in content and content[key].size:
            document[key] = [str(v) for v in content[key].ravel()]
    if "truth" in content:
        document["truth"] = parse_json(str(content["truth"]), f"'truth' in {path}", MotionFileError)
    return motion_from_json(document, robot=robot, max_frames=max_frames)


def _write_csv(motion: Motion, path: Path) -> None:
    robot = load_robot(motion.robot)
    columns = ["time", *(ROOT_COLUMNS if robot.has_free_flyer else ()), *motion.joint_names]
    with atomic_write(path, "w") as handle:
        handle.write(f"# robot: {motion.robot}\n")
        if motion.contacts:
            handle.write(f"# contacts: {','.join(motion.contacts)}\n")
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(columns)
        for t, row in zip(motion.times, motion.q, strict=True):
            writer.writerow([repr(float(t)), *(repr(float(v)) for v in row)])


def _read_csv(data: bytes, path: Path, robot: str | None, max_frames: int | None) -> Motion:
    text = decode_text(data, f"CSV motion {path}", MotionFileError)
    meta: dict[str, str] = {}
    lines = []
    for line in text.splitlines():
        if line.startswith("#"):
            key, _, value = line[1:].partition(":")
            meta[key.strip().lower()] = value.strip()
        elif line.strip():
            lines.append(line)
    if not lines:
        raise MotionFileError(f"CSV motion {path} has no header row")
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header, body = [h.strip() for h in rows[0]], rows[1:]
    if not header or header[0].lower() not in ("time", "t"):
        raise MotionFileError(f"CSV motion {path}: the first column must be 'time' [s]")
    widths = sorted({len(row) for row in body})
    if not body or widths != [len(header)]:
        raise MotionFileError(
            f"CSV motion {path}: rows must have {len(header)} values like the header, got {widths}"
        )
    try:
        values = np.array([[float(v) for v in row] for row in body], dtype=float)
    except ValueError as exc:
        raise MotionFileError(f"CSV motion {path}: non-numeric value ({exc})") from None
    names = header[1:]
    has_root = tuple(names[: len(ROOT_COLUMNS)]) == ROOT_COLUMNS
    joint_names = names[len(ROOT_COLUMNS) :] if has_root else names
    contacts = [c for c in meta.get("contacts", "").split(",") if c]
    robot_name = robot or meta.get("robot")
    if not robot_name:
        raise MotionFileError(f"CSV motion {path} names no robot ('# robot: NAME' line)")
    return make_motion(
        load_robot(robot_name),
        values[:, 1:],
        timestamps=values[:, 0],
        joint_names=joint_names,
        contacts=contacts,
        max_frames=max_frames,
    )


def write_motion(motion: Motion, path: str | os.PathLike[str]) -> Path:
    """Write ``motion`` to ``path`` (format from the suffix: .npz, .json, .csv), atomically."""
    path = Path(path)
    suffix = _format(path)
    try:
        if suffix == ".npz":
            _write_npz(motion, path)
        elif suffix == ".json":
            with atomic_write(path, "w") as handle:
                json.dump(motion_to_json(motion), handle)
        else:
            _write_csv(motion, path)
    except OSError as exc:
        raise MotionFileError(f"cannot write {path}: {exc}") from exc
    return path


def read_motion(
    path: str | os.PathLike[str],
    robot: str | None = None,
    max_frames: int | None = None,
    bag: BagOptions | None = None,
) -> Motion:
    """Read and validate a motion file or a ROS bag; ``robot`` overrides the robot the file
    names (a bag names none: by default the robot is guessed from its joint names).

    ``bag``: how to read a ROS bag (default: its ``/joint_states``); refused for other files.
    """
    path = Path(path)
    if is_bag(path):
        return (bag or BagOptions()).read(path, robot=robot, max_frames=max_frames).motion
    if bag is not None:
        raise MotionFileError(
            f"ROS bag options apply to ROS bags ({', '.join(BAG_SUFFIXES)} files or a ROS 2 "
            f"bag folder), not to {path.name!r}"
        )
    suffix = _format(path)
    data = read_bounded(path, MAX_MOTION_FILE_BYTES, "motion file", MotionFileError)
    if suffix == ".npz":
        return _read_npz(data, path, robot, max_frames)
    if suffix == ".csv":
        return _read_csv(data, path, robot, max_frames)
    document = load_json_stream(data, f"JSON motion {path}", MotionFileError)
    return motion_from_json(document, robot=robot, max_frames=max_frames)
