"""Stick figures of motions side by side: ``sotseq.reports.animation`` and ``sotseq view --gif``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence
from view_motions import g1_wave, still_talos, write_pair

from sotseq.cli import main
from sotseq.errors import MotionError, ViewError
from sotseq.motion import Motion
from sotseq.reports import animation
from sotseq.reports.animation import animate, frame_indices, frame_times, stick_figure
from sotseq.robots.model import load_robot

TITLE_ROWS = 40  # [px] the titles and the clock, above the panels


def gif_frames(path: Path) -> list[np.ndarray]:
    """The frames of a GIF as ``(H, W, 3)`` RGB arrays."""
    with Image.open(path) as image:
        return [np.asarray(f.convert("RGB"), dtype=int) for f in ImageSequence.Iterator(image)]


def figure_masks(frame: np.ndarray, panels: int = 2) -> list[np.ndarray]:
    """Per panel, the pixels of the stick figure: coloured ones (bones, hands), not the grey
    axes, ground and text."""
    coloured = (frame.max(axis=-1) - frame.min(axis=-1)) > 60
    width = frame.shape[1] // panels
    return [coloured[TITLE_ROWS:, k * width : (k + 1) * width] for k in range(panels)]


def overlap(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two masks."""
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_stick_figure_is_rigid_rooted_and_stands_on_the_ground(reach_motion) -> None:
    robot = load_robot("talos")
    q = reach_motion.q[::50]
    figure = stick_figure(robot, q)
    assert figure.points.shape == (len(q), robot.model.njoints - 1 + 4, 3)
    assert len(figure.hands) == 2 and len(figure.feet) == 2
    # a segment per joint but the root, and one per hand and foot frame
    assert figure.segments.shape == (robot.model.njoints - 2 + 4, 2)
    ends = figure.points[:, figure.segments]  # (F, s, 2, 3)
    lengths = np.linalg.norm(ends[:, :, 1] - ends[:, :, 0], axis=-1)
    assert np.ptp(lengths, axis=0).max() < 1e-9  # rigid links: lengths never change
    np.testing.assert_allclose(figure.points[:, 0], q[:, :3], atol=1e-12)  # the root joint
    # reach-task holds the soles on the ground (z = 0) while the hands move
    np.testing.assert_allclose(figure.points[:, list(figure.feet), 2], 0.0, atol=1e-4)
    hands = figure.points[:, list(figure.hands)]
    assert np.linalg.norm(hands[-1] - hands[0], axis=-1).min() > 0.05


def test_frame_times_subsample_long_motions_and_the_shorter_holds(reach_motion) -> None:
    wave = g1_wave()
    short = Motion(wave.robot, wave.q[:75], wave.dt, wave.joint_names)  # 1.48 s
    times = frame_times([reach_motion, short], fps=20, max_frames=200)
    np.testing.assert_allclose(times, np.arange(61) / 20)  # 3 s at 20 frames/s
    capped = frame_times([reach_motion, short], fps=20, max_frames=10)
    np.testing.assert_allclose(capped, np.linspace(0.0, 3.0, 10))
    indices = frame_indices(short, times)
    during = times <= short.duration
    assert (np.abs(indices[during] * short.dt - times[during]) <= short.dt / 2 + 1e-12).all()
    assert (indices[~during] == 74).all() and indices.max() == 74  # then it holds its last
    np.testing.assert_array_equal(frame_indices(reach_motion, times), np.arange(61) * 10)


def test_gif_has_the_frames_and_size_asked(tmp_path, reach_motion) -> None:
    path = animate([reach_motion, g1_wave()], tmp_path / "pair.gif", fps=10, max_frames=6)
    frames = gif_frames(path)
    width, height = animation.PANEL_SIZE
    assert len(frames) == 6  # 3 s at 10 frames/s is 31 frames: capped, evenly spaced
    assert frames[0].shape == (round(height * animation.DPI), round(2 * width * animation.DPI), 3)
    assert path.stat().st_size < 1_000_000
    short = animate([reach_motion], tmp_path / "one.gif", fps=2, max_frames=200)
    assert len(gif_frames(short)) == 7  # 0, 0.5, …, 3 s
    assert gif_frames(short)[0].shape[1] == round(width * animation.DPI)


