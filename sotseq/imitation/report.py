"""The imitation report: what the imitator reached, how fast, within which limits, in balance.

Per segment and task (:func:`imitation_report`):

- ``error``: the task's error at the segment's last frame against its mapped target, in the
  task's units (``m`` for points, ``rad`` for orientations, postures and gazes: a gaze's
  image-plane error (c_y/c_x, c_z/c_x) as the angle arctan‖·‖); ``reached`` when it is within
  :data:`POSITION_TOLERANCE` or :data:`ANGLE_TOLERANCE`; ``teacher_error`` the teacher's at
  the same frame against its own target, and ``teacher_error_scaled`` that error carried to
  the imitator's body (times the mapping's arm or stature ratio; angles as they are): what an
  exact imitation of a teacher that had not converged leaves;
- ``rate_teacher`` and ``rate_imitator`` [1/s]: ln 2 over the time the error takes to halve
  once it has started to fall (from 99 % of its value at the segment's start, so that a task
  starting late in its segment, as balance makes a foot wait, ``delay`` [s], keeps its rate),
  on the teacher's motion (against its recognised target) and on the imitator's (against the
  mapped one): the same measure on both, whatever the family (an exponential's λ; a PD's or a
  minimum-jerk profile's effective pace). None when the error starts below
  :data:`MOVE_FLOOR` (nothing to converge) or never halves in the segment.

Over the motion: joint position limits (frames where a limit was active, and violations beyond
it), velocity limits (frames where a joint's finite-difference speed exceeds the model's limit)
and balance (the CoM's ground projection against the support polygon of the soles on the
ground, :func:`~sotseq.imitation.bodies.balance_margins`, at every frame), the teacher's beside
the imitator's.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pinocchio as pin

from sotseq.imitation.actions import ActionImitation
from sotseq.imitation.bodies import balance_margins
from sotseq.imitation.imitate import ImitatedSegment, ImitatedTask, Imitation
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary
from sotseq.robots.model import RobotModel
from sotseq.simulation.controller import JointLimits
from sotseq.tasks import KinematicState, Task

REPORT_SCHEMA = "sotseq/imitation-report/v1"
POSITION_TOLERANCE = 0.02  # [m] a point task is reached within this
ANGLE_TOLERANCE = 0.05  # [rad] an orientation or gaze within this
MOVE_FLOOR = {"m": 0.01, "rad": 0.02}  # an error that starts below this has nothing to converge
RATE_TOLERANCE = 0.10  # the bar: convergence rates within 10 % of the teacher's
LIMIT_SLACK = 1e-9  # [rad] beyond a position limit by more than this is a violation
ANGULAR_KINDS = ("frame_orientation", "posture", "gaze")


def _unit(task: Task) -> str:
    return "rad" if task.kind in ANGULAR_KINDS else "m"


def _error_norm(task: Task, error: np.ndarray) -> float:
    if task.kind == "gaze":
        return float(np.arctan(np.linalg.norm(error)))
    if task.kind == "posture":
        return float(np.sqrt(np.mean(error**2)))
    if task.kind == "frame_pose":
        return float(np.linalg.norm(error[:3]))
    return float(np.linalg.norm(error))


def _errors(task: Task, q: np.ndarray, target: np.ndarray, state: KinematicState) -> np.ndarray:
    """‖e‖ over the configurations ``q`` ``(n, nq)``."""
    return np.array([_error_norm(task, task.error(state.update(x), target)) for x in q])


ONSET_SHARE = 0.99  # the error has started to fall once it is below this share of its start


def _crossing(errors: np.ndarray, level: float) -> float | None:
    """The first (fractional, interpolated) index at which ``errors`` falls to ``level``."""
    below = np.flatnonzero(errors <= level)
    if len(below) == 0:
        return None
    k = int(below[0])
    if k == 0:
        return 0.0
    before, after = errors[k - 1], errors[k]
    return k - 1 + ((before - level) / (before - after) if before > after else 1.0)


def _rate(errors: np.ndarray, dt: float, floor: float) -> float | None:
    """ln 2 over the time the error takes to halve once it has started to fall (from
    :data:`ONSET_SHARE` of its start to half that), None if it cannot say. Counting from the
    fall, not from the first frame, makes a task that starts late in its segment (balance
    first, on the teacher or on the imitator) keep its rate; an exponential's is exact."""
    start = errors[0]
    if not start >= floor:
        return None
    onset = _crossing(errors, ONSET_SHARE * start)
    half = _crossing(errors, ONSET_SHARE * start / 2)
    if onset is None or half is None or half <= onset:
        return None
    return float(np.log(2.0) / ((half - onset) * dt))


