"""The ``import-bvh`` and ``actions`` commands, through :func:`sotseq.cli.main` in-process.

Real clips are read from ``$SOTSEQ_MOCAP`` or ``../shared/data/mocap`` beside the checkout
(never copied; skipped when absent). Bad input must give exit code 2 and one
``sotseq: error:`` line on stderr, never a traceback or a hang.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import MOCAP

from sotseq.cli import main
from sotseq.io.motion_files import read_motion

REACH_CLIP = MOCAP / "dataset-2_raise-up-right-hand_normal_001.bvh"
RIGHT_PUNCHES = MOCAP / "dataset-1_punch_normal_002.bvh"
PNG = b"\x89PNG\r\n\x1a\n"


def clip(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"{path} is absent")
    return path


class Hung(BaseException):
    """Not an OSError (which main reports as an error line): nothing may swallow it."""


@contextlib.contextmanager
def deadline(seconds: int) -> Iterator[None]:
    """Turn a hang (bvhio loops forever on short files) into a test failure."""

    def expired(signum, frame):
        raise Hung(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    """``import-bvh <reach clip> -o out.npz --report r.json``, run once: (code, stdout, dir)."""
    directory = tmp_path_factory.mktemp("import")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(
            [
                "import-bvh",
                str(clip(REACH_CLIP)),
                "-o",
                str(directory / "out.npz"),
                "--report",
                str(directory / "r.json"),
            ]
        )
    assert code == 0, err.getvalue()
    return out.getvalue(), directory


def test_import_bvh_writes_the_motion_and_the_report(imported):
    stdout, directory = imported
    match = re.search(r"retargeting error: mean (\d+\.\d) cm, max (\d+\.\d) cm", stdout)
    assert match, stdout
    motion = read_motion(directory / "out.npz")
    assert motion.robot == "human" and motion.n_frames == 59
    assert motion.dt == pytest.approx(1 / 30, rel=1e-4)
    report = json.loads((directory / "r.json").read_text())
    error = report["mean_error_m"]
    assert math.isfinite(error) and 0 < error < 0.06
    assert float(match.group(1)) == pytest.approx(error * 100, abs=0.051)  # the line says it
    assert report["frames"] == 59 and report["skeleton_map"] == "bandai-namco"
    assert report["max_error_m"] >= error


def test_actions_on_the_imported_motion(imported, capsys):
    _, directory = imported
    timeline, fits, output = directory / "t.png", directory / "f.png", directory / "a.json"
    code = main(
        [
            "actions",
            str(directory / "out.npz"),
            "--plot",
            str(timeline),
            "--fit-plot",
            str(fits),
            "-o",
            str(output),
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "1 × reach (right_hand)" in captured.out
    assert "walking: none" in captured.out
    assert timeline.read_bytes()[:8] == PNG and timeline.stat().st_size > 1000
    reach_figures = sorted(directory.glob("f.*.right_hand.reach.png"))
    assert reach_figures and all(p.read_bytes()[:8] == PNG for p in reach_figures)
    document = json.loads(output.read_text())
    assert document["schema"] == "sotseq/actions/v1"
    assert document["counts"]["reach"] == {"right_hand": 1}


def test_actions_cartesian_on_the_right_punches(capsys):
    code = main(["actions", str(clip(RIGHT_PUNCHES)), "--cartesian"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "5 × punch (right_hand)" in captured.out
    assert "punch (left_hand)" not in captured.out


def _bad_inputs(directory: Path, reach: Path) -> dict[str, tuple[list[str], list[str]]]:
    """case → (arguments after the command, fragments the error line must hold)."""
    text = reach.read_text()
    (directory / "garbage.bvh").write_text("this is not\nmotion capture {\n")
    (directory / "truncated.bvh").write_text("\n".join(text.splitlines()[:-10]) + "\n")
    (directory / "still.bvh").write_text(
        re.sub(r"Frame Time:\s*\S+", "Frame Time: 0", text, count=1)
    )
    (directory / "absent-joints.json").write_text(
        json.dumps(
            {
                "schema": "sotseq/skeleton-map/v1",
                "joints": {"LeftPaw": "left_wrist_Z", "RightPaw": "right_wrist_Z", "Hips": "x"},
            }
        )
    )
    (directory / "not-json.json").write_text("joints: Hips -> pelvis\n")
    return {
        "garbage": (["garbage.bvh"], ["garbage.bvh"]),
        "truncated": (["truncated.bvh"], ["59 frames"]),
        "frame time 0": (["still.bvh"], ["frame time 0"]),
        "map joints absent": (
            [str(reach), "--skeleton-map", "absent-joints.json"],
            ["LeftPaw", "RightPaw"],
        ),
        "map not JSON": (
            [str(reach), "--skeleton-map", "not-json.json"],
            ["skeleton map", "not-json.json"],
        ),
        "units furlong": ([str(reach), "--units", "furlong"], ["furlong"]),
        "up x": ([str(reach), "--up", "x"], ["'x'"]),
        "missing file": (["absent.bvh"], ["absent.bvh", "does not exist"]),
    }


CASES = [
    "garbage",
    "truncated",
    "frame time 0",
    "map joints absent",
    "map not JSON",
    "units furlong",
    "up x",
    "missing file",
]


def _assert_one_line_error(code: int, captured, fragments: list[str]) -> None:
    assert code == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("sotseq: error:"), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert "Traceback" not in captured.err + captured.out


@pytest.mark.parametrize("command", ["import-bvh", "actions"])
@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_error_line(tmp_path, monkeypatch, capsys, command, case):
    arguments, fragments = _bad_inputs(tmp_path, clip(REACH_CLIP))[case]
    monkeypatch.chdir(tmp_path)
    output = ["-o", "out.npz"] if command == "import-bvh" else []
    with deadline(60):
        code = main([command, *arguments, *output])
    _assert_one_line_error(code, capsys.readouterr(), fragments)
    assert not (tmp_path / "out.npz").exists()


def test_cartesian_on_a_motion_file_is_refused(imported, capsys):
    _, directory = imported
    code = main(["actions", str(directory / "out.npz"), "--cartesian"])
    _assert_one_line_error(code, capsys.readouterr(), ["--cartesian"])


def test_missing_motion_file_is_refused(tmp_path, capsys):
    code = main(["actions", str(tmp_path / "absent.npz")])
    _assert_one_line_error(code, capsys.readouterr(), ["absent.npz", "does not exist"])


def test_unknown_channel_name_is_refused(tmp_path, capsys):
    text = clip(REACH_CLIP).read_text().replace("Zrotation", "Wrotation")
    bad = tmp_path / "unknown-channel.bvh"
    bad.write_text(text)
    code = main(["import-bvh", str(bad), "-o", str(tmp_path / "out.npz")])
    _assert_one_line_error(code, capsys.readouterr(), ["Wrotation"])