def test_panels_differ_as_their_motions_do(tmp_path, reach_motion) -> None:
    same = gif_frames(animate([reach_motion, reach_motion], tmp_path / "s.gif", max_frames=3))
    pair = gif_frames(animate([reach_motion, g1_wave()], tmp_path / "p.gif", max_frames=3))
    for frame in same:
        left, right = figure_masks(frame)
        assert left.sum() > 500 and overlap(left, right) > 0.7  # one figure, two colours
    for frame in pair:
        left, right = figure_masks(frame)
        assert left.sum() > 500 and right.sum() > 300 and overlap(left, right) < 0.3


def test_a_panel_moves_with_its_motion_only(tmp_path, reach_motion) -> None:
    frames = gif_frames(animate([reach_motion, still_talos()], tmp_path / "m.gif", max_frames=4))
    first, last = figure_masks(frames[0]), figure_masks(frames[-1])
    assert overlap(first[0], last[0]) < 0.8  # the reaching arms moved
    assert overlap(first[1], last[1]) > 0.95  # the still robot did not (it held its last frame)


def test_bad_inputs_are_errors(tmp_path, reach_motion) -> None:
    with pytest.raises(ViewError, match=r"expected one of \.gif, \.mp4"):
        animate([reach_motion], tmp_path / "a.png")
    with pytest.raises(MotionError, match="no motion"):
        animate([], tmp_path / "a.gif")
    empty = Motion("talos", np.empty((0, 39)), 0.01, reach_motion.joint_names)
    with pytest.raises(MotionError, match="empty"):
        animate([reach_motion, empty], tmp_path / "a.gif")
    with pytest.raises(MotionError, match="titles"):
        animate([reach_motion], tmp_path / "a.gif", titles=["a", "b"])
    assert not (tmp_path / "a.gif").exists()


def test_mp4_without_ffmpeg_is_a_clear_error(tmp_path, reach_motion, monkeypatch) -> None:
    monkeypatch.setattr(animation, "ffmpeg_available", lambda: False)
    with pytest.raises(ViewError, match="needs the ffmpeg program"):
        animate([reach_motion], tmp_path / "a.mp4")


@pytest.mark.skipif(not animation.ffmpeg_available(), reason="no ffmpeg program on PATH")
def test_mp4_with_ffmpeg(tmp_path, reach_motion) -> None:
    path = animate([reach_motion, g1_wave()], tmp_path / "pair.mp4", max_frames=5)
    assert path.read_bytes()[4:8] == b"ftyp"  # an MP4 (ISO base media) file


def test_cli_writes_the_gif(tmp_path, reach_motion, capsys) -> None:
    teacher, imitator = write_pair(reach_motion, tmp_path)
    out = tmp_path / "view.gif"
    code = main(["view", str(teacher), str(imitator), "--gif", str(out), "--max-frames", "4"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "teacher:" in captured.out and "(talos, 601 frames, 3.00 s)" in captured.out
    assert "imitator:" in captured.out and "(g1, 151 frames, 3.00 s)" in captured.out
    assert f"wrote {out}" in captured.out
    assert len(gif_frames(out)) == 4


def _write_npz(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "absent.npz", "absent.npz does not exist"),
        (
            lambda d: _write_npz(d / "nao.npz", q=np.zeros((3, 39)), dt=0.01, robot="nao"),
            "unknown robot 'nao'",
        ),
        (
            lambda d: _write_npz(d / "empty.npz", q=np.zeros((0, 39)), dt=0.01, robot="talos"),
            "the motion is empty",
        ),
    ],
    ids=["missing-file", "unknown-robot", "empty-motion"],
)
def test_cli_bad_motions_are_one_line_and_exit_2(tmp_path, capsys, make, message) -> None:
    code = main(["view", str(make(tmp_path)), "--gif", str(tmp_path / "out.gif")])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.err.startswith("sotseq: error: ") and message in captured.err
    assert captured.err.count("\n") == 1
    assert not (tmp_path / "out.gif").exists()


@pytest.mark.parametrize(
    ("argument", "message"),
    [("out.png", "unsupported animation file 'out.png'"), ("out.mp4", "ffmpeg")],
)
def test_cli_bad_animation_files_fail_before_any_work(
    tmp_path, capsys, monkeypatch, argument, message
) -> None:
    monkeypatch.setattr(animation, "ffmpeg_available", lambda: False)
    code = main(["view", str(tmp_path / "absent.npz"), "--gif", str(tmp_path / argument)])
    captured = capsys.readouterr()
    assert code == 2 and message in captured.err and "absent" not in captured.err