def task_errors(
    imitation: Imitation, segment: ImitatedSegment, task: ImitatedTask
) -> tuple[np.ndarray, np.ndarray, str]:
    """(‖e‖ on the imitator from the task's onset, ‖e‖ on the teacher over the segment, unit):
    each against its own target (the mapped one, the recognised one)."""
    libraries = (imitation.body_map.teacher.library, imitation.body_map.imitator.library)
    teacher_task, imitator_task = libraries[0][task.name], libraries[1][task.name]
    dt = imitation.motion.dt
    delay = segment.delays.get(task.name, 0.0)  # balance first: it starts later on the imitator
    onset = min(segment.start + round(delay / dt), segment.stop - 1)
    ours = _errors(
        imitator_task,
        imitation.motion.q[onset : segment.stop],
        task.mapped.target,
        KinematicState(libraries[1].robot),
    )
    theirs = _errors(
        teacher_task,
        imitation.teacher.q[segment.start : segment.stop],
        task.teacher_target,
        KinematicState(libraries[0].robot),
    )
    return ours, theirs, _unit(imitator_task)


def _task_entry(
    imitation: Imitation, segment: ImitatedSegment, task: ImitatedTask
) -> dict[str, Any]:
    dt = imitation.motion.dt
    ours, theirs, unit = task_errors(imitation, segment, task)
    delay = segment.delays.get(task.name, 0.0)
    tolerance = ANGLE_TOLERANCE if unit == "rad" else POSITION_TOLERANCE
    rate_teacher = _rate(theirs, dt, MOVE_FLOOR[unit])
    rate_imitator = _rate(ours, dt, MOVE_FLOOR[unit])
    ratio = (
        rate_imitator / rate_teacher
        if rate_teacher is not None and rate_imitator is not None
        else None
    )
    return {
        "name": task.name,
        "model": task.model,
        "teacher_target": [float(x) for x in task.teacher_target],
        "target": [float(x) for x in task.mapped.target],
        "mapping": task.mapped.note,
        "clipped": float(task.mapped.clipped),
        "delay": delay,
        "error": float(ours[-1]),
        "unit": unit,
        "reached": bool(ours[-1] <= tolerance),
        "teacher_error": float(theirs[-1]),
        "teacher_error_scaled": float(theirs[-1] * task.mapped.scale),
        "rate_teacher": rate_teacher,
        "rate_imitator": rate_imitator,
        "rate_ratio": ratio,
    }


def limits_report(robot: RobotModel, motion: Motion, limited: np.ndarray) -> dict[str, Any]:
    """Joint position and velocity limits over ``motion``; ``limited`` ``(T,)`` flags the
    frames where the controller held a joint at a position limit."""
    model, q, dt = robot.model, motion.q, motion.dt
    joints = slice(robot.root_nq, None)
    lower, upper = model.lowerPositionLimit[joints], model.upperPositionLimit[joints]
    bounded = (lower > -1e10) & (upper < 1e10)
    beyond = np.maximum(lower - q[:, joints], q[:, joints] - upper) * bounded
    velocities = np.array(
        [pin.difference(model, a, b) / dt for a, b in itertools.pairwise(q)]
    ).reshape(-1, robot.nv)
    limit = JointLimits(robot).velocity
    finite = np.isfinite(limit)
    ratio = np.abs(velocities[:, finite]) / limit[finite] if finite.any() else np.zeros((1, 1))
    return {
        "position_violations": int(np.count_nonzero((beyond > LIMIT_SLACK).any(axis=1))),
        "max_position_excess": float(max(beyond.max(initial=0.0), 0.0)),
        "position_limited_frames": int(np.count_nonzero(limited)),
        "velocity_limited_frames": int(np.count_nonzero((ratio > 1.0 + 1e-6).any(axis=1))),
        "max_velocity_ratio": float(ratio.max(initial=0.0)),
    }


def balance_report(
    library: CandidateLibrary,
    motion: Motion,
    teacher: tuple[CandidateLibrary, Motion] | None = None,
) -> dict[str, Any]:
    """Balance over ``motion`` (:func:`~sotseq.imitation.bodies.balance_margins`), and the
    teacher's beside it when given."""
    margins = balance_margins(library, motion.q)
    if margins is None:
        return {"checked": False, "reason": f"the sole geometry of {motion.robot} is unknown"}
    report: dict[str, Any] = {
        "checked": True,
        "kept": bool(np.all(margins >= 0.0)),
        "frames_outside": int(np.count_nonzero(margins < 0.0)),
        "min_margin": float(margins.min()),
    }
    theirs = None if teacher is None else balance_margins(teacher[0], teacher[1].q)
    if theirs is not None:
        report["teacher_kept"] = bool(np.all(theirs >= 0.0))
        report["teacher_frames_outside"] = int(np.count_nonzero(theirs < 0.0))
    return report


