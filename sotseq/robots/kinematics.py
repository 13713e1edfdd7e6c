"""The kinematics sweep: every candidate's feature and Jacobian at every frame, computed once.

One pinocchio pass per frame (:class:`~sotseq.tasks.KinematicArrays`: joint Jacobians once,
the placements and Jacobians of the frames the candidates name, the CoM and its Jacobian)
feeds every candidate; each candidate's features and Jacobians are derived from those arrays
in numpy over the whole time axis, so later stages work on ``(T, m, nv)`` arrays instead of
calling pinocchio again. This sweep is the floor no identifier avoids, and the reference the
benchmarks divide by.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sotseq.motion import Motion
from sotseq.robots.model import RobotModel
from sotseq.tasks import KinematicArrays, Task

CHUNK_FRAMES = 1024  # frames swept at once (the derived arrays stay in cache)


@dataclass(frozen=True)
class KinematicsSweep:
    """Features and Jacobians of candidate tasks over a motion.

    Attributes:
        names: candidate names, in library order.
        features: name → ``(T, feature_dim)`` s(q(t)).
        jacobians: name → ``(T, feature_dim, nv)`` ∂s/∂q at q(t) (empty if not computed).
        times: ``(T,)`` [s].
        extras: name → {key → ``(T, ...)``}, what :meth:`Task.extras` adds (gaze: the frame).
        joint_positions: joint index → ``(T, 3)`` world position of the joints asked for
            (``joints``: the shoulders :mod:`sotseq.human.actions` measures arms from).
        first: the motion frame of row 0 (a sweep of part of a motion keeps its clock:
            ``times[k] = (first + k) dt``).
    """

    names: tuple[str, ...]
    features: dict[str, np.ndarray]
    jacobians: dict[str, np.ndarray]
    times: np.ndarray
    extras: dict[str, dict[str, np.ndarray]]
    joint_positions: dict[int, np.ndarray] = field(default_factory=dict)
    first: int = 0

    def rows(self, frames: slice) -> slice:
        """The rows of the motion frames ``frames`` (a slice with a start)."""
        start = (frames.start or 0) - self.first
        stop = None if frames.stop is None else frames.stop - self.first
        return slice(start, stop, frames.step)


def sweep_kinematics(
    robot: RobotModel,
    motion: Motion,
    tasks: Iterable[Task],
    jacobians: bool = True,
    q: np.ndarray | None = None,
    joints: Sequence[int] = (),
    first: int = 0,
) -> KinematicsSweep:
    """Evaluate ``tasks`` at every frame of ``motion``: one kinematics pass per frame
    (:class:`~sotseq.tasks.KinematicArrays`: the frames every task names, the CoM if one reads
    it), then each task's features, Jacobians and extras from those arrays over the time axis.

    The motion is swept in chunks of :data:`CHUNK_FRAMES` frames written into the whole
    motion's arrays, so the derived arrays stay in cache whatever its length (in one piece,
    deriving the frame Jacobians of 16 k frames took 10× longer per frame than of 1 k).

    ``q`` ``(T, nq)`` replaces the motion's configurations (e.g. the smoothed ones, or those
    of frames ``first``… of the motion); ``joints``: joint indices whose world positions the
    same pass records. Without
    ``jacobians`` the sweep holds features only (no Jacobians, no extras).
    """
    tasks = list(tasks)
    configurations = motion.q if q is None else q
    n_frames = len(configurations)
    frames = [f for t in tasks for f in t.frames]
    com = any(t.reads_com for t in tasks)
    out = _SweepArrays(n_frames, whole=n_frames <= CHUNK_FRAMES)
    for start in range(0, max(n_frames, 1), CHUNK_FRAMES):
        chunk = slice(start, min(start + CHUNK_FRAMES, n_frames))
        arrays = KinematicArrays(robot, configurations[chunk], frames, com, jacobians, joints)
        for task in tasks:
            out.write(("feature", task.name), chunk, task.features_over(arrays))
            if jacobians:
                out.write(("jacobian", task.name), chunk, task.feature_jacobians_over(arrays))
                for extra, value in task.extras_over(arrays).items():
                    out.write(("extra", task.name, extra), chunk, value)
        for joint, positions in arrays.joint_positions.items():
            out.write(("joint", joint), chunk, positions)
    extras: dict[str, dict[str, np.ndarray]] = {}
    for key, value in out.arrays.items():
        if key[0] == "extra":
            extras.setdefault(key[1], {})[key[2]] = value
    return KinematicsSweep(
        names=tuple(t.name for t in tasks),
        features={t.name: out.arrays[("feature", t.name)] for t in tasks},
        jacobians={t.name: out.arrays[("jacobian", t.name)] for t in tasks} if jacobians else {},
        times=(first + np.arange(n_frames)) * motion.dt,
        extras=extras,
        joint_positions={j: out.arrays[("joint", j)] for j in dict.fromkeys(joints)},
        first=first,
    )


class _SweepArrays:
    """The whole motion's arrays, filled chunk by chunk (``whole``: the motion is one chunk,
    whose arrays are kept as they are, not copied). A chunk result that is a broadcast view
    (a constant Jacobian) stays one, over the whole motion."""

    def __init__(self, n_frames: int, whole: bool) -> None:
        self.n_frames = n_frames
        self.whole = whole
        self.arrays: dict[tuple[Any, ...], np.ndarray] = {}

    def write(self, key: tuple[Any, ...], chunk: slice, value: np.ndarray) -> None:
        if self.whole:
            self.arrays[key] = value
            return
        if key not in self.arrays:
            if value.ndim and value.strides[0] == 0 and len(value):  # constant over time
                self.arrays[key] = np.broadcast_to(value[0], (self.n_frames, *value.shape[1:]))
                return
            self.arrays[key] = np.empty((self.n_frames, *value.shape[1:]), dtype=value.dtype)
        target = self.arrays[key]
        if target.strides[0] != 0:
            target[chunk] = value
