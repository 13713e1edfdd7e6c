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

import numpy as np

from sotseq.motion import Motion
from sotseq.robots.model import RobotModel
from sotseq.tasks import KinematicArrays, Task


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
    """

    names: tuple[str, ...]
    features: dict[str, np.ndarray]
    jacobians: dict[str, np.ndarray]
    times: np.ndarray
    extras: dict[str, dict[str, np.ndarray]]
    joint_positions: dict[int, np.ndarray] = field(default_factory=dict)


def sweep_kinematics(
    robot: RobotModel,
    motion: Motion,
    tasks: Iterable[Task],
    jacobians: bool = True,
    q: np.ndarray | None = None,
    joints: Sequence[int] = (),
) -> KinematicsSweep:
    """Evaluate ``tasks`` at every frame of ``motion``: one kinematics pass per frame
    (:class:`~sotseq.tasks.KinematicArrays`: the frames every task names, the CoM if one reads
    it), then each task's features, Jacobians and extras from those arrays over the time axis.

    ``q`` ``(T, nq)`` replaces the motion's configurations (e.g. the smoothed ones);
    ``joints``: joint indices whose world positions the same pass records. Without
    ``jacobians`` the sweep holds features only (no Jacobians, no extras).
    """
    tasks = list(tasks)
    arrays = KinematicArrays(
        robot,
        motion.q if q is None else q,
        frames=[f for t in tasks for f in t.frames],
        com=any(t.reads_com for t in tasks),
        jacobians=jacobians,
        joints=joints,
    )
    extras = {t.name: t.extras_over(arrays) for t in tasks} if jacobians else {}
    return KinematicsSweep(
        names=tuple(t.name for t in tasks),
        features={t.name: t.features_over(arrays) for t in tasks},
        jacobians={t.name: t.feature_jacobians_over(arrays) for t in tasks} if jacobians else {},
        times=np.arange(arrays.n_frames) * motion.dt,
        extras={name: value for name, value in extras.items() if value},
        joint_positions=arrays.joint_positions,
    )
