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
3. **Walking** is the feet alternating support (:func:`find_steps`, :func:`gait_intervals`),
   not the root travelling: a foot supports the body while it is low (within
   ``contact_height`` of its lowest) and still (slower than ``contact_speed``); a *step* is
   a foot leaving support and landing at least ``step_length`` away. The body walks (or runs)
   over at least ``gait_steps`` steps that follow one another within ``step_gap``, by
   alternating feet, each within 90° of the last one's direction — a lunge steps out and back,
   a boxer's front foot shuffles in and out, neither is a gait. Hand movements there are
   ``arm swing``.
4. **Labels** of the other hand movements, from their shape in the heading frame:
   ``punch`` — the arm extends away from the body and comes back: out and back (ends within
   ``return_ratio`` of its largest excursion), at least ``punch_reach`` far and
   ``punch_speed`` fast, the elbow going from bent (the hand at most ``bent_arm`` of the
   arm's length from the shoulder) to straight (at least ``straight_arm``), the extended arm
   pointing to the front half-space (a stance turns the pelvis up to ~80° from the target,
   so only the back is excluded: a kick's counter-swing goes backward and down) and within
   ``punch_elevation`` of the horizontal (not hanging, not overhead); ``reach`` — at least
   ``reach_distance`` to a new place, away from the hand's rest (arms down), in one stroke
   (minimum jerk along its path fits it to R² ≥ ``reach_fit``: a flourish or a strike made of
   several strokes is not a reach); ``lower`` — the same towards the rest (the body's rest
   posture, or the arm hanging from its shoulder); ``gesture`` — anything else (a wave, a
   swing, a kick's arm: actions the vocabulary lacks). A punch is one stroke: the hand's
   distance from its start passes half its largest value once. Without the arm's geometry
   (a candidate library or skeleton map that names no shoulder and elbow), no movement is
   called a punch, and the report says so.

Trajectories come from a motion's one kinematics sweep (:func:`trajectories_from_context`) or
straight from a recording's joints (:func:`trajectories_from_recording`, the Cartesian path
that needs no retargeting).
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.signal import savgol_filter

from sotseq.errors import SotseqError
from sotseq.human.bvh import Recording, read_bvh
from sotseq.human.retarget import Retargeting, SkeletonMap, choose_skeleton_map, retarget
from sotseq.identification import IdentificationContext, prepare_identification
from sotseq.identification.task_models import (
    TASK_MODELS,
    MinimumJerkPathModel,
    SelectingModel,
    TaskFit,
)
from sotseq.io.bags import BagOptions
from sotseq.io.motion_files import read_motion
from sotseq.robots.model import RobotModel, load_robot

ACTIONS_SCHEMA = "sotseq/actions/v1"
HANDS = ("right_hand", "left_hand")
FEET = ("right_foot", "left_foot")
POINTS = (*HANDS, *FEET)
OPTIONAL_POINTS = ("head",)  # fitted when known, not labelled
LABELS = ("punch", "reach", "lower", "gesture", "arm swing", "step")
ARM_POINTS = {
    "right_hand": ("right_shoulder", "right_elbow"),
    "left_hand": ("left_shoulder", "left_elbow"),
}
PATH_MODEL = MinimumJerkPathModel()
MIN_MOVEMENT_FRAMES = 8  # the minimum-jerk fits need this many samples


@dataclass(frozen=True)
class ActionSettings:
    """Thresholds of movement detection and labelling ([m], [s], [m/s], ratios), each with the
    physical reason for its value."""

    speed_floor: float = 0.25  # slower hand drift is posture sway, not a movement
    relative_speed: float = 0.2  # a movement's own bell: 20 % of its peak splits two strokes
    merge_gap: float = 0.1  # shorter dips are one stroke's speed ripples
    min_duration: float = 0.15  # faster than any voluntary point-to-point movement
    min_path: float = 0.10  # a hand moved less than a hand's width has not gone anywhere
    smoothing: float = 0.1  # [s] velocity filter: mocap jitter, not the movement's bell
    # walking: the feet alternate support
    contact_height: float = 0.05  # a supporting foot: within the heel-to-toe roll of its lowest
    contact_speed: float = 0.3  # a supporting foot does not slide; a swinging one moves > 1 m/s
    step_length: float = 0.15  # a foot moved less is a weight shift or a shuffle, not a step
    step_gap: float = 1.0  # steps of a gait follow within a stride; a pause ends the gait
    gait_steps: int = 3  # left, right, left: two steps can be a lunge out (and two back)
    # punches: the arm extends away from the body, fast, and comes back
    punch_reach: float = 0.20
    punch_speed: float = 1.5  # a jab's hand peaks at 3–6 m/s; reaches and waves are slower
    return_ratio: float = 0.5
    bent_arm: float = 0.75  # a guard: the hand within 75 % of the arm's length of the shoulder
    straight_arm: float = 0.9  # a punch straightens the elbow to 90 % of the length or more
    punch_elevation: float = 45.0  # [deg] the extended arm: not hanging, not overhead
    reach_distance: float = 0.25
    reach_fit: float = 0.98  # a reach is one stroke: minimum jerk along its path (R²) fits it


@dataclass(frozen=True)
class Arm:
    """An arm's shoulder over time and its straight length.

    Attributes:
        shoulder: ``(T, 3)`` world positions of the shoulder joint [m].
        length: shoulder-to-elbow plus elbow-to-hand [m] (the hand's distance when straight).
    """

    shoulder: np.ndarray
    length: float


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
        arms: hand name → its :class:`Arm`, when the body's geometry names it.
    """

    times: np.ndarray
    points: dict[str, np.ndarray]
    origin: np.ndarray
    heading: np.ndarray
    rest: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = ""
    arms: dict[str, Arm] = field(default_factory=dict)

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
        arms=_model_arms(context, data),
    )


def _model_arms(context: IdentificationContext, rest_data: pin.Data) -> dict[str, Arm]:
    """The arms the candidate library names (shoulder and elbow joints): the shoulders from
    the kinematics sweep, the length from the rest posture's placements (``rest_data``; the
    links are rigid)."""
    library = context.library
    arms = {}
    for hand in HANDS:
        joints = library.arm_joints(hand)
        if joints is None:
            continue
        shoulder, elbow = joints
        wrist = rest_data.oMf[library[hand].frame_index].translation  # type: ignore[attr-defined]
        s, e = rest_data.oMi[shoulder].translation, rest_data.oMi[elbow].translation
        length = float(np.linalg.norm(e - s) + np.linalg.norm(wrist - e))
        arms[hand] = Arm(context.sweep.joint_positions[shoulder], length)
    return arms


def trajectories_from_recording(
    recording: Recording, effectors: Mapping[str, str]
) -> PointTrajectories:
    """Body points straight from a recording's joints (no retargeting).

    ``effectors``: body point → recording joint, for the hands, the feet, ``root`` and the
    two hips ``left_hip``/``right_hip`` (the heading is perpendicular to the hip axis), and
    optionally ``head`` and each arm's ``right_shoulder``/``right_elbow`` (and left): the arm's
    length is the median shoulder–elbow plus elbow–hand distance.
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
    arms = {}
    for hand, (shoulder_name, elbow_name) in ARM_POINTS.items():
        if shoulder_name in effectors and elbow_name in effectors:
            shoulder = recording.joint(effectors[shoulder_name])
            elbow = recording.joint(effectors[elbow_name])
            upper = np.median(np.linalg.norm(elbow - shoulder, axis=1))
            fore = np.median(np.linalg.norm(joint[hand] - elbow, axis=1))
            arms[hand] = Arm(shoulder, float(upper + fore))
    return PointTrajectories(
        times=times,
        points={name: joint[name] for name in (*POINTS, *OPTIONAL_POINTS) if name in joint},
        origin=joint["root"],
        heading=_heading_from_forward(forward),
        source=recording.source,
        arms=arms,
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
class ActionInput:
    """What :func:`read_action_input` read: the trajectories, and for a BVH file its
    recording and (unless ``cartesian``) its retargeting."""

    trajectories: PointTrajectories
    recording: Recording | None = None
    retargeting: Retargeting | None = None


def read_action_input(
    path: str | os.PathLike[str],
    robot: str = "human",
    skeleton: SkeletonMap | None = None,
    cartesian: bool = False,
    units: str | float = "auto",
    up: str = "y",
    bag: BagOptions | None = None,
) -> ActionInput:
    """The body-point trajectories ``actions`` reads from a file: a ``.bvh`` recording
    (retargeted onto ``robot`` with ``skeleton``, or its own joints with ``cartesian``; read
    with ``units`` and ``up``), or a motion file or ROS bag (``bag``), through its kinematics
    sweep."""
    if Path(path).suffix.lower() != ".bvh":
        if cartesian:
            raise SotseqError("--cartesian applies to BVH recordings only")
        context = prepare_identification(read_motion(path, bag=bag))
        return ActionInput(trajectories_from_context(context, source=str(path)))
    recording = read_bvh(path, units, up)
    trajectories, result = recording_trajectories(
        recording, load_robot(robot), skeleton, cartesian=cartesian
    )
    return ActionInput(trajectories, recording, result)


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
        arm_extension: a hand's distance from its shoulder over the arm's length at the
            start, farthest and end of the movement (None: no arm geometry, or not a hand).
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
    arm_extension: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class ActionReport:
    """The movements of a motion in time order, its walking intervals [s] (``locomotion``),
    the feet's steps, and notes on what could not be decided."""

    movements: tuple[Movement, ...]
    locomotion: tuple[tuple[float, float], ...]
    duration: float
    source: str = ""
    steps: tuple[Step, ...] = ()
    notes: tuple[str, ...] = ()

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


@dataclass(frozen=True)
class Step:
    """A foot leaving support and landing elsewhere: frames ``[start, stop)``, displacement
    ``(2,)`` on the ground [m]."""

    foot: str
    start: int
    stop: int
    t_start: float
    t_end: float
    displacement: np.ndarray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.displacement))


