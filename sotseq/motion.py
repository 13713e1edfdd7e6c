"""Motions: a joint trajectory of a robot, validated and mapped to pinocchio order.

A :class:`Motion` always holds ``q`` as ``(T, nq)`` in the model's order, sampled uniformly
every ``dt`` seconds. :func:`make_motion` is the one gate every reader (files, CLI, service)
goes through: it checks shapes and values, maps another joint order (``joint_names``), fills a
missing free-flyer root for fixed-base recordings, resamples jittery timestamps onto a uniform
grid and normalises the root quaternion.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sotseq.errors import MotionError, MotionTooLongError, UnknownJointError
from sotseq.robots.model import RobotModel

logger = logging.getLogger(__name__)

MOTION_SCHEMA = "sotseq/motion/v1"
QUATERNION_TOLERANCE = 1e-2  # |‖quat‖ − 1| above this is an error, below it is normalised
TIMESTAMP_JITTER = 1e-3  # relative spread of timestamp steps tolerated without resampling
DT_RANGE = (1e-5, 1.0)  # [s] sampling periods accepted: 100 kHz to 1 Hz
MAX_TIMESTAMP = 1e11  # [s] |t| beyond this is no clock (Unix time is ~1.8e9 s)
MAX_RESAMPLING_GROWTH = 4  # the uniform grid may hold at most this many times the frames given
JOINT_LIMIT_MARGIN = (
    4 * np.pi
)  # [rad or m] joint values beyond two turns outside limits are refused
MAX_ROOT_TRANSLATION = 1e4  # [m] a free-flyer root farther from the origin is no motion of ours


@dataclass(frozen=True, eq=False)
class Motion:
    """A validated joint trajectory.

    Attributes:
        robot: the robot's registry name (or URDF path) the trajectory belongs to.
        q: ``(T, nq)`` configurations in pinocchio order (free-flyer root first).
        dt: sampling period [s].
        joint_names: the robot's non-root joint names, the order of ``q[:, root_nq:]``.
        contacts: candidate names known to be in contact (held) during the motion.
        truth: ground truth of a generated motion (``{"segments": [...]}``), if any.
    """

    robot: str
    q: np.ndarray
    dt: float
    joint_names: tuple[str, ...]
    contacts: tuple[str, ...] = ()
    truth: dict[str, Any] | None = field(default=None)

    @property
    def n_frames(self) -> int:
        return int(self.q.shape[0])

    @property
    def duration(self) -> float:
        """[s] from the first to the last sample."""
        return (self.n_frames - 1) * self.dt

    @property
    def times(self) -> np.ndarray:
        """``(T,)`` sample times [s] from 0."""
        return np.arange(self.n_frames) * self.dt


def _check_timing(
    n_frames: int, dt: float | None, timestamps: Sequence[float] | np.ndarray | None
) -> tuple[float, np.ndarray | None]:
    """The uniform step, and the timestamps if they need resampling onto it."""
    if timestamps is None:
        if dt is None:
            raise MotionError("a motion needs 'dt' or 'timestamps'")
        try:
            step = float(dt)
        except (TypeError, ValueError):
            raise MotionError(f"dt must be a number of seconds, got {dt!r}") from None
        return _checked_step(step, "dt"), None
    stamps = np.asarray(timestamps, dtype=float)
    if stamps.ndim != 1 or stamps.shape[0] != n_frames:
        raise MotionError(
            f"timestamps must be a list of {n_frames} times (one per frame), got shape "
            f"{stamps.shape}"
        )
    if not np.all(np.isfinite(stamps)):
        raise MotionError("timestamps contain NaN or infinite values")
    if np.max(np.abs(stamps)) > MAX_TIMESTAMP:
        raise MotionError(f"timestamps must be within ±{MAX_TIMESTAMP:g} s")
    steps = np.diff(stamps)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0))
        raise MotionError(
            f"timestamps must increase strictly; frame {bad + 1} is at {stamps[bad + 1]} s "
            f"after {stamps[bad]} s"
        )
    step = _checked_step(float(np.median(steps)), "the median timestamp step")
    if np.max(np.abs(steps - step)) <= TIMESTAMP_JITTER * step:
        return step, None
    return step, stamps


def _checked_step(step: float, what: str) -> float:
    low, high = DT_RANGE
    if not (np.isfinite(step) and low <= step <= high):
        raise MotionError(f"{what} must be a sampling period in [{low:g}, {high:g}] s, got {step}")
    return step


def _resampled_frames(stamps: np.ndarray, step: float, max_frames: int | None) -> int:
    """How many frames the uniform grid over ``stamps`` holds; refused when it would explode.

    A few frames with one long gap ([0, 0.001, 0.002, 300] s) would become 300 000 frames:
    the grid may hold at most :data:`MAX_RESAMPLING_GROWTH` times the frames given, and no
    more than ``max_frames`` — the limit applies to the motion that will be computed.
    """
    count = int(np.floor((stamps[-1] - stamps[0]) / step + 1e-9)) + 1
    if count > MAX_RESAMPLING_GROWTH * len(stamps):
        gap = int(np.argmax(np.diff(stamps)))
        span = stamps[gap + 1] - stamps[gap]
        raise MotionError(
            f"timestamps have a gap of {span:.6g} s after frame {gap} ({span / step:.3g} median "
            f"steps): resampling {len(stamps)} frames onto a uniform {step:.4g} s grid would "
            f"give {count}"
        )
    if max_frames is not None and count > max_frames:
        raise MotionTooLongError(
            f"motion resampled onto a uniform {step:.4g} s grid has {count} frames; the limit is "
            f"{max_frames}"
        )
    return count


def _resample(q: np.ndarray, stamps: np.ndarray, step: float, count: int) -> np.ndarray:
    grid = stamps[0] + np.arange(count) * step
    logger.info("resampling %d jittery frames onto a uniform %.4g s grid", len(stamps), step)
    return np.column_stack([np.interp(grid, stamps, column) for column in q.T])


def _map_columns(robot: RobotModel, q: np.ndarray, joint_names: Sequence[str] | None) -> np.ndarray:
    """Reorder and complete ``q`` columns into the model's ``(T, nq)`` layout."""
    n_joints = robot.nq - robot.root_nq
    width = q.shape[1]
    if joint_names is None:
        if width == robot.nq:
            return q
        if robot.has_free_flyer and width == n_joints:
            root = np.broadcast_to(robot.reference_posture[:7], (q.shape[0], 7))
            return np.hstack([root, q])
        expected = f"{robot.nq}" + (f" (or {n_joints} without the root)" if robot.root_nq else "")
        raise MotionError(
            f"q has {width} columns but robot {robot.name!r} has nq = {expected}; "
            "pass joint_names to map another joint order"
        )
    names = [str(n) for n in joint_names]
    known = robot.joint_names
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UnknownJointError(unknown[0], known)
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise MotionError(f"joint_names lists {duplicated} more than once")
    missing = [n for n in known if n not in names]
    if missing:
        raise MotionError(
            f"joint_names lacks {len(missing)} of robot {robot.name!r}'s joints: "
            f"{', '.join(missing[:8])}{' …' if len(missing) > 8 else ''}"
        )
    has_root = width == len(names) + robot.root_nq
    if not has_root and width != len(names):
        raise MotionError(
            f"q has {width} columns but joint_names has {len(names)} names"
            + (f" (+{robot.root_nq} root coordinates)" if robot.root_nq else "")
        )
    joints = q[:, robot.root_nq :] if has_root else q
    order = [names.index(n) for n in known]
    if has_root:
        root = q[:, : robot.root_nq]
    else:
        root = np.broadcast_to(
            robot.reference_posture[: robot.root_nq], (q.shape[0], robot.root_nq)
        )
    return np.hstack([root, joints[:, order]])


