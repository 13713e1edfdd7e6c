"""The kinematics sweep: every candidate's feature and Jacobian at every frame, computed once.

One pinocchio pass per frame (:class:`~sotseq.tasks.KinematicState`) feeds every candidate;
the results are stacked over time so later stages work on ``(T, m, nv)`` arrays instead of
calling pinocchio again. This sweep is the floor no identifier avoids, and the reference the
benchmarks divide by.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from sotseq.motion import Motion
from sotseq.robots.model import RobotModel
from sotseq.tasks import KinematicState, Task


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
    """Evaluate ``tasks`` at every frame of ``motion`` (one kinematics pass per frame).

    ``q`` ``(T, nq)`` replaces the motion's configurations (e.g. the smoothed ones);
    ``joints``: joint indices whose world positions the same pass records.
    """
    tasks = list(tasks)
    configurations = motion.q if q is None else q
    n_frames = configurations.shape[0]
    features = {t.name: np.empty((n_frames, t.feature_dim)) for t in tasks}
    stacked = (
        {t.name: np.empty((n_frames, t.feature_dim, robot.nv)) for t in tasks} if jacobians else {}
    )
    state = KinematicState(robot).update(configurations[0])
    extras = {
        t.name: {key: np.empty((n_frames, *np.shape(v))) for key, v in t.extras(state).items()}
        for t in tasks
    }
    extras = {name: value for name, value in extras.items() if value}
    positions = {j: np.empty((n_frames, 3)) for j in joints}
    for k, configuration in enumerate(configurations):
        state.update(configuration)
        for j, trajectory in positions.items():
            trajectory[k] = state.data.oMi[j].translation
        for task in tasks:
            features[task.name][k] = task.feature(state)
            if jacobians:
                stacked[task.name][k] = task.feature_jacobian(state)
            if task.name in extras:
                for key, value in task.extras(state).items():
                    extras[task.name][key][k] = value
    return KinematicsSweep(
        names=tuple(t.name for t in tasks),
        features=features,
        jacobians=stacked,
        times=np.arange(n_frames) * motion.dt,
        extras=extras,
        joint_positions=positions,
    )
