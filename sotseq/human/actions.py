"""Actions of human motions: effector movements, fitted by task models and labelled.

A human does not switch between exponentially converging stacks: each limb makes point-to-
point movements, from rest to rest, with a bell-shaped speed (minimum jerk). So a recording is
read per *effector* (hands, feet) in the body's heading frame (origin at the root, x forward,
y left, z up, turning with the root's heading only):

1. **Movements.** An effector moves while its speed exceeds ``max(speed_floor,
   relative_speed × its peak speed)``; shorter gaps than ``merge_gap`` are bridged, and each
   movement is widened to the speed minima around it (rest to rest). Movements shorter than
   ``min_duration`` or with a path shorter than ``min_path`` are dropped.
2. **Fits** (the Cartesian identification, :func:`fit_points`): each movement's trajectory is
   fitted by the task models (exponential, second-order, minimum jerk; the lowest BIC wins),
   and by minimum jerk along its own path
   (:class:`~sotseq.identification.task_models.MinimumJerkPathModel`),
   the timing law of curved human reaches.
3. **Locomotion.** Where the root travels ``travel_distance`` over ``travel_window`` (sustained
   progression: a boxer's lunge steps out and back and is not walking), the body walks; hand
   movements there are ``arm swing``.
4. **Labels** of the other hand movements, from their shape in the heading frame:
   ``punch`` — out and back (ends within ``return_ratio`` of its largest excursion), mostly
   horizontal (a stance turns the pelvis away from the target, so the direction is not
   asked), at least ``punch_reach`` far and ``punch_speed`` fast; ``reach`` — at least
   ``reach_distance`` to a new place, away from the hand's rest (arms down); ``lower`` — the
   same towards the rest; ``gesture`` — anything else.

Trajectories come from a motion's one kinematics sweep (:func:`trajectories_from_context`) or
straight from a recording's joints (:func:`trajectories_from_recording`, the Cartesian path
that needs no retargeting).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.signal import savgol_filter

from sotseq.errors import SotseqError
from sotseq.human.bvh import Recording
from sotseq.human.retarget import Retargeting, SkeletonMap, choose_skeleton_map, retarget
from sotseq.identification import IdentificationContext, prepare_identification
from sotseq.identification.task_models import (
    TASK_MODELS,
    MinimumJerkPathModel,
    SelectingModel,
    TaskFit,
)
from sotseq.robots.model import RobotModel

ACTIONS_SCHEMA = "sotseq/actions/v1"
HANDS = ("right_hand", "left_hand")
FEET = ("right_foot", "left_foot")
POINTS = (*HANDS, *FEET)
OPTIONAL_POINTS = ("head",)  # fitted when known, not labelled
LABELS = ("punch", "reach", "lower", "gesture", "arm swing", "step")
PATH_MODEL = MinimumJerkPathModel()
MIN_MOVEMENT_FRAMES = 8  # the minimum-jerk fits need this many samples


@dataclass(frozen=True)
class ActionSettings:
    """Thresholds of movement detection and labelling ([m], [s], [m/s])."""

    speed_floor: float = 0.25
    relative_speed: float = 0.2
    merge_gap: float = 0.1
    min_duration: float = 0.15
    min_path: float = 0.10
    smoothing: float = 0.1
    travel_window: float = 2.0
    travel_distance: float = 0.6
    punch_reach: float = 0.20
    reach_distance: float = 0.25
    punch_speed: float = 1.5
    return_ratio: float = 0.5


@dataclass(frozen=True)
class PointTrajectories:
    """World positions [m] of named body points over time, and the body's heading frame.

    Attributes:
        times: ``(T,)`` [s].
        points: name → ``(T, 3)`` world positions.
        origin: ``(T, 3)`` root position.
        heading: ``(T,)`` yaw [rad] of the body's forward direction.
        rest: name → ``(3,)`` the point's rest position in the heading frame (standing, arms
            down), when known.
        source: where the trajectories come from.
    """

    times: np.ndarray
    points: dict[str, np.ndarray]
    origin: np.ndarray
    heading: np.ndarray
    rest: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = ""

    @property
    def dt(self) -> float:
        return float(self.times[1] - self.times[0])

    def local(self, name: str) -> np.ndarray:
        """``(T, 3)`` positions of ``name`` in the heading frame of each instant."""
        return _into_heading(self.points[name] - self.origin, self.heading)


def _into_heading(relative: np.ndarray, heading: np.ndarray | float) -> np.ndarray:
    """World offsets ``(..., 3)`` turned by −heading about z: x forward, y left, z up."""
    c, s = np.cos(heading), np.sin(heading)
    x, y, z = relative[..., 0], relative[..., 1], relative[..., 2]
    return np.stack([c * x + s * y, -s * x + c * y, z], axis=-1)


def _heading_from_forward(forward: np.ndarray) -> np.ndarray:
    return np.unwrap(np.arctan2(forward[:, 1], forward[:, 0]))


def trajectories_from_context(
    context: IdentificationContext, rest_q: np.ndarray | None = None, source: str = ""
) -> PointTrajectories:
    """Hands and feet from a motion's kinematics sweep; root and heading from its (smoothed) q.

    ``rest_q``: the configuration whose hand positions are the rest (default: the robot's
    reference posture). ``source``: what the motion came from (default: its robot).
    """
    robot = context.robot
    missing = [n for n in POINTS if n not in context.sweep.features]
    if missing:
        raise SotseqError(f"the candidate library lacks the body points {', '.join(missing)}")
    q = context.velocity.q
    rotations = np.array([pin.Quaternion(r[6], r[3], r[4], r[5]).toRotationMatrix() for r in q])
    known = [*POINTS, *(n for n in OPTIONAL_POINTS if n in context.sweep.features)]
    points = {name: context.sweep.features[name][:, :3] for name in known}
    rest_q = robot.reference_posture if rest_q is None else rest_q
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, rest_q)
    root = pin.XYZQUATToSE3(rest_q[:7])
    yaw = float(np.arctan2(root.rotation[1, 0], root.rotation[0, 0]))
    rest = {}
    for name in HANDS:
        frame = getattr(context.library[name], "frame_index", None)
        if frame is not None:
            rest[name] = _into_heading(data.oMf[frame].translation - root.translation, yaw)
    return PointTrajectories(
        times=context.sweep.times,
        points=points,
        origin=q[:, :3].copy(),
        heading=_heading_from_forward(rotations[:, :, 0]),
        rest=rest,
        source=source or context.motion.robot,
    )


def trajectories_from_recording(
    recording: Recording, effectors: Mapping[str, str]
) -> PointTrajectories:
    """Body points straight from a recording's joints (no retargeting).

    ``effectors``: body point → recording joint, for the hands, the feet, ``root`` and the
    two hips ``left_hip``/``right_hip`` (the heading is perpendicular to the hip axis), and
    optionally ``head``.
    """
    needed = (*POINTS, "root", "left_hip", "right_hip")
    missing = [n for n in needed if n not in effectors]
    if missing:
        raise SotseqError(f"the skeleton map names no joint for {', '.join(missing)}")
    joint = {name: recording.joint(effectors[name]) for name in needed}
    joint.update({n: recording.joint(effectors[n]) for n in OPTIONAL_POINTS if n in effectors})
    lateral = joint["left_hip"] - joint["right_hip"]
    forward = np.column_stack([lateral[:, 1], -lateral[:, 0]])
    times = np.arange(recording.n_frames) * recording.frame_time
    return PointTrajectories(
        times=times,
        points={name: joint[name] for name in (*POINTS, *OPTIONAL_POINTS) if name in joint},
        origin=joint["root"],
        heading=_heading_from_forward(forward),
        source=recording.source,
    )


def recording_trajectories(
    recording: Recording,
    robot: RobotModel,
    skeleton: SkeletonMap | None = None,
    cartesian: bool = False,
) -> tuple[PointTrajectories, Retargeting | None]:
    """Body points of a recording: retargeted onto ``robot`` and read from its kinematics
    sweep, or (``cartesian``) straight from the recording's joints. Returns the trajectories
    and the retargeting (None when ``cartesian``)."""
    if cartesian:
        chosen = choose_skeleton_map(recording, skeleton)
        return trajectories_from_recording(recording, chosen.effectors), None
    result = retarget(recording, robot, skeleton)
    context = prepare_identification(result.motion)
    return trajectories_from_context(context, source=recording.source), result


@dataclass(frozen=True)
class Movement:
    """One rest-to-rest movement of an effector.

    Attributes:
        effector: the body point (``right_hand``…).
        start, stop: frame window ``[start, stop)``.
        label: see the module doc; ``step`` for any movement of a foot, ``gesture`` for
            one of the head.
        peak_speed: [m/s] in the heading frame.
        excursion: ``(3,)`` the largest displacement from the start, heading frame [m].
        displacement: ``(3,)`` end minus start, heading frame [m].
        fit: the best task-model fit (lowest BIC) of the heading-frame trajectory.
        path_fit: the minimum-jerk-along-the-path fit of the same trajectory.
    """

    effector: str
    start: int
    stop: int
    t_start: float
    t_end: float
    label: str
    peak_speed: float
    excursion: np.ndarray
    displacement: np.ndarray
    fit: TaskFit
    path_fit: TaskFit


@dataclass(frozen=True)
class ActionReport:
    """The movements of a motion, in time order, and its locomotion intervals [s]."""

    movements: tuple[Movement, ...]
    locomotion: tuple[tuple[float, float], ...]
    duration: float
    source: str = ""

    def of(self, label: str) -> list[Movement]:
        return [m for m in self.movements if m.label == label]

    def counts(self) -> dict[str, dict[str, int]]:
        """label → effector → number of movements."""
        out: dict[str, dict[str, int]] = {}
        for movement in self.movements:
            per = out.setdefault(movement.label, {})
            per[movement.effector] = per.get(movement.effector, 0) + 1
        return out


def _speed(local: np.ndarray, dt: float, settings: ActionSettings) -> np.ndarray:
    window = max(5, 2 * round(settings.smoothing / dt / 2) + 1)
    if window >= len(local):
        return np.linalg.norm(np.gradient(local, dt, axis=0), axis=1)
    velocity = savgol_filter(local, window, 3, deriv=1, delta=dt, axis=0)
    return np.linalg.norm(velocity, axis=1)


def _runs(mask: np.ndarray) -> list[list[int]]:
    """``[start, stop)`` of each run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2], strict=True)]


