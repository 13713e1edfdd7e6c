"""Side-by-side stick figures of motions (teacher | imitator), written as a GIF or an MP4.

Each panel draws one motion: a segment from every joint's world placement to its parent's
(pinocchio ``forwardKinematics``, ``data.oMi``), and from the hand and foot frames to their
joints; hands and feet are marked, the ground is the plane under the feet on the first frame
(z = 0 is G1's pelvis, not its floor). The panels share one clock
from 0 to the longest duration: a shorter motion holds its last frame. They share one scale
too (each centred on its own motion, fixed over time), so robots of different sizes look it.

A long motion is subsampled: at most ``max_frames`` frames are drawn, evenly spaced in time,
and played at ``fps``; the title gives each frame's time and, when subsampled, the speed-up.
GIFs are written with matplotlib's ``PillowWriter`` (Agg backend); MP4s with ``FFMpegWriter``,
which needs the ``ffmpeg`` program.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin
from matplotlib import animation
from mpl_toolkits.mplot3d.art3d import Line3D, Line3DCollection
from mpl_toolkits.mplot3d.axes3d import Axes3D

from sotseq.errors import CandidateLibraryError, MotionError, ViewError
from sotseq.motion import Motion
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import RobotModel, load_robot

logger = logging.getLogger(__name__)

ANIMATION_SUFFIXES = (".gif", ".mp4")
DEFAULT_FPS = 20  # [frames/s] of the file
MAX_FRAMES = 200  # frames drawn at most, whatever the motions' length
HANDS = ("left_hand", "right_hand")  # candidate names whose frames are marked as hands
FEET = ("left_foot", "right_foot")
PANEL_SIZE = (4.0, 4.4)  # [in] width, height of one panel
DPI = 80
PANEL_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")
PANEL_BOX = (0.02, 0.03, 0.98, 0.86)  # left, bottom, right, top of the axes in a panel's share
MARGIN = 0.1  # [m] added around the bodies' extent


@dataclass(frozen=True)
class StickFigure:
    """A motion's bodies on the frames drawn.

    Attributes:
        points: ``(F, n, 3)`` [m] world positions: the joint origins (root first), then the
            hand frames, then the foot frames.
        segments: ``(s, 2)`` indices into ``points[:, i]``: a joint's parent and the joint, a
            hand or foot frame's joint and the frame.
        hands: indices of the hand points.
        feet: indices of the foot points.
    """

    points: np.ndarray
    segments: np.ndarray
    hands: tuple[int, ...]
    feet: tuple[int, ...]

    def lines(self, frame: int) -> np.ndarray:
        """``(s, 2, 3)`` [m]: the segments' end points on ``frame``."""
        return self.points[frame][self.segments]