def _check_ranges(robot: RobotModel, q: np.ndarray) -> None:
    """Refuse joint values no robot reaches: beyond two turns outside the model's limits.

    Bounded joints may sit up to :data:`JOINT_LIMIT_MARGIN` outside their limits (encoder
    offsets, unwrapped angles, retargeting); unbounded coordinates (a continuous joint, the
    free-flyer root) within :data:`MAX_ROOT_TRANSLATION`. Finite but absurd values (1e308)
    would otherwise reach the numerics and fail there without a reason.
    """
    model = robot.model
    lower = np.asarray(model.lowerPositionLimit, dtype=float)
    upper = np.asarray(model.upperPositionLimit, dtype=float)
    bounded = (np.abs(lower) < 1e10) & (np.abs(upper) < 1e10) & (lower <= upper)
    low = np.where(bounded, lower - JOINT_LIMIT_MARGIN, -MAX_ROOT_TRANSLATION)
    high = np.where(bounded, upper + JOINT_LIMIT_MARGIN, MAX_ROOT_TRANSLATION)
    outside = (q < low) | (q > high)
    if not np.any(outside):
        return
    row, col = (int(i) for i in np.argwhere(outside)[0])
    names = [n for n in model.names[1:] for _ in range(model.joints[model.getJointId(n)].nq)]
    joint = names[col] if col < len(names) else f"column {col}"
    reason = "two turns beyond the joint limits" if bounded[col] else "no plausible position"
    raise MotionError(
        f"q[{row}, {col}] = {q[row, col]:.6g} ({joint}) is outside "
        f"[{low[col]:.6g}, {high[col]:.6g}]: {reason}"
    )


