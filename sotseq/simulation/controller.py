"""Strict-priority stack-of-tasks controller (velocity resolved), the forward half of sotseq.

Tasks are resolved in order of priority (paper eq. 3)::

    q̇₀ = 0,  P₀ = I
    q̇ᵢ = q̇ᵢ₋₁ + (JᵢPᵢ₋₁)⁺ (ė*ᵢ − Jᵢ q̇ᵢ₋₁),   ė*ᵢ = −λᵢ eᵢ
    Pᵢ = Pᵢ₋₁ − (JᵢPᵢ₋₁)⁺ (JᵢPᵢ₋₁)                               (paper eq. 4)

so a reached task converges as eᵢ(t) = eᵢ(0) e^{−λᵢ t} as long as higher tasks leave it room.
The pseudo-inverse truncates singular values below :data:`SINGULAR_THRESHOLD` (absolute, in the
units of the Jacobian: m/rad or rad/rad), which is how a lower task loses the directions a
higher one took instead of being amplified near algorithmic singularities.

Joint limits are the top-priority constraint, handled by saturation: a joint that would cross
its limit (less :data:`LIMIT_MARGIN`) within the integration step is locked (its column removed
from P₀) and the stack is solved again, as velocity-resolved SoT implementations do. Scenarios
reject draws in which a limit became active, so their tasks follow the exponential model.

The motion is integrated on the configuration manifold (``pinocchio.integrate``: the free-flyer
quaternion stays unit) with the explicit midpoint rule on ``substeps`` sub-intervals of every
recorded sample, so that held contacts drift by far less than a micrometre.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg

from sotseq.errors import ControllerError
from sotseq.motion import Motion, make_motion
from sotseq.robots.model import RobotModel
from sotseq.tasks import FrameTask, KinematicState, RelativePositionTask, Task

logger = logging.getLogger(__name__)

SINGULAR_THRESHOLD = 1e-4
LIMIT_MARGIN = 1e-3  # [rad] kept between a joint and its limit


@dataclass(frozen=True)
class StackEntry:
    """One task of a stack with its control parameters.

    Attributes:
        task: the task function.
        gain: λ [1/s] of the exponential reference ė* = −λe.
        target: s* ``(target_dim,)``; None holds the feature where it is when the phase starts
            (for tasks whose target is a feature value, :attr:`Task.holdable`).
        held: a constraint (contact, feature kept still) rather than a task to recognise.
    """

    task: Task
    gain: float
    target: np.ndarray | None = None
    held: bool = False

    def __post_init__(self) -> None:
        if not np.isfinite(self.gain) or self.gain <= 0:
            raise ControllerError(f"task {self.task.name!r}: gain must be > 0, got {self.gain}")
        if self.target is not None:
            target = np.asarray(self.target, dtype=float)
            if target.shape != (self.task.target_dim,):
                raise ControllerError(
                    f"task {self.task.name!r}: target must have {self.task.target_dim} "
                    f"values, got shape {target.shape}"
                )
            if not np.all(np.isfinite(target)):
                raise ControllerError(f"task {self.task.name!r}: target must be finite")
            object.__setattr__(self, "target", target)
        elif not self.task.holdable:
            raise ControllerError(
                f"task {self.task.name!r} ({self.task.kind}) cannot hold its feature: give a target"
            )


@dataclass(frozen=True)
class StackPhase:
    """A stack of tasks (highest priority first) active from ``t_start`` [s] to the next phase."""

    t_start: float
    entries: tuple[StackEntry, ...]
    label: str = ""


def pseudo_inverse(matrix: np.ndarray, threshold: float = SINGULAR_THRESHOLD) -> np.ndarray:
    """Moore–Penrose pseudo-inverse truncating singular values below ``threshold``.

    Raises:
        ControllerError: the matrix is not finite (the simulation diverged).
    """
    try:
        u, s, vt = np.linalg.svd(matrix, full_matrices=False)
    except np.linalg.LinAlgError:  # LAPACK's divide and conquer failed: the plain QR sweep
        if not np.all(np.isfinite(matrix)):
            raise ControllerError("the stack's Jacobians are not finite: it diverged") from None
        u, s, vt = scipy.linalg.svd(matrix, full_matrices=False, lapack_driver="gesvd")
    keep = s > threshold
    return (vt[keep].T / s[keep]) @ u[:, keep].T


def stack_velocity(
    state: KinematicState,
    tasks: list[Task],
    targets: list[np.ndarray],
    gains: np.ndarray,
    threshold: float = SINGULAR_THRESHOLD,
    free: np.ndarray | None = None,
) -> np.ndarray:
    """q̇ ``(nv,)`` of the strict-priority stack at the state (paper eqs. 3–4).

    ``free`` ``(nv,)`` of 0/1 restricts the motion to those velocity coordinates (P₀ = diag).
    """
    nv = state.robot.nv
    qdot = np.zeros(nv)
    projector = np.eye(nv) if free is None else np.diag(free.astype(float))
    for task, target, gain in zip(tasks, targets, gains, strict=True):
        jacobian = task.jacobian(state, target)
        reference = -gain * task.error(state, target)
        projected = jacobian @ projector
        inverse = pseudo_inverse(projected, threshold)
        qdot = qdot + inverse @ (reference - jacobian @ qdot)
        projector = projector - inverse @ projected
    return qdot


class JointLimits:
    """Position and velocity limits of a robot's bounded joints, and which joints move.

    Attributes:
        controlled: ``(nv,)`` 1 for velocity coordinates a controller moves, 0 for locked joints.
        velocity: ``(nv,)`` [rad/s] velocity limit (inf for the root and unbounded joints).
    """

    def __init__(self, robot: RobotModel) -> None:
        model = robot.model
        joints = [model.joints[model.getJointId(n)] for n in robot.joint_names]
        lower = np.array([model.lowerPositionLimit[j.idx_q] for j in joints])
        upper = np.array([model.upperPositionLimit[j.idx_q] for j in joints])
        bounded = (lower > -1e10) & (upper < 1e10) & (upper > lower)
        self._idx_q = np.array([j.idx_q for j in joints])[bounded]
        self._idx_v = np.array([j.idx_v for j in joints])[bounded]
        self._lower = lower[bounded] + LIMIT_MARGIN
        self._upper = upper[bounded] - LIMIT_MARGIN
        self.controlled = np.ones(robot.nv)
        for name in robot.locked_joints:
            self.controlled[model.joints[model.getJointId(name)].idx_v] = 0.0
        self.velocity = np.full(robot.nv, np.inf)
        for joint in joints:
            limit = float(model.velocityLimit[joint.idx_v])
            if 0 < limit < 1e10:
                self.velocity[joint.idx_v] = limit

    @property
    def count(self) -> int:
        """Number of position-bounded joints."""
        return len(self._idx_v)

    def crossing(self, q: np.ndarray, displacement: np.ndarray, free: np.ndarray) -> np.ndarray:
        """``(nv,)`` bool: free joints that ``displacement`` ``(nv,)`` carries across a limit."""
        now = q[self._idx_q]
        ahead = now + displacement[self._idx_v]
        hit = (free[self._idx_v] > 0) & (
            ((ahead < self._lower) & (ahead < now)) | ((ahead > self._upper) & (ahead > now))
        )
        mask = np.zeros(len(free), dtype=bool)
        mask[self._idx_v[hit]] = True
        return mask


def task_record(entry: StackEntry, priority: int, target: np.ndarray) -> dict[str, Any]:
    """The ground-truth description of a stack entry (motion-file ``truth`` contract)."""
    task = entry.task
    record: dict[str, Any] = {
        "name": task.name,
        "kind": task.kind,
        "frame": task.frame if isinstance(task, FrameTask) else None,
        "target": [float(x) for x in target],
        "gain": float(entry.gain),
        "priority": priority,
        "held": entry.held,
    }
    if isinstance(task, RelativePositionTask):
        record["other_frame"] = task.other_frame
    return record


@dataclass(frozen=True)
class Simulation:
    """A generated motion and the stacks behind it (``motion.truth`` holds them as JSON)."""

    motion: Motion
    phases: tuple[StackPhase, ...]
    targets: tuple[tuple[np.ndarray, ...], ...]
    saturated: np.ndarray  # (T,) bool: a joint limit was active while reaching that frame


class StackOfTasksController:
    """Simulates a sequence of stacks of tasks on a robot.

    Args:
        robot: the robot.
        threshold: singular-value truncation of the pseudo-inverses.
        substeps: midpoint-rule integration steps per recorded sample.
    """

    def __init__(
        self, robot: RobotModel, threshold: float = SINGULAR_THRESHOLD, substeps: int = 2
    ) -> None:
        if substeps < 1:
            raise ControllerError(f"substeps must be ≥ 1, got {substeps}")
        self.robot = robot
        self.threshold = threshold
        self.substeps = substeps
        self.limits = JointLimits(robot)

    def velocity(
        self,
        state: KinematicState,
        tasks: list[Task],
        targets: list[np.ndarray],
        gains: np.ndarray,
        step: float,
    ) -> tuple[np.ndarray, bool]:
        """q̇ of the stack with joint limits saturated over ``step`` [s]; True if any was."""
        free = self.limits.controlled.copy()
        saturated = False
        for _ in range(self.limits.count + 1):
            qdot = stack_velocity(state, tasks, targets, gains, self.threshold, free)
            hit = self.limits.crossing(state.q, qdot * step, free)
            if not hit.any():
                return qdot, saturated
            free[hit] = 0.0
            saturated = True
        return qdot, saturated

    def simulate(
        self,
        phases: list[StackPhase],
        duration: float,
        dt: float,
        q0: np.ndarray | None = None,
        contacts: tuple[str, ...] = (),
    ) -> Simulation:
        """Integrate the phases from ``q0`` over ``duration`` [s], recording every ``dt`` [s].

        Returns the motion (``round(duration / dt) + 1`` frames) whose ``truth`` lists, per
        phase, its time span, label and tasks with their resolved targets and gains.
        """
        if not phases:
            raise ControllerError("a simulation needs at least one stack phase")
        starts = [p.t_start for p in phases]
        if starts[0] != 0.0 or any(b <= a for a, b in itertools.pairwise(starts)):
            raise ControllerError(f"phase start times must begin at 0 and increase: {starts}")
        if dt <= 0 or duration <= 0:
            raise ControllerError(f"dt and duration must be > 0, got {dt} and {duration}")
        robot, model = self.robot, self.robot.model
        n_frames = round(duration / dt) + 1
        q = np.array(robot.reference_posture if q0 is None else q0, dtype=float)
        state = KinematicState(robot)
        trajectory = np.empty((n_frames, robot.nq))
        trajectory[0] = q
        phase_index = -1
        resolved: list[tuple[np.ndarray, ...]] = []
        tasks: list[Task] = []
        targets: list[np.ndarray] = []
        gains = np.zeros(0)
        saturated = np.zeros(n_frames, dtype=bool)
        h = dt / self.substeps
        for k in range(1, n_frames):
            t = (k - 1) * dt
            while phase_index + 1 < len(phases) and phases[phase_index + 1].t_start <= t + 1e-12:
                phase_index += 1
                phase = phases[phase_index]
                state.update(q)
                tasks = [e.task for e in phase.entries]
                targets = [
                    e.target if e.target is not None else e.task.feature(state)
                    for e in phase.entries
                ]
                gains = np.array([e.gain for e in phase.entries])
                resolved.append(tuple(targets))
            for _ in range(self.substeps):
                v1, hit1 = self.velocity(state.update(q), tasks, targets, gains, h)
                q_mid = pin.integrate(model, q, v1 * (h / 2))
                v2, hit2 = self.velocity(
                    state.update(q_mid), tasks, targets, gains, h
                )  # v2·h is the step
                q = pin.integrate(model, q, v2 * h)
                saturated[k] |= hit1 or hit2
            trajectory[k] = q
        end = (n_frames - 1) * dt  # phases starting at or after the last sample never ran
        segments = []
        for i, phase_targets in enumerate(resolved):
            phase = phases[i]
            t_end = phases[i + 1].t_start if i + 1 < len(resolved) else end
            segments.append(
                {
                    "t_start": float(phase.t_start),
                    "t_end": float(t_end),
                    "label": phase.label,
                    "tasks": [
                        task_record(e, p, tgt)
                        for p, (e, tgt) in enumerate(zip(phase.entries, phase_targets, strict=True))
                    ],
                }
            )
        motion = make_motion(
            robot, trajectory, dt=dt, contacts=contacts, truth={"segments": segments}
        )
        return Simulation(
            motion=motion, phases=tuple(phases), targets=tuple(resolved), saturated=saturated
        )
