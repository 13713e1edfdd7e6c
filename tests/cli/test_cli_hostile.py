"""Hostile files and options given to the ``sotseq`` command: one line on stderr, exit 2, soon.

The catalogue is by class — device and special files, malformed and unrenderable JSON, broken
NPZ and CSV, absurd numbers, resampling bombs, BVH that splits lines differently, corrupt
libraries and models, options out of range — not by the bytes an earlier report sent. Cases
run in-process through :func:`sotseq.cli.main` (the code the console script runs) under a
SIGALRM deadline, so a hang fails the test instead of stalling the suite; two run as real
subprocesses.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from conftest import deadline

from sotseq.cli import main

DEADLINE = 20.0  # [s] generous: the first case pays pinocchio's model loading
TALOS_NQ = 39


def _posture() -> list[float]:
    from sotseq.robots import load_robot

    return load_robot("talos").reference_posture.tolist()


def _motion_json(folder: Path, name: str = "m.json", **fields) -> Path:
    document = {"robot": "talos", "dt": 0.005, "q": [_posture()] * 10}
    document.update(fields)
    path = folder / name
    path.write_text(json.dumps(document))
    return path


def _text(name: str, content: str | bytes) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = folder / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        return path

    return make


def _symlink(name: str, target: str) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = folder / name
        path.symlink_to(target)
        return path

    return make


def _fifo(folder: Path) -> Path:
    path = folder / "pipe.json"
    os.mkfifo(path)
    return path


def _directory(folder: Path) -> Path:
    path = folder / "dir.json"
    path.mkdir()
    return path


def _json_field(**fields) -> Callable[[Path], Path]:
    return lambda folder: _motion_json(folder, **fields)


def _raw_json(body: str) -> Callable[[Path], Path]:
    return _text("m.json", body)


def _npz(arrays: dict[str, np.ndarray], compressed: bool = True) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        buffer = io.BytesIO()
        (np.savez_compressed if compressed else np.savez)(buffer, **arrays)
        path = folder / "m.npz"
        path.write_bytes(buffer.getvalue())
        return path

    return make


def _npz_with_object_array(folder: Path) -> Path:
    path = folder / "m.npz"
    with zipfile.ZipFile(path, "w") as archive, archive.open("q.npy", "w") as handle:
        np.lib.format.write_array(handle, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    return path


def _csv(body: str) -> Callable[[Path], Path]:
    return _text("m.csv", body)


def _bvh(text: str) -> Callable[[Path], Path]:
    return _text("clip.bvh", text)


GOOD_BVH = (
    "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
    " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 3\nFrame Time: 0.04\n"
    "0 0 0\n0 0 1\n0 0 2\n"
)

HUGE_INT = "1" + "0" * 5000

# (name, file maker or None, command line with {path} for the file, what stderr must say)
MOTION_COMMANDS = [
    "identify {path}",
    "segment {path}",
    "plot {path} -o {out}/x.png",
]

CASES: list[tuple[str, Callable[[Path], Path] | None, str, str]] = [
    # special files
    ("device as JSON", _symlink("m.json", "/dev/zero"), "identify {path}", "not a regular file"),
    ("device as NPZ", _symlink("m.npz", "/dev/urandom"), "identify {path}", "not a regular file"),
    ("device as CSV", _symlink("m.csv", "/dev/zero"), "segment {path}", "not a regular file"),
    ("FIFO", _fifo, "identify {path}", "not a regular file"),
    ("directory", _directory, "identify {path}", "not a regular file"),
    ("missing file", None, "identify {out}/absent.json", "does not exist"),
    ("BVH device", _symlink("clip.bvh", "/dev/zero"), "actions {path}", "not a regular file"),
    (
        "BVH FIFO via import",
        _symlink("clip.bvh", "/dev/stdin"),
        "import-bvh {path} -o {out}/m.npz",
        "not a regular file",
    ),
    # unrenderable and malformed JSON
    (
        "NaN dt",
        _raw_json('{"robot": "talos", "dt": NaN, "q": [[0]]}'),
        "identify {path}",
        "NaN, Infinity",
    ),
    (
        "Infinity in q",
        _raw_json('{"robot": "talos", "dt": 0.005, "q": [[Infinity]]}'),
        "identify {path}",
        "NaN, Infinity",
    ),
    (
        "1e400 dt",
        _raw_json('{"robot": "talos", "dt": 1e400, "q": [[0]]}'),
        "identify {path}",
        "beyond the range of a double",
    ),
    (
        "huge integer",
        _raw_json('{"robot": "talos", "dt": ' + HUGE_INT + ', "q": [[0]]}'),
        "identify {path}",
        "more than 18 digits",
    ),
    ("deep nesting", _raw_json("[" * 50_000 + "]" * 50_000), "identify {path}", "nests deeper"),
    (
        "truncated JSON",
        _raw_json('{"robot": "talos", "dt": 0.0'),
        "identify {path}",
        "cannot read JSON motion",
    ),
    ("JSON array", _raw_json("[1, 2, 3]"), "identify {path}", "must be a JSON object"),
    (
        "non-UTF-8 JSON",
        _text("m.json", b'{"robot": "t\xe9los"}'),
        "identify {path}",
        "is not UTF-8 text",
    ),
    (
        "q of strings",
        _json_field(q=[["a"] * TALOS_NQ] * 3),
        "identify {path}",
        "'q' must be an array of numbers",
    ),
    (
        "ragged q",
        _json_field(q=[[0.0] * TALOS_NQ, [0.0] * 3]),
        "identify {path}",
        "row 1 of 'q' has 3 values",
    ),
    ("q a number", _json_field(q=3.0), "identify {path}", "2-D"),
    ("empty q", _json_field(q=[]), "identify {path}", "the motion is empty"),
    ("one frame", _json_field(q=[[0.0] * TALOS_NQ]), "identify {path}", "at least 2 frames"),
    ("dt string", _json_field(dt="fast"), "identify {path}", "dt must be a number"),
    ("dt 1e308", _json_field(dt=1e308), "identify {path}", "dt must be a sampling period"),
    ("dt negative", _json_field(dt=-0.005), "identify {path}", "dt must be a sampling period"),
    ("dt tiny", _json_field(dt=1e-12), "identify {path}", "dt must be a sampling period"),
    (
        "resampling bomb",
        lambda f: _motion_json(f, dt=None, q=[_posture()] * 4, timestamps=[0, 0.001, 0.002, 300]),
        "identify {path}",
        "gap of 299.998 s",
    ),
    (
        "timestamps backwards",
        lambda f: _motion_json(f, dt=None, q=[_posture()] * 3, timestamps=[0, 0.01, 0.005]),
        "identify {path}",
        "timestamps must increase strictly",
    ),
    (
        "timestamps 1e300",
        lambda f: _motion_json(
            f, dt=None, q=[_posture()] * 3, timestamps=[1e300, 1e300 + 1, 1e300 + 2]
        ),
        "identify {path}",
        "timestamps must be within",
    ),
    (
        "joint 1e308",
        lambda f: _motion_json(f, q=[[*_posture()[:10], 1e308, *_posture()[11:]]] * 3),
        "identify {path}",
        "two turns beyond the joint limits",
    ),
    (
        "root 1e308",
        lambda f: _motion_json(f, q=[[1e308, *_posture()[1:]]] * 3),
        "identify {path}",
        "no plausible position",
    ),
    (
        "bad quaternion",
        lambda f: _motion_json(f, q=[[*_posture()[:3], 0, 0, 0, 0, *_posture()[7:]]] * 3),
        "identify {path}",
        "root quaternion",
    ),
    ("unknown robot", _json_field(robot="hrp2"), "identify {path}", "unknown robot 'hrp2'"),
    ("robot a number", _json_field(robot=3), "identify {path}", "names no robot"),
    (
        "unknown joint",
        _json_field(joint_names=["no_such_joint"]),
        "identify {path}",
        "no_such_joint",
    ),
    (
        "contacts not names",
        _json_field(contacts=[1, 2]),
        "identify {path}",
        "'contacts' must be a list of names",
    ),
    ("truth not an object", _json_field(truth=[1]), "identify {path}", "'truth' must be an object"),
    (
        "schema from the future",
        _json_field(schema="sotseq/motion/v9"),
        "identify {path}",
        "unsupported motion schema",
    ),
    # NPZ
    (
        "NPZ random bytes",
        _text("m.npz", os.urandom(512)),
        "identify {path}",
        "cannot read NPZ motion",
    ),
    ("NPZ object array", _npz_with_object_array, "identify {path}", "cannot read NPZ motion"),
    (
        "NPZ q of text",
        _npz(
            {
                "q": np.array([["a"] * TALOS_NQ] * 3),
                "dt": np.array(0.005),
                "robot": np.array("talos"),
            }
        ),
        "identify {path}",
        "q must be a numeric",
    ),
    (
        "NPZ dt text",
        _npz({"q": np.zeros((3, TALOS_NQ)), "dt": np.array("x"), "robot": np.array("talos")}),
        "identify {path}",
        "dt must be a number",
    ),
    (
        "NPZ no robot",
        _npz({"q": np.zeros((3, TALOS_NQ)), "dt": np.array(0.005)}),
        "identify {path}",
        "names no robot",
    ),
    # CSV
    ("CSV no header", _csv(""), "identify {path}", "has no header row"),
    (
        "CSV wrong first column",
        _csv("# robot: talos\nx,a\n0,1\n"),
        "identify {path}",
        "first column must be 'time'",
    ),
    (
        "CSV text value",
        _csv("# robot: talos\ntime,a\n0,zz\n"),
        "identify {path}",
        "non-numeric value",
    ),
    (
        "CSV ragged",
        _csv("# robot: talos\ntime,a\n0,1\n0.1\n"),
        "identify {path}",
        "rows must have 2 values",
    ),
    ("CSV non-UTF-8", _csv(b"# robot: t\xffl\ntime\n"), "identify {path}", "is not UTF-8 text"),
    ("CSV no robot", _csv("time,a\n0,1\n"), "identify {path}", "names no robot"),
    # BVH
    (
        "BVH U+2028",
        _bvh(GOOD_BVH.replace("0 0 1\n", "0 0 1\u2028")),
        "actions {path}",
        "declares 3 frames but holds 2",
    ),
    (
        "BVH form feed",
        _bvh(GOOD_BVH.replace("MOTION\n", "MOTION\x0c")),
        "actions {path}",
        "expected 'MOTION'",
    ),
    ("BVH truncated", _bvh(GOOD_BVH[:90]), "import-bvh {path} -o {out}/m.npz", "ends where"),
    (
        "BVH binary",
        _text("clip.bvh", b"\x89PNG\r\n\x1a\n\x00\x00"),
        "actions {path}",
        "is not UTF-8 text",
    ),
    (
        "BVH deep",
        _bvh("HIERARCHY\nROOT a\n" + "{\n OFFSET 0 0 0\n CHANNELS 0\n JOINT b\n" * 200),
        "actions {path}",
        "joints nest more than 64 deep",
    ),
    # libraries, models, outputs
    (
        "candidates corrupt",
        _text("lib.json", "{"),
        "identify {m} --candidates {path}",
        "cannot read candidate library",
    ),
    (
        "candidates device",
        _symlink("lib.json", "/dev/zero"),
        "identify {m} --candidates {path}",
        "not a regular file",
    ),
    (
        "model corrupt",
        _text("model.json", '{"schema": "sotseq/sequence-model/v1", "states": 3'),
        "segment {m} --model {path}",
        "cannot read model file",
    ),
    (
        "model NaN",
        _text("model.json", '{"schema": NaN}'),
        "segment {m} --model {path}",
        "NaN, Infinity",
    ),
    (
        "output is a folder",
        lambda f: (f / "d.npz").mkdir() or f / "d.npz",
        "simulate scale --duration 0.1 -o {path}",
        "d.npz",
    ),
    # options
    ("window NaN", None, "identify {m} --window nan", "--window: nan is outside"),
    ("window negative", None, "identify {m} --window -1", "--window: -1 is outside"),
    ("noise infinite", None, "identify {m} --noise inf", "--noise: inf is outside"),
    ("count zero", None, "simulate scale --count 0 -o {out}/m.npz", "--count: 0 is outside"),
    ("count text", None, "simulate scale --count many -o {out}/m.npz", "'many' is not an integer"),
    ("seed negative", None, "evaluate --seed -3", "--seed: -3 is outside"),
    ("duration 1e308", None, "simulate scale --duration 1e308 -o {out}/m.npz", "outside"),
    ("port out of range", None, "serve --port 70000", "--port: 70000 is outside"),
    ("unknown command", None, "frobnicate", "invalid choice: 'frobnicate'"),
    ("missing argument", None, "identify", "the following arguments are required: motion"),
]


@pytest.mark.parametrize(
    ("maker", "command", "message"),
    [case[1:] for case in CASES],
    ids=[case[0] for case in CASES],
)
def test_hostile_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys, maker, command: str, message: str
) -> None:
    path = maker(tmp_path) if maker else None
    good = _motion_json(tmp_path, "good.json")
    argv = command.format(path=path, out=tmp_path, m=good).split()
    with deadline(DEADLINE):
        try:
            code = main(argv)
        except SystemExit as exit_:  # argparse's errors exit from inside parse_args
            code = exit_.code
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1 and lines[0].startswith("sotseq: error:"), captured.err
    assert message in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out


def test_catalogue_covers_the_classes() -> None:
    assert len(CASES) >= 60


@pytest.mark.parametrize(
    "make",
    [_symlink("m.json", "/dev/zero"), _raw_json('{"robot": "talos", "dt": NaN, "q": [[0]]}')],
    ids=["device", "NaN"],
)
def test_console_script_answers_hostile_files_in_one_line(tmp_path: Path, make) -> None:
    path = make(tmp_path)
    sotseq = str(Path(sys.executable).with_name("sotseq"))
    result = subprocess.run(
        [sotseq, "identify", str(path)], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
