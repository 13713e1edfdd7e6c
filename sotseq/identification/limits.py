"""Joints held at a limit: constraints of the controller, not motion of its tasks.

A controller that meets a joint's position limit stops the joint there (this project's stacks
lock it a margin short of the limit, a QP's box holds it on it), and one that meets a velocity
limit moves the joint at that limit. On those frames the joint's velocity is the limit's, not
the tasks': the tasks are solved by the other joints, so the motion is no longer in the span
of the tasks' Jacobians, and the part the locked joint would have taken shows as motion no
task explains (Romeo imitating a boxing motion with its elbow at its limit: 24 % of it).
Identification therefore holds such a joint as a constraint on the frames it sits at a limit
(:func:`joints_at_limits`), as it holds a contact.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d

from sotseq.robots.model import RobotModel

# [rad] a joint this close to a position limit sits at it: this project's controllers stop a
# joint 1e-3 rad short of its limit (``LIMIT_MARGIN``), and one step may leave it a little more
LIMIT_TOLERANCE = 2e-3
VELOCITY_LIMIT_SHARE = 0.999  # a joint this close to its velocity limit moves at it


def joints_at_limits(
    robot: RobotModel, q: np.ndarray, qdot: np.ndarray | None = None
) -> np.ndarray:
    """``(T, nv)`` bool: the velocity coordinates of one-dimensional joints that sit at a
    position limit or (given velocities ``qdot`` ``(T, nv)``) move at their velocity limit, at
    configurations ``q`` ``(T, nq)``. The root and unbounded joints never do."""
    model = robot.model
    at = np.zeros((len(q), robot.nv), dtype=bool)
    for joint in model.joints[1:]:
        if joint.nq != 1 or joint.nv != 1 or joint.idx_v < robot.root_nv:
            continue
        iq, iv = joint.idx_q, joint.idx_v
        lower, upper = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        at[:, iv] = (q[:, iq] <= lower + LIMIT_TOLERANCE) | (q[:, iq] >= upper - LIMIT_TOLERANCE)
        limit = model.velocityLimit[iv]
        if qdot is not None and np.isfinite(limit) and limit > 0:
            at[:, iv] |= np.abs(qdot[:, iv]) >= VELOCITY_LIMIT_SHARE * limit
    return at


def widened(at: np.ndarray, half: int) -> np.ndarray:
    """``at`` ``(T, ...)`` bool with every frame that is True spread ``half`` frames either
    side along time: the smoothed velocity blends a joint's stop over half a filter window."""
    if half <= 0 or not at.any():
        return at
    return maximum_filter1d(at.astype(np.uint8), 2 * half + 1, axis=0).astype(bool)


def position_limit_onsets(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The frames at which some joint comes to rest at a position limit ``(k,)``, sorted.

    The controller stops the joint there and its tasks are solved by the others: the joint
    speed changes with no change of stack. (Moving at a velocity limit and leaving a position
    limit are not counted: both start with the new targets of a new stack.)"""
    at = joints_at_limits(robot, q)
    return np.flatnonzero((at[1:] & ~at[:-1]).any(axis=1)) + 1


def limit_rows(at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The constraint rows of the joints :func:`joints_at_limits` found: their velocity
    indices ``(k,)`` (those at a limit on some frame) and ``(T, k, nv)`` rows, the joint's unit
    row on the frames it sits at a limit and zero on the others (a zero row constrains
    nothing)."""
    indices = np.flatnonzero(at.any(axis=0))
    rows = np.zeros((at.shape[0], indices.size, at.shape[1]))
    rows[:, np.arange(indices.size), indices] = at[:, indices]
    return indices, rows


def limited_joint_names(robot: RobotModel, indices: np.ndarray) -> list[str]:
    """The names of the one-dimensional joints of velocity indices ``indices``."""
    by_index = {int(j.idx_v): str(robot.model.names[j.id]) for j in robot.model.joints[1:]}
    return [by_index[int(i)] for i in indices]