def check_animation_path(path: str | os.PathLike[str]) -> Path:
    """``path`` if it names a file :func:`animate` writes (.gif, or .mp4 with ffmpeg).

    Raises:
        ViewError: another suffix, or an MP4 without the ``ffmpeg`` program.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise ViewError(
            f"unsupported animation file {target.name!r}: expected one of "
            f"{', '.join(ANIMATION_SUFFIXES)}"
        )
    if suffix == ".mp4" and not ffmpeg_available():
        raise ViewError(
            f"writing {target.name!r} needs the ffmpeg program on PATH (e.g. apt-get install "
            "ffmpeg); write a .gif instead"
        )
    return target


def ffmpeg_available() -> bool:
    """Whether matplotlib finds ``ffmpeg`` (``rcParams['animation.ffmpeg_path']``)."""
    return bool(animation.writers.is_available("ffmpeg"))


def frame_times(motions: Sequence[Motion], fps: float, max_frames: int) -> np.ndarray:
    """``(F,)`` [s] the times drawn: every ``1/fps`` from 0 to the longest duration, or
    ``max_frames`` evenly spaced times over it when that would be more."""
    duration = max(m.duration for m in motions)
    count = int(np.floor(duration * fps + 1e-9)) + 1
    if count <= max_frames:
        return np.arange(count) / fps
    return np.linspace(0.0, duration, max_frames)


def frame_indices(motion: Motion, times: np.ndarray) -> np.ndarray:
    """``(F,)`` the frame of ``motion`` nearest each time [s]; its last frame past its end."""
    return np.minimum(np.rint(times / motion.dt).astype(int), motion.n_frames - 1)


def _marked_frames(robot: RobotModel, names: Sequence[str]) -> list[int]:
    """Pinocchio frame ids of the candidates ``names`` of the robot's library (none if the
    robot has no library, e.g. a user URDF)."""
    try:
        library = load_candidates(robot)
    except CandidateLibraryError:
        return []
    frames = []
    for name in names:
        frame = getattr(library[name], "frame", None) if name in library else None
        if isinstance(frame, str) and robot.model.existFrame(frame):
            frames.append(robot.frame_id(frame))
    return frames


def stick_figure(robot: RobotModel, q: np.ndarray) -> StickFigure:
    """The stick figure of ``robot`` on the configurations ``q: (F, nq)``.

    Joint 0 (the universe) is not drawn, nor the segment from it to the root.
    """
    model = robot.model
    data = model.createData()
    joints = list(range(1, model.njoints))
    hands = _marked_frames(robot, HANDS)
    feet = _marked_frames(robot, FEET)
    frames = hands + feet
    points = np.empty((q.shape[0], len(joints) + len(frames), 3))
    for t, configuration in enumerate(q):
        pin.forwardKinematics(model, data, configuration)
        for k, joint in enumerate(joints):
            points[t, k] = data.oMi[joint].translation
        for k, frame in enumerate(frames, start=len(joints)):
            points[t, k] = pin.updateFramePlacement(model, data, frame).translation
    segments = [(model.parents[j] - 1, j - 1) for j in joints if model.parents[j] > 0]
    segments += [
        (model.frames[f].parentJoint - 1, len(joints) + k)
        for k, f in enumerate(frames)
        if model.frames[f].parentJoint > 0
    ]
    first_hand, first_foot = len(joints), len(joints) + len(hands)
    return StickFigure(
        points=points,
        segments=np.array(segments, dtype=int).reshape(-1, 2),
        hands=tuple(range(first_hand, first_foot)),
        feet=tuple(range(first_foot, first_foot + len(feet))),
    )


def _default_titles(count: int) -> list[str]:
    if count == 2:
        return ["teacher", "imitator"]
    return ["motion"] if count == 1 else [f"motion {i + 1}" for i in range(count)]


def _half_range(figures: Sequence[StickFigure]) -> float:
    """[m] half the side of the cube every panel shows: the largest extent of any body."""
    extents = [np.ptp(f.points.reshape(-1, 3), axis=0).max() for f in figures]
    return 0.5 * max(extents) + MARGIN


class _Panel:
    """One motion's 3-D axes and the artists updated on every frame."""

    def __init__(
        self, ax: Axes3D, figure: StickFigure, half: float, colour: str, title: str
    ) -> None:
        self.figure = figure
        everything = figure.points.reshape(-1, 3)
        centre = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
        # the ground under the feet on the first frame (a robot's world z = 0 may be its pelvis)
        feet = figure.points[0, list(figure.feet)].reshape(-1, 3)
        floor = float(feet[:, 2].min()) if len(feet) else min(0.0, float(everything[:, 2].min()))
        bottom = min(floor, float(everything[:, 2].min())) - MARGIN
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(bottom, bottom + 2 * half)
        ax.set_box_aspect((1.0, 1.0, 1.0))
        ax.view_init(elev=15.0, azim=35.0)  # from the front left: robots face +x
        ax.tick_params(labelsize=6)  # [m]
        ax.set_title(title, fontsize=9)
        ground_x, ground_y = np.meshgrid(
            np.linspace(centre[0] - half, centre[0] + half, 2),
            np.linspace(centre[1] - half, centre[1] + half, 2),
        )
        ground_z = np.full_like(ground_x, floor)
        ax.plot_surface(ground_x, ground_y, ground_z, color="0.6", alpha=0.25)
        self.bones = Line3DCollection(figure.lines(0), colors=colour, linewidths=2.0)
        ax.add_collection3d(self.bones)
        self.hands = cast(Line3D, ax.plot([], [], [], "o", color="tab:red", markersize=6)[0])
        self.feet = cast(Line3D, ax.plot([], [], [], "s", color="0.15", markersize=5)[0])
        self.update(0)

    def update(self, frame: int) -> None:
        self.bones.set_segments(self.figure.lines(frame))
        for line, indices in ((self.hands, self.figure.hands), (self.feet, self.figure.feet)):
            marked = self.figure.points[frame, list(indices)].reshape(-1, 3)
            line.set_data_3d(marked[:, 0], marked[:, 1], marked[:, 2])