def find_steps(trajectories: PointTrajectories, settings: ActionSettings) -> list[Step]:
    """Every step of both feet, in time order: a foot supports the body while it is within
    ``contact_height`` of its lowest and slower than ``contact_speed``; between two supports
    it swings, and the swing is a step when the foot lands ``step_length`` away or more.
    A swing at the clip's edge counts from (or to) the first (last) frame."""
    steps = []
    times, dt = trajectories.times, trajectories.dt
    for foot in FEET:
        world = trajectories.points[foot]
        height = world[:, 2] - float(np.min(world[:, 2]))
        support = (height <= settings.contact_height) & (
            _speed(world[:, :2], dt, settings) <= settings.contact_speed
        )
        for a, b in _runs(~support):
            lift, land = max(a - 1, 0), min(b, len(times) - 1)
            displacement = world[land, :2] - world[lift, :2]
            if np.linalg.norm(displacement) >= settings.step_length:
                steps.append(
                    Step(foot, lift, land + 1, float(times[lift]), float(times[land]), displacement)
                )
    steps.sort(key=lambda step: step.t_start)
    return steps


def gait_intervals(steps: Sequence[Step], settings: ActionSettings) -> list[tuple[int, int]]:
    """Frame windows ``[start, stop)`` where the feet alternate support (the module doc):
    runs of steps, each within ``step_gap`` of the previous one's landing and within 90° of
    its direction, with at least ``gait_steps`` steps in strict alternation of the feet."""
    runs: list[list[Step]] = []
    for step in steps:
        last = runs[-1][-1] if runs else None
        if (
            last is not None
            and step.t_start - last.t_end <= settings.step_gap
            and float(np.dot(step.displacement, last.displacement)) > 0
        ):
            runs[-1].append(step)
        else:
            runs.append([step])
    windows = []
    for run in runs:
        alternating = longest = 1
        for previous, step in itertools.pairwise(run):
            alternating = alternating + 1 if step.foot != previous.foot else 1
            longest = max(longest, alternating)
        if longest >= settings.gait_steps:
            windows.append((run[0].start, max(step.stop for step in run)))
    return windows