def movement_windows(
    speed: np.ndarray, dt: float, settings: ActionSettings
) -> list[tuple[int, int]]:
    """Rest-to-rest frame windows ``[start, stop)`` where ``speed`` [m/s] shows a movement."""
    if speed.size == 0 or float(np.max(speed)) <= 0:
        return []
    threshold = max(settings.speed_floor, settings.relative_speed * float(np.max(speed)))
    merged: list[list[int]] = []
    for run in _runs(speed > threshold):
        if merged and (run[0] - merged[-1][1]) * dt < settings.merge_gap:
            merged[-1][1] = run[1]
        else:
            merged.append(run)
    windows = []
    for a, b in merged:
        while a > 0 and speed[a - 1] < speed[a]:
            a -= 1
        while b < len(speed) and speed[b] < speed[b - 1]:
            b += 1
        windows.append((a, b))  # b − 1 is the rest minimum after the movement
    for i in range(1, len(windows)):  # neighbours widened past each other share a minimum
        (a0, b0), (a1, b1) = windows[i - 1], windows[i]
        if a1 < b0 - 1:
            cut = a1 + int(np.argmin(speed[a1:b0]))
            windows[i - 1], windows[i] = (a0, cut + 1), (cut, b1)
    return [
        (a, b)
        for a, b in windows
        if (b - a - 1) * dt >= settings.min_duration and b - a >= MIN_MOVEMENT_FRAMES
    ]