def animate(
    motions: Sequence[Motion],
    path: str | os.PathLike[str],
    *,
    fps: int = DEFAULT_FPS,
    titles: Sequence[str] | None = None,
    max_frames: int = MAX_FRAMES,
) -> Path:
    """Write the motions side by side as stick figures, one panel each, to a GIF or an MP4.

    Args:
        motions: the motions, left to right (teacher, imitator); robots and lengths may differ.
        path: a ``.gif``, or an ``.mp4`` (needs ffmpeg).
        fps: [frames/s] of the file.
        titles: one per motion (default: ``teacher``, ``imitator`` for two); the robot's name
            is added.
        max_frames: frames drawn at most; a longer motion is subsampled evenly in time.

    Returns:
        the file written: ``F = min(⌊duration·fps⌋ + 1, max_frames)`` frames of
        ``(len(motions)·320) × 352`` pixels.

    Raises:
        ViewError: an unsupported file, an MP4 without ffmpeg.
        MotionError: no motion, a motion without frames, titles that do not match, bad
            ``fps`` or ``max_frames``.
    """
    target = check_animation_path(path)
    if not motions:
        raise MotionError("no motion to animate")
    names = list(titles) if titles is not None else _default_titles(len(motions))
    if len(names) != len(motions):
        raise MotionError(f"{len(motions)} motions but {len(names)} titles")
    for name, motion in zip(names, motions, strict=True):
        if motion.n_frames == 0:
            raise MotionError(f"motion {name!r} is empty: no frames to draw")
    if fps < 1:
        raise MotionError(f"fps must be at least 1 frame per second, got {fps}")
    if max_frames < 1:
        raise MotionError(f"max_frames must be at least 1, got {max_frames}")

    times = frame_times(motions, fps, max_frames)
    figures = [stick_figure(load_robot(m.robot), m.q[frame_indices(m, times)]) for m in motions]
    half = _half_range(figures)
    speed = (times[1] - times[0]) * fps if len(times) > 1 else 1.0
    width, height = PANEL_SIZE
    fig = plt.figure(figsize=(width * len(motions), height), dpi=DPI)
    panels = []
    for k, (name, motion, figure) in enumerate(zip(names, motions, figures, strict=True)):
        left, bottom, right, top = PANEL_BOX  # the same place in every panel's share
        box = ((k + left) / len(motions), bottom, (right - left) / len(motions), top - bottom)
        ax = cast(Axes3D, fig.add_axes(box, projection="3d"))
        colour = PANEL_COLOURS[k % len(PANEL_COLOURS)]
        panels.append(_Panel(ax, figure, half, colour, f"{name} ({motion.robot})"))
    clock = fig.suptitle("", fontsize=10)
    writer: animation.AbstractMovieWriter = (
        animation.PillowWriter(fps=fps)
        if target.suffix.lower() == ".gif"
        else animation.FFMpegWriter(fps=fps)
    )
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        with writer.saving(fig, str(target), DPI):
            for frame, time in enumerate(times):
                for panel in panels:
                    panel.update(frame)
                pace = f"  (×{speed:.2g})" if speed > 1.0 + 1e-9 else ""
                clock.set_text(f"t = {time:6.2f} s{pace}")
                writer.grab_frame()
    finally:
        plt.close(fig)
    logger.info("wrote %s: %d frames at %g fps", target, len(times), fps)
    return target
