"""Retargeting a motion-capture recording onto a robot model by inverse kinematics.

A *skeleton map* (JSON data, ``sotseq/skeleton-map/v1``) pairs recording joints with model
frames. Defaults ship for the Bandai Namco, CMU (3dsmax-friendly conversion) and Mixamo
skeletons (``sotseq/data/skeletons``); the first whose joints a recording has is used.

Retargeting, all in sotseq's world (Z up):

1. **Scale.** Actor and model differ in size, so the recording is scaled by the least-squares
   ratio of the model's bone lengths to the recording's (over mapped joints and their nearest
   mapped ancestor).
2. **First frame.** The model's reference posture is turned about the vertical and moved so
   that its mapped frames best match the first frame's (2-D Procrustes), then solved.
3. **Every frame**, warm-started from the previous one: damped Gauss–Newton on
   Σ‖p_i(q) − s·x_i‖² (frame positions p_i from pinocchio, their Jacobians in the world
   frame), steps taken on the configuration manifold and joint limits enforced by projection.
   Joints no mapped point observes (wrist roll, ankles without toes) keep their last value.

The result is a :class:`~sotseq.motion.Motion` of the model that ``identify`` and ``segment``
accept, with the residual joint-position error reported per joint.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from sotseq.data import DATA_DIR
from sotseq.errors import SotseqError, UnknownNameError
from sotseq.human.bvh import Recording
from sotseq.io.files import read_json
from sotseq.motion import Motion, make_motion
from sotseq.robots.model import RobotModel

SKELETON_MAP_SCHEMA = "sotseq/skeleton-map/v1"
SKELETONS_DIR = DATA_DIR / "skeletons"
FIRST_FRAME_ITERATIONS = 200
FRAME_ITERATIONS = 30
STEP_TOLERANCE = 1e-6  # [rad, m] Gauss–Newton stops when the step is this small
DAMPING = 1e-4  # [m²] Levenberg damping of the normal equations


class SkeletonMapError(SotseqError):
    """A skeleton map is malformed, or does not fit the recording or the model."""


class UnknownSkeletonMapError(UnknownNameError, SkeletonMapError):
    what = "skeleton map"


@dataclass(frozen=True)
class SkeletonMap:
    """Recording joint → model frame pairs.

    Attributes:
        name: the map's name (``bandai-namco``…).
        joints: recording joint name → model frame name, in file order.
        robot: the model the frames belong to.
        effectors: body point → recording joint, for identification straight on the
            recording (hands, feet, ``root``, ``left_hip`` and ``right_hip``; see
            :func:`sotseq.human.actions.trajectories_from_recording`).
    """

    name: str
    joints: dict[str, str]
    robot: str = "human"
    description: str = ""
    effectors: dict[str, str] = field(default_factory=dict)

    @classmethod
    def from_json(cls, document: Any, source: str = "") -> SkeletonMap:
        where = f" in {source}" if source else ""
        if not isinstance(document, dict):
            raise SkeletonMapError(f"a skeleton map must be a JSON object{where}")
        schema = document.get("schema", SKELETON_MAP_SCHEMA)
        if schema != SKELETON_MAP_SCHEMA:
            raise SkeletonMapError(
                f"unsupported skeleton map schema {schema!r}{where}; "
                f"expected {SKELETON_MAP_SCHEMA!r}"
            )
        joints = document.get("joints")
        if (
            not isinstance(joints, dict)
            or len(joints) < 3
            or not all(isinstance(k, str) and isinstance(v, str) for k, v in joints.items())
        ):
            raise SkeletonMapError(
                f"a skeleton map needs 'joints': an object of at least 3 "
                f"recording-joint → model-frame names{where}"
            )
        if len(set(joints.values())) != len(joints):
            raise SkeletonMapError(f"two recording joints map to the same model frame{where}")
        effectors = document.get("effectors", {})
        if not isinstance(effectors, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in effectors.items()
        ):
            raise SkeletonMapError(
                f"'effectors' must be an object of body-point → recording-joint names{where}"
            )
        return cls(
            name=str(document.get("name", Path(source).stem if source else "custom")),
            joints=dict(joints),
            robot=str(document.get("robot", "human")),
            description=str(document.get("description", "")),
            effectors=dict(effectors),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "schema": SKELETON_MAP_SCHEMA,
            "name": self.name,
            "description": self.description,
            "robot": self.robot,
            "joints": dict(self.joints),
            "effectors": dict(self.effectors),
        }

    def missing(self, recording: Recording) -> list[str]:
        """Joints the map names (mapped or effectors) that the recording does not have."""
        names = dict.fromkeys([*self.joints, *self.effectors.values()])
        return [name for name in names if name not in recording.joint_names]


def load_skeleton_map(path: str | os.PathLike[str]) -> SkeletonMap:
    """Read a skeleton map file. Raises :class:`SkeletonMapError`."""
    document = read_json(path, "skeleton map", SkeletonMapError)
    return SkeletonMap.from_json(document, source=str(path))


def default_skeleton_maps() -> list[SkeletonMap]:
    """The shipped maps, by name."""
    return [load_skeleton_map(p) for p in sorted(SKELETONS_DIR.glob("*.json"))]


def skeleton_map_named(name: str) -> SkeletonMap:
    """The shipped map called ``name``. Raises :class:`UnknownSkeletonMapError`."""
    maps = {m.name: m for m in default_skeleton_maps()}
    if name not in maps:
        raise UnknownSkeletonMapError(name, maps)
    return maps[name]


def resolve_skeleton_map(name_or_path: str | os.PathLike[str]) -> SkeletonMap:
    """A map file, or a shipped map by name (a name without ``.json``)."""
    text = str(name_or_path)
    if text.endswith(".json") or Path(text).is_file():
        return load_skeleton_map(text)
    return skeleton_map_named(text)


def choose_skeleton_map(recording: Recording, skeleton: SkeletonMap | None = None) -> SkeletonMap:
    """``skeleton`` checked against the recording, or the first shipped map that fits it.

    Raises:
        SkeletonMapError: the recording lacks joints of the given map, or fits no shipped map.
    """
    if skeleton is not None:
        missing = skeleton.missing(recording)
        if missing:
            raise SkeletonMapError(
                f"{recording.source} lacks the mapped joints {', '.join(missing)} "
                f"(skeleton map {skeleton.name!r}); it has: {', '.join(recording.joint_names)}"
            )
        return skeleton
    maps = default_skeleton_maps()
    for candidate in maps:
        if not candidate.missing(recording):
            return candidate
    raise SkeletonMapError(
        f"{recording.source}: its skeleton ({', '.join(recording.joint_names[:8])}, …) matches "
        f"no shipped skeleton map ({', '.join(m.name for m in maps)}); pass --skeleton-map"
    )


@dataclass(frozen=True)
class Retargeting:
    """A retargeted recording.

    Attributes:
        motion: the model's motion, one frame per recording frame.
        skeleton: the map used.
        scale: recording → model size ratio applied to the positions.
        errors: ``(frames, mapped joints)`` distance [m] between each model frame and its
            scaled recording joint.
    """

    motion: Motion
    skeleton: SkeletonMap
    scale: float
    errors: np.ndarray

    @property
    def mean_error(self) -> float:
        """[m] mean joint-position error over frames and mapped joints."""
        return float(np.mean(self.errors))

    @property
    def max_error(self) -> float:
        return float(np.max(self.errors))

    def joint_errors(self) -> dict[str, float]:
        """[m] mean error of each mapped joint."""
        return {
            name: float(e)
            for name, e in zip(self.skeleton.joints, self.errors.mean(axis=0), strict=True)
        }

    def report(self) -> dict[str, Any]:
        return {
            "skeleton_map": self.skeleton.name,
            "frames": self.motion.n_frames,
            "dt": self.motion.dt,
            "scale": self.scale,
            "mean_error_m": self.mean_error,
            "max_error_m": self.max_error,
            "joint_errors_m": self.joint_errors(),
        }


class _Solver:
    """Damped Gauss–Newton on mapped frame positions, on the configuration manifold."""

    def __init__(self, robot: RobotModel, frames: list[int]) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.create_data()
        self.frames = frames
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.lower[: robot.root_nq] = -np.inf
        self.upper[: robot.root_nq] = np.inf

    def positions(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[f].translation for f in self.frames])

    def solve(self, q: np.ndarray, targets: np.ndarray, iterations: int) -> np.ndarray:
        model, data = self.model, self.data
        rows = np.empty((3 * len(self.frames), self.robot.nv))
        for _ in range(iterations):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            residual = np.concatenate(
                [data.oMf[f].translation - t for f, t in zip(self.frames, targets, strict=True)]
            )
            for k, frame in enumerate(self.frames):
                rows[3 * k : 3 * k + 3] = pin.getFrameJacobian(
                    model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
                )[:3]
            normal = rows.T @ rows
            normal[np.diag_indices_from(normal)] += DAMPING
            step = -np.linalg.solve(normal, rows.T @ residual)
            q = np.clip(pin.integrate(model, q, step), self.lower, self.upper)
            if np.max(np.abs(step)) < STEP_TOLERANCE:
                break
        return q


def _bone_scale(
    recording: Recording, skeleton: SkeletonMap, model_positions: Mapping[str, np.ndarray]
) -> float:
    """Least-squares ratio of model to recording bone lengths (mapped joint to mapped ancestor)."""
    index = {name: i for i, name in enumerate(recording.joint_names)}
    model_lengths, recording_lengths = [], []
    for joint in skeleton.joints:
        parent = recording.parents[index[joint]]
        while parent >= 0 and recording.joint_names[parent] not in skeleton.joints:
            parent = recording.parents[parent]
        if parent < 0:
            continue
        ancestor = recording.joint_names[parent]
        bone = recording.positions[:, index[joint]] - recording.positions[:, parent]
        recording_lengths.append(float(np.median(np.linalg.norm(bone, axis=1))))
        model_lengths.append(
            float(np.linalg.norm(model_positions[joint] - model_positions[ancestor]))
        )
    r, m = np.array(recording_lengths), np.array(model_lengths)
    if r.size == 0 or float(r @ r) <= 0:
        raise SkeletonMapError(f"skeleton map {skeleton.name!r} gives no bone to scale by")
    return float(m @ r / (r @ r))


def _initial_root(robot: RobotModel, model_points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Reference posture turned about z and moved to best match ``targets`` (2-D Procrustes)."""
    a = model_points - model_points.mean(axis=0)
    b = targets - targets.mean(axis=0)
    cross = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    dot = float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    turn = pin.rpy.rpyToMatrix(0.0, 0.0, float(np.arctan2(cross, dot)))
    q = robot.reference_posture.copy()
    root = pin.XYZQUATToSE3(q[:7])
    centre = model_points.mean(axis=0)
    translation = turn @ (root.translation - centre) + targets.mean(axis=0)
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3(turn @ root.rotation, translation))
    return q


