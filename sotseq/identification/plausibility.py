"""Plausible ranges of fitted parameters: outside them a parameter is unidentifiable.

A fit always returns numbers, also where the motion does not determine them: a task whose
feature barely moves towards its target has a target anywhere along the line, a gaze point
has a direction but, without the head translating, no depth, a joint never near its
reference has a reference anywhere. Such numbers are not results. :func:`implausible`
checks each parameter of a recognised task against what the robot and the sampling allow and
returns, for each one outside, the reason; the stack document then writes ``null`` for it
and the reason in the task's ``unidentifiable`` (:mod:`sotseq.identification.stack`).

The ranges are physical, not tuned to a scenario:

- a gain λ [1/s] (exponential) lies in (0, 1/dt): a decay faster than one sample is not
  observed, a non-positive one does not converge; ω of the second-order model likewise, and
  its k_d in [0, 2/dt);
- a point target (frame position, CoM, the translation of a pose, a relative position) lies
  within :data:`REACH_FACTOR` × the robot's span of its root (the span: the farthest frame
  from the root in the reference posture), no limb reaches further;
- a gaze point lies within :data:`GAZE_DEPTH_FACTOR` spans of the head: beyond, only its
  direction (``target_direction``) is identified;
- a posture reference lies within the joint limits, widened by :data:`POSTURE_MARGIN`; each
  joint's on its own (``target[i]``): a regulariser's reference shows only in the joint
  directions the tasks leave free.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from sotseq.robots.model import RobotModel
from sotseq.tasks import PostureTask, Task

REACH_FACTOR = 1.5  # a point target within this many spans of the root
GAZE_DEPTH_FACTOR = 10.0  # a gaze point within this many spans of the head
POSTURE_MARGIN = 0.05  # [rad] a posture reference this far outside its joint's limits
POINT_KINDS = ("frame_position", "com", "frame_pose", "relative_position")  # target[:3] [m]


@functools.cache  # robots are shared (load_robot caches them) and compared by identity
def robot_span(robot: RobotModel) -> float:
    """[m] the farthest frame from the root in the robot's reference posture (the root: the
    free flyer's origin, or the world's for a fixed base)."""
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, robot.reference_posture)
    root = data.oMi[1].translation if robot.has_free_flyer else np.zeros(3)
    distances = [np.linalg.norm(frame.translation - root) for frame in data.oMf]
    return float(max(distances, default=0.0)) or 1.0


def implausible(
    robot: RobotModel,
    task: Task,
    target: np.ndarray,
    gain: float,
    parameters: dict[str, float],
    dt: float,
    root: np.ndarray,
    gaze_origin: np.ndarray | None = None,
) -> dict[str, str]:
    """The parameters of a recognised task outside their plausible range, with the reason.

    Args:
        robot: the robot the motion is of.
        task: the candidate recognised.
        target: the fitted target, in the task's feature coordinates.
        gain: the fitted gain [1/s] (nan where the model has none).
        parameters: the model's named parameters (``kd`` of the second-order model).
        dt: the sampling period [s].
        root: ``(3,)`` the root's position over the window [m] (zeros for a fixed base).
        gaze_origin: for a gaze task, the head's position [m].

    Returns:
        ``{parameter: reason}``, ``target[i]`` for one entry of a posture reference; empty
        when every parameter is plausible.
    """
    found: dict[str, str] = {}
    rate = 1.0 / dt
    if np.isfinite(gain) and not 0.0 < gain < rate:
        found["gain"] = f"a gain of {gain:.3g} /s lies outside (0, 1/dt = {rate:.3g} /s)"
    kd = parameters.get("kd")
    if kd is not None and not 0.0 <= kd < 2.0 * rate:
        found["kd"] = f"a damping of {kd:.3g} /s lies outside [0, 2/dt = {2 * rate:.3g} /s)"
    span = robot_span(robot)
    if task.kind in POINT_KINDS:
        point = target[: min(target.size, 3)]  # a CoM task may hold only its x, y
        offset = point if task.kind == "relative_position" else point - root[: point.size]
        distance = float(np.linalg.norm(offset))
        if not distance <= REACH_FACTOR * span:
            found["target"] = (
                f"the target lies {distance:.3g} m from the root, beyond the robot's reach "
                f"({REACH_FACTOR:g} × its span of {span:.2f} m)"
            )
    elif task.kind == "gaze" and gaze_origin is not None:
        depth = float(np.linalg.norm(target[:3] - gaze_origin))
        if not depth <= GAZE_DEPTH_FACTOR * span:
            found["target"] = (
                f"the gaze point lies {depth:.3g} m from the head: only its direction "
                "(target_direction) is identified"
            )
    elif isinstance(task, PostureTask):
        found.update(_posture(robot, task, target))
    return found


def _posture(robot: RobotModel, task: PostureTask, target: np.ndarray) -> dict[str, str]:
    lower = robot.model.lowerPositionLimit[task.idx_q] - POSTURE_MARGIN
    upper = robot.model.upperPositionLimit[task.idx_q] + POSTURE_MARGIN
    outside = np.flatnonzero(~((target >= lower) & (target <= upper)))
    return {
        f"target[{i}]": f"the reference of {task.joints[i]}, {target[i]:.3g} rad, lies outside "
        f"its limits [{lower[i]:.3g}, {upper[i]:.3g}] rad"
        for i in map(int, outside)
    }