@dataclass(frozen=True)
class _ArmMovement:
    """A hand movement seen from its shoulder: offsets ``(n, 3)`` [m] in the heading frame,
    their length over the arm's ``(n,)``, and the arm's length [m]."""

    offset: np.ndarray
    ratio: np.ndarray
    length: float


def _arm_movement(
    hand: np.ndarray, arm: Arm | None, heading: np.ndarray, window: slice
) -> _ArmMovement | None:
    if arm is None or arm.length <= 0:
        return None
    offset = _into_heading(hand[window] - arm.shoulder[window], heading[window])
    return _ArmMovement(offset, np.linalg.norm(offset, axis=1) / arm.length, arm.length)


def _is_punch(arm: _ArmMovement | None, settings: ActionSettings) -> bool:
    """The arm goes from bent to straight, extended to the front, not hanging or overhead."""
    if arm is None:
        return False
    ratio, offset = arm.ratio, arm.offset
    peak = int(np.argmax(ratio))
    forward, up = offset[peak, [0, 2]] / max(float(np.linalg.norm(offset[peak])), 1e-9)
    return bool(
        ratio[0] <= settings.bent_arm
        and ratio[peak] >= settings.straight_arm
        and forward >= 0.0
        and abs(up) <= np.sin(np.radians(settings.punch_elevation))
    )


