"""Hostile files and values at the library's gates: bounded reads, strict JSON, physical ranges.

Each case must end in a specific SotseqError with its reason — never a hang, a traceback of
another kind, or a read without end.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sotseq.errors import MotionError, MotionFileError, MotionTooLongError, SotseqError
from sotseq.io.files import parse_json, read_bounded, read_json
from sotseq.io.motion_files import read_motion
from sotseq.motion import MAX_RESAMPLING_GROWTH, make_motion


class RefusedError(SotseqError):
    pass


def test_read_bounded_refuses_what_is_not_a_regular_file(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for path in (Path("/dev/zero"), tmp_path):
        with pytest.raises(RefusedError, match="is not a regular file"):
            read_bounded(path, 100, "input", RefusedError)
    # a FIFO with no writer would block open(); it is refused before reading
    fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        with pytest.raises(RefusedError, match="is not a regular file"):
            read_bounded(f"/proc/self/fd/{fd}", 100, "input", RefusedError)
    finally:
        os.close(fd)


def test_read_bounded_stops_at_the_limit(tmp_path: Path) -> None:
    path = tmp_path / "big.json"
    path.write_bytes(b"x" * 101)
    with pytest.raises(RefusedError, match="larger than the limit of 100 bytes"):
        read_bounded(path, 100, "input", RefusedError)
    assert read_bounded(path, 101, "input", RefusedError) == b"x" * 101
    with pytest.raises(RefusedError, match="does not exist"):
        read_bounded(tmp_path / "absent", 100, "input", RefusedError)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ('{"dt": NaN}', "NaN, Infinity"),
        ('{"dt": Infinity}', "NaN, Infinity"),
        ('{"dt": -Infinity}', "a digit is required after the minus sign"),
        ('{"dt": 1e400}', "beyond the range of a double"),
        ('{"n": ' + "9" * 5000 + "}", "more than 18 digits"),
        ("[" * 100_000 + "]" * 100_000, "nests deeper"),
        ('{"a": 1', "ends before its document"),
        ("", "it is empty"),
        ("[1] [2]", "text follows its document"),
        ('{"a": nul}', "is no JSON value"),
        (b'{"robot": "\xff"}', "is not UTF-8 text"),
    ],
)
def test_parse_json_is_strict(text: str | bytes, reason: str) -> None:
    with pytest.raises(RefusedError, match=reason):
        parse_json(text, "the document", RefusedError)


def test_parse_json_keeps_plain_documents() -> None:
    assert parse_json('{"a": [1, -2.5e3, "x", null, true]}', "doc", RefusedError) == {
        "a": [1, -2500.0, "x", None, True]
    }
    assert parse_json(b'\xef\xbb\xbf{"a": 1}', "doc", RefusedError) == {"a": 1}


def test_read_json_reads_bounded(tmp_path: Path) -> None:
    path = tmp_path / "doc.json"
    path.write_text('{"a": 1}')
    assert read_json(path, "library", RefusedError) == {"a": 1}
    with pytest.raises(RefusedError, match="larger than the limit"):
        read_json(path, "library", RefusedError, limit=3)


def _document(talos, **changes) -> dict:
    q = np.tile(talos.reference_posture, (10, 1))
    document = {"robot": "talos", "dt": 0.005, "q": q.tolist()}
    document.update(changes)
    return document


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ('{"robot": "talos", "dt": NaN, "q": [[0]]}', "NaN, Infinity"),
        ('{"robot": "talos", "dt": 1e999, "q": [[0]]}', "beyond the range of a double"),
        ('{"robot": "talos", "dt": 0.005, "q": [[' + "1" * 40 + "]]}", "more than 18 digits"),
    ],
)
def test_json_motion_with_unrenderable_numbers_is_refused(
    tmp_path: Path, text: str, reason: str
) -> None:
    path = tmp_path / "m.json"
    path.write_text(text)
    with pytest.raises(MotionFileError, match=reason):
        read_motion(path)


def test_npz_that_unpacks_beyond_the_limit_is_refused_before_loading(
    tmp_path: Path, monkeypatch
) -> None:
    import sotseq.io.motion_files as motion_files

    buffer = io.BytesIO()
    np.savez_compressed(buffer, q=np.zeros((20_000, 39)), dt=np.array(0.005))
    path = tmp_path / "bomb.npz"
    path.write_bytes(buffer.getvalue())
    assert path.stat().st_size < 100_000  # zeros compress ~1000:1
    monkeypatch.setattr(motion_files, "MAX_MOTION_FILE_BYTES", 1_000_000)
    with pytest.raises(MotionFileError, match=r"unpacks to \d+ bytes; the limit is 1000000"):
        read_motion(path)


def test_npz_with_text_where_numbers_belong_is_a_motion_error(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    with zipfile.ZipFile(path, "w") as archive:
        for name, value in {"robot": np.array("talos"), "dt": np.array("fast")}.items():
            with archive.open(f"{name}.npy", "w") as handle:
                np.lib.format.write_array(handle, value)
        with archive.open("q.npy", "w") as handle:
            np.lib.format.write_array(handle, np.zeros((3, 39)))
    with pytest.raises(MotionError, match="dt must be a number of seconds"):
        read_motion(path)


def test_motion_file_that_is_a_device_is_refused(tmp_path: Path) -> None:
    link = tmp_path / "m.json"
    link.symlink_to("/dev/zero")
    with pytest.raises(MotionFileError, match="is not a regular file"):
        read_motion(link)


def test_resampling_is_bounded_by_the_frames_it_would_make(talos) -> None:
    q = np.tile(talos.reference_posture, (4, 1))
    with pytest.raises(MotionError, match=r"gap of 299\.998 s after frame 2.*would give 300001"):
        make_motion(talos, q, timestamps=[0.0, 0.001, 0.002, 300.0])
    # within the growth bound, but beyond the request's frame limit: counted after resampling
    stamps = [0.0, 0.001, 0.002, 0.002 + 0.001 * (MAX_RESAMPLING_GROWTH * 4 - 3)]
    with pytest.raises(MotionTooLongError, match=r"resampled .* has 16 frames; the limit is 10"):
        make_motion(talos, q, timestamps=stamps, max_frames=10)
    assert make_motion(talos, q, timestamps=stamps).n_frames == 16


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        ({"dt": 1e308}, r"dt must be a sampling period in \[1e-05, 1\] s, got 1e\+308"),
        ({"dt": 1e-9}, "dt must be a sampling period"),
        ({"timestamps": [1e300 + i for i in range(10)]}, "timestamps must be within"),
    ],
)
def test_absurd_timing_is_refused(talos, changes: dict, reason: str) -> None:
    document = _document(talos)
    document.pop("dt")
    document.update(changes if "timestamps" in changes else {"dt": changes["dt"]})
    with pytest.raises(MotionError, match=reason):
        make_motion(
            talos,
            document["q"],
            dt=document.get("dt"),
            timestamps=document.get("timestamps"),
        )


@pytest.mark.parametrize(
    ("column", "value", "reason"),
    [
        (0, 1e308, r"q\[3, 0\] = 1e\+308 \(root_joint\) .* no plausible position"),
        (2, -2e4, r"\(root_joint\) .* no plausible position"),
        (10, 1e308, r"q\[3, 10\] = 1e\+308 \(leg_left_4_joint\) .* two turns beyond"),
        (20, -40.0, r"two turns beyond the joint limits"),
    ],
)
def test_joint_values_no_robot_reaches_are_refused(
    talos, column: int, value: float, reason: str
) -> None:
    q = np.tile(talos.reference_posture, (10, 1))
    q[3, column] = value
    with pytest.raises(MotionError, match=reason):
        make_motion(talos, q, dt=0.005)


def test_joint_values_near_the_limits_are_kept(talos) -> None:
    """Encoder offsets and unwrapped angles a little past the limits are real data."""
    q = np.tile(talos.reference_posture, (10, 1))
    q[:, 20] = talos.model.upperPositionLimit[20] + 1.0
    q[:, 0] = 250.0  # a walk far from the origin
    motion = make_motion(talos, q, dt=0.005)
    assert motion.q[0, 20] == pytest.approx(q[0, 20])


def test_errors_render_as_json(talos) -> None:
    """Every message above is plain text a service can put in a JSON detail."""
    q = np.tile(talos.reference_posture, (10, 1))
    q[3, 10] = 1e308
    with pytest.raises(MotionError) as info:
        make_motion(talos, q, dt=0.005)
    json.dumps({"detail": str(info.value)}, allow_nan=False)