def fit_points(times: np.ndarray, values: np.ndarray) -> tuple[TaskFit, TaskFit]:
    """Cartesian identification of one point trajectory ``(T, 3)`` [m].

    Returns the best of the exponential, second-order and minimum-jerk task models by BIC
    (:class:`~sotseq.identification.task_models.SelectingModel`), and the minimum-jerk fit along
    the path.
    """
    models = [TASK_MODELS[name] for name in ("exponential", "second-order", "minimum-jerk")]
    return SelectingModel(models).fit(times, values), PATH_MODEL.fit(times, values)


def _label(
    local: np.ndarray, speed: float, rest: np.ndarray | None, settings: ActionSettings
) -> tuple[str, np.ndarray, np.ndarray]:
    offsets = local - local[0]
    distances = np.linalg.norm(offsets, axis=1)
    excursion = offsets[int(np.argmax(distances))]
    displacement = offsets[-1]
    reach = float(np.linalg.norm(excursion))
    returns = float(np.linalg.norm(displacement)) <= settings.return_ratio * reach
    level = float(np.linalg.norm(excursion[:2])) >= 0.7 * reach
    if returns and level and reach >= settings.punch_reach and speed >= settings.punch_speed:
        return "punch", excursion, displacement
    if not returns and reach >= settings.reach_distance:
        if rest is not None:  # towards the rest posture or away from it
            home = np.linalg.norm(local[-1] - rest) < np.linalg.norm(local[0] - rest)
        else:  # no rest posture known: a movement mostly downward goes back to rest
            home = bool(displacement[2] < -0.5 * reach)
        return ("lower" if home else "reach"), excursion, displacement
    return "gesture", excursion, displacement