def _label(
    local: np.ndarray,
    speed: float,
    rest: np.ndarray | None,
    arm: _ArmMovement | None,
    path_r2: float,
    settings: ActionSettings,
) -> tuple[str, np.ndarray, np.ndarray]:
    """The label of a hand movement, and its excursion and displacement in the heading frame.

    ``local``: the hand in the heading frame; ``rest``: its rest position there (None:
    unknown). With the arm known, a reach must also be the arm's own movement — the hand going
    to a new place relative to its shoulder too, so a trunk that dips or bows does not reach
    by itself — and the rest is the arm hanging straight down.
    """
    offsets = local - local[0]
    excursion, displacement, returns, once = _stroke(offsets, settings)
    reach = float(np.linalg.norm(excursion))
    fast = reach >= settings.punch_reach and speed >= settings.punch_speed
    if returns and once and fast and _is_punch(arm, settings):
        return "punch", excursion, displacement
    to_new_place = not returns and reach >= settings.reach_distance
    home_offset = None if rest is None else rest - local[0]  # the rest, from the start
    shape = offsets
    if arm is not None:
        shape = arm.offset - arm.offset[0]
        arm_excursion, _, arm_returns, _ = _stroke(shape, settings)
        to_new_place &= not arm_returns
        to_new_place &= float(np.linalg.norm(arm_excursion)) >= settings.reach_distance
        home_offset = np.array([0.0, 0.0, -arm.length]) - arm.offset[0]
    if to_new_place and path_r2 >= settings.reach_fit:
        if home_offset is not None:  # towards the rest posture or away from it
            home = np.linalg.norm(shape[-1] - home_offset) < np.linalg.norm(home_offset)
        else:  # no rest posture known: a movement mostly downward goes back to rest
            home = bool(displacement[2] < -0.5 * reach)
        return ("lower" if home else "reach"), excursion, displacement
    return "gesture", excursion, displacement


def _stroke(
    offsets: np.ndarray, settings: ActionSettings
) -> tuple[np.ndarray, np.ndarray, bool, bool]:
    """Of a trajectory's offsets from its start ``(n, 3)``: the largest excursion, the end
    displacement, whether it comes back (within ``return_ratio``), and whether it goes out
    once (its distance passes half its largest value once: one stroke, not a wave's many)."""
    distances = np.linalg.norm(offsets, axis=1)
    farthest = int(np.argmax(distances))
    reach = float(distances[farthest])
    returns = float(distances[-1]) <= settings.return_ratio * reach
    once = len(_runs(distances >= 0.5 * reach)) == 1
    return offsets[farthest], offsets[-1], returns, once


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
    """The labelled movements of ``effectors``, the steps and the walking intervals (module
    doc)."""
    settings = settings or ActionSettings()
    times, dt = trajectories.times, trajectories.dt
    if len(times) < 8:
        raise SotseqError(f"{len(times)} frames are too few to find movements (at least 8)")
    steps = find_steps(trajectories, settings)
    walking = np.zeros(len(times), dtype=bool)
    for a, b in gait_intervals(steps, settings):
        walking[a:b] = True
    notes = [
        f"{hand}: the body names no shoulder and elbow for it, so none of its movements is "
        "called a punch"
        for hand in effectors
        if hand in HANDS and hand not in trajectories.arms
    ]
    movements = []
    for name in effectors:
        local = trajectories.local(name)
        speed = _speed(local, dt, settings)
        for a, b in movement_windows(speed, dt, settings):
            path = float(np.sum(np.linalg.norm(np.diff(local[a:b], axis=0), axis=1)))
            if path < settings.min_path:
                continue
            arm = (
                _arm_movement(
                    trajectories.points[name],
                    trajectories.arms.get(name),
                    trajectories.heading,
                    slice(a, b),
                )
                if name in HANDS
                else None
            )
            fit, path_fit = fit_points(times[a:b], local[a:b])
            label, excursion, displacement = _label(
                local[a:b],
                float(np.max(speed[a:b])),
                trajectories.rest.get(name),
                arm,
                path_fit.r2,
                settings,
            )
            if name in FEET:
                label = "step"
            elif name not in HANDS:  # the head: fitted, never a reach or a punch
                label = "gesture"
            elif np.mean(walking[a:b]) > 0.5:
                label = "arm swing"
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
                    arm_extension=(
                        None
                        if arm is None
                        else (float(arm.ratio[0]), float(np.max(arm.ratio)), float(arm.ratio[-1]))
                    ),
                )
            )
    movements.sort(key=lambda m: (m.t_start, m.effector))
    return ActionReport(
        movements=tuple(movements),
        locomotion=tuple(_intervals(walking, times)),
        duration=float(times[-1] - times[0]),
        source=trajectories.source,
        steps=tuple(steps),
        notes=tuple(notes),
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
        "steps": [
            {
                "foot": step.foot,
                "t_start": step.t_start,
                "t_end": step.t_end,
                "displacement": step.displacement.tolist(),
            }
            for step in report.steps
        ],
        "notes": list(report.notes),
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
                "arm_extension": None if m.arm_extension is None else list(m.arm_extension),
            }
            for m in report.movements
        ],
    }