def _normalise_root(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    if not robot.has_free_flyer:
        return q
    norms = np.linalg.norm(q[:, 3:7], axis=1)
    worst = int(np.argmax(np.abs(norms - 1.0)))
    if abs(norms[worst] - 1.0) > QUATERNION_TOLERANCE:
        raise MotionError(
            f"root quaternion (q[:, 3:7], order qx qy qz qw) has norm {norms[worst]:.4g} at "
            f"frame {worst}; expected 1"
        )
    q = q.copy()
    q[:, 3:7] /= norms[:, None]
    return q


def make_motion(
    robot: RobotModel,
    q: Any,
    dt: float | None = None,
    timestamps: Sequence[float] | np.ndarray | None = None,
    joint_names: Sequence[str] | None = None,
    contacts: Sequence[str] = (),
    truth: dict[str, Any] | None = None,
    max_frames: int | None = None,
) -> Motion:
    """Validate a joint trajectory and return it as a :class:`Motion` in pinocchio order.

    Args:
        robot: the robot the trajectory belongs to.
        q: ``(T, width)`` joint values [rad, m]; width is ``nq``, ``nq − 7`` (fixed-base, root
            filled from the reference posture), or given by ``joint_names``.
        dt: sampling period [s]; or ``timestamps`` ``(T,)`` [s], strictly increasing.
        joint_names: the joint order of the non-root columns of ``q``.
        contacts: candidate names held in contact.
        truth: ground truth to carry along.
        max_frames: reject longer motions (the service's limit), counted after resampling.

    Raises:
        MotionError: the message says which check failed: shapes, NaN, joint values beyond
            two turns outside the limits, a period outside :data:`DT_RANGE`, timestamps whose
            gaps would multiply the frames on resampling.
        MotionTooLongError: more than ``max_frames`` frames, before or after resampling.
        UnknownJointError: ``joint_names`` contains a joint the robot does not have.
    """
    try:
        array = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MotionError(f"q must be a numeric (T, nq) array: {exc}") from None
    if array.size == 0:
        raise MotionError("the motion is empty: q has no values")
    if array.ndim != 2:
        raise MotionError(f"q must be a 2-D (T, nq) array, got shape {array.shape}")
    if array.shape[0] < 2:
        raise MotionError(f"a motion needs at least 2 frames, got {array.shape[0]}")
    if max_frames is not None and array.shape[0] > max_frames:
        raise MotionTooLongError(f"motion has {array.shape[0]} frames; the limit is {max_frames}")
    if not np.all(np.isfinite(array)):
        row, col = np.argwhere(~np.isfinite(array))[0]
        raise MotionError(f"q contains NaN or infinite values (first at frame {row}, column {col})")
    step, jittery = _check_timing(array.shape[0], dt, timestamps)
    full = _map_columns(robot, array, joint_names)
    _check_ranges(robot, full)
    if jittery is not None:
        full = _resample(full, jittery, step, _resampled_frames(jittery, step, max_frames))
    full = _normalise_root(robot, full)
    return Motion(
        robot=robot.source,
        q=full,
        dt=step,
        joint_names=tuple(robot.joint_names),
        contacts=tuple(contacts),
        truth=truth,
    )