def _intervals(mask: np.ndarray, times: np.ndarray) -> list[tuple[float, float]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [
        (float(times[a]), float(times[b - 1])) for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def recognise_actions(
    trajectories: PointTrajectories,
    settings: ActionSettings | None = None,
    effectors: Sequence[str] = HANDS,
) -> ActionReport:
    """The labelled movements of ``effectors`` and the locomotion intervals (module doc)."""
    settings = settings or ActionSettings()
    times, dt = trajectories.times, trajectories.dt
    if len(times) < 8:
        raise SotseqError(f"{len(times)} frames are too few to find movements (at least 8)")
    moving = np.zeros(len(times), dtype=bool)
    ground = trajectories.origin[:, :2]
    half = max(1, round(settings.travel_window / (2 * dt)))
    for k in range(len(times)):
        before, after = max(0, k - half), min(len(times) - 1, k + half)
        if np.linalg.norm(ground[after] - ground[before]) >= settings.travel_distance:
            moving[max(0, k - half // 2) : k + half // 2 + 1] = True
    movements = []
    for name in effectors:
        local = trajectories.local(name)
        speed = _speed(local, dt, settings)
        for a, b in movement_windows(speed, dt, settings):
            path = float(np.sum(np.linalg.norm(np.diff(local[a:b], axis=0), axis=1)))
            if path < settings.min_path:
                continue
            label, excursion, displacement = _label(
                local[a:b], float(np.max(speed[a:b])), trajectories.rest.get(name), settings
            )
            if name in FEET:
                label = "step"
            elif name not in HANDS:  # the head: fitted, never a reach or a punch
                label = "gesture"
            elif np.mean(moving[a:b]) > 0.5:
                label = "arm swing"
            fit, path_fit = fit_points(times[a:b], local[a:b])
            movements.append(
                Movement(
                    effector=name,
                    start=a,
                    stop=b,
                    t_start=float(times[a]),
                    t_end=float(times[b - 1]),
                    label=label,
                    peak_speed=float(np.max(speed[a:b])),
                    excursion=excursion,
                    displacement=displacement,
                    fit=fit,
                    path_fit=path_fit,
                )
            )
    movements.sort(key=lambda m: (m.t_start, m.effector))
    return ActionReport(
        movements=tuple(movements),
        locomotion=tuple(_intervals(moving, times)),
        duration=float(times[-1] - times[0]),
        source=trajectories.source,
    )


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _fit_json(fit: TaskFit) -> dict[str, Any]:
    """A fit's JSON; non-finite numbers (a still trajectory's R²) are null."""
    return {
        "model": fit.model,
        "r2": _finite(fit.r2),
        "target": fit.target.tolist(),
        "details": {key: _finite(value) for key, value in fit.details.items()},
    }


def actions_to_json(report: ActionReport) -> dict[str, Any]:
    """The report as JSON (``sotseq/actions/v1``; positions in the heading frame [m])."""
    return {
        "schema": ACTIONS_SCHEMA,
        "source": report.source,
        "duration": report.duration,
        "counts": report.counts(),
        "locomotion": [list(span) for span in report.locomotion],
        "movements": [
            {
                "effector": m.effector,
                "label": m.label,
                "t_start": m.t_start,
                "t_end": m.t_end,
                "peak_speed": m.peak_speed,
                "excursion": m.excursion.tolist(),
                "displacement": m.displacement.tolist(),
                "fit": _fit_json(m.fit),
                "path_fit": _fit_json(m.path_fit),
            }
            for m in report.movements
        ],
    }