def retarget(
    recording: Recording, robot: RobotModel, skeleton: SkeletonMap | None = None
) -> Retargeting:
    """Put a recording on ``robot`` by inverse kinematics on the mapped joint positions.

    Raises:
        SkeletonMapError: see :func:`choose_skeleton_map`; a mapped frame the model lacks.
    """
    skeleton = choose_skeleton_map(recording, skeleton)
    if not robot.has_free_flyer:
        raise SkeletonMapError(f"retargeting needs a free-flyer model; {robot.name} is fixed")
    missing = [f for f in skeleton.joints.values() if not robot.model.existFrame(f)]
    if missing:
        raise SkeletonMapError(
            f"skeleton map {skeleton.name!r} names frames {robot.name} does not have: "
            f"{', '.join(missing)}"
        )
    frames = [robot.frame_id(f) for f in skeleton.joints.values()]
    solver = _Solver(robot, frames)
    reference = solver.positions(robot.reference_posture)
    scale = _bone_scale(recording, skeleton, dict(zip(skeleton.joints, reference, strict=True)))
    columns = [recording.joint_names.index(name) for name in skeleton.joints]
    targets = recording.positions[:, columns] * scale
    q = _initial_root(robot, reference, targets[0])
    q = solver.solve(q, targets[0], FIRST_FRAME_ITERATIONS)
    trajectory = np.empty((recording.n_frames, robot.nq))
    errors = np.empty((recording.n_frames, len(frames)))
    for frame in range(recording.n_frames):
        if frame:
            q = solver.solve(q, targets[frame], FRAME_ITERATIONS)
        trajectory[frame] = q
        errors[frame] = np.linalg.norm(solver.positions(q) - targets[frame], axis=1)
    motion = make_motion(robot, trajectory, dt=recording.frame_time)
    return Retargeting(motion=motion, skeleton=skeleton, scale=scale, errors=errors)