def action_imitation_report(imitation: ActionImitation) -> dict[str, Any]:
    """The report of a human-to-robot imitation (``schema: sotseq/imitation-report/v1``,
    ``teacher: "actions"``): per movement its strokes, the hand's distance to each stroke's
    end when the stroke ends; limits, balance, and what was not imitated."""
    library, motion = imitation.library, imitation.motion
    state = KinematicState(library.robot)
    movements: list[dict[str, Any]] = []
    for item in imitation.movements:
        hand = library[item.movement.effector]
        strokes = []
        for stroke in item.strokes:
            end = (stroke.t0 + stroke.duration) * imitation.time_scale
            k = min(round(end / motion.dt), motion.n_frames - 1)
            error = float(np.linalg.norm(hand.error(state.update(motion.q[k]), stroke.target)))
            strokes.append(
                {
                    "t0": stroke.t0 * imitation.time_scale,
                    "duration": stroke.duration * imitation.time_scale,
                    "target": [float(x) for x in stroke.target],
                    "clipped": stroke.clipped,
                    "error": error,
                    "reached": bool(error <= POSITION_TOLERANCE),
                }
            )
        movements.append(
            {
                "hand": item.movement.effector,
                "label": item.movement.label,
                "t_start": item.movement.t_start,
                "t_end": item.movement.t_end,
                "strokes": strokes,
            }
        )
    every = [s for m in movements for s in m["strokes"]]
    return {
        "schema": REPORT_SCHEMA,
        "teacher": "actions",
        "source": motion.truth.get("imitation_of") if motion.truth else None,
        "imitator": motion.robot,
        "n_frames": motion.n_frames,
        "dt": motion.dt,
        "time_scale": imitation.time_scale,
        "movements": movements,
        "summary": {
            "movements": len(movements),
            "strokes": len(every),
            "reached": sum(s["reached"] for s in every),
            "clipped": sum(s["clipped"] > 0 for s in every),
        },
        "limits": limits_report(library.robot, motion, imitation.position_limited),
        "balance": balance_report(library, motion),
        "not_imitated": list(imitation.not_imitated),
    }


def imitation_report(imitation: Imitation) -> dict[str, Any]:
    """The report of an imitation as JSON (``schema: sotseq/imitation-report/v1``)."""
    body_map = imitation.body_map
    libraries = (body_map.teacher.library, body_map.imitator.library)
    dt = imitation.motion.dt
    segments: list[dict[str, Any]] = []
    not_imitated: list[dict[str, Any]] = []
    clipped: list[dict[str, Any]] = []
    for index, segment in enumerate(imitation.segments):
        tasks = [_task_entry(imitation, segment, t) for t in segment.tasks]
        for name, reason in segment.skipped.items():
            not_imitated.append({"segment": index, "task": name, "reason": reason})
        clipped.extend(
            {"segment": index, "task": t["name"], "by": t["clipped"], "how": t["mapping"]}
            for t in tasks
            if t["clipped"] > 0
        )
        segments.append(
            {
                "t_start": segment.start * dt,
                "t_end": (segment.stop - 1) * dt,
                "label": segment.label,
                "family": segment.family,
                "constraints": list(segment.constraints),
                "tasks": tasks,
                "not_imitated": dict(segment.skipped),
            }
        )
    every = [t for s in segments for t in s["tasks"]]
    ratios = [t["rate_ratio"] for t in every if t["rate_ratio"] is not None]
    return {
        "schema": REPORT_SCHEMA,
        "teacher": imitation.teacher.robot,
        "imitator": imitation.motion.robot,
        "mapping": {"frame": imitation.mapping.frame, "scale": imitation.mapping.scale},
        "n_frames": imitation.motion.n_frames,
        "dt": dt,
        "stature": {"teacher": body_map.teacher.stature, "imitator": body_map.imitator.stature},
        "arm_lengths": {
            "teacher": dict(body_map.teacher.arm_lengths),
            "imitator": dict(body_map.imitator.arm_lengths),
        },
        "segments": segments,
        "summary": {
            "tasks": len(every),
            "reached": sum(t["reached"] for t in every),
            "clipped": sum(t["clipped"] > 0 for t in every),
            "reached_or_clipped": sum(t["reached"] or t["clipped"] > 0 for t in every),
            "rates_compared": len(ratios),
            "rates_within_10_percent": sum(abs(r - 1.0) <= RATE_TOLERANCE for r in ratios),
        },
        "limits": limits_report(libraries[1].robot, imitation.motion, imitation.position_limited),
        "balance": balance_report(
            libraries[1], imitation.motion, (libraries[0], imitation.teacher)
        ),
        "clipped": clipped,
        "not_imitated": not_imitated,
    }
