"""Motions from controllers other than the first-order strict-priority stack, with ground truth.

The recogniser is built on the velocity-resolved stack of :mod:`sotseq.simulation.controller`, whose
tasks decay as e(t) = e₀ e^{−λt}. To benchmark it on motions it was not built for, this module
simulates three other families of whole-body controllers, each recording a truth that names its
tasks and their parameters:

:class:`AccelerationStackController`
    Second-order (acceleration-resolved) strict-priority stack, as TSID and torque-level
    controllers are: ë* = −k_d ė − k_p e, so a task converges like a mass–spring–damper
    (critically damped: e(t) = e₀(1 + ωt)e^{−ωt}, ω = √k_p), not like an exponential.
:class:`WeightedIKController`
    Weighted-QP differential IK as pink, placo and mink solve it: the soft tasks trade off by
    weights instead of priorities, contacts are hard equalities and a low-weight posture
    regulariser pulls the joints toward a reference posture.
:class:`MinimumJerkController`
    Velocity-resolved stack in which a task tracks a minimum-jerk profile (the human-like reach
    of paper §V-A, Flash & Hogan 1985) with feed-forward, instead of decaying exponentially.

A schedule is a list of :class:`Phase` (start time, entries, label), as
:class:`~sotseq.simulation.controller.StackPhase` is for the first-order stack. Truth records
follow the :func:`~sotseq.simulation.controller.task_record` contract (name, kind, frame,
target, gain, priority, held) plus ``"model"`` and that model's parameters, so an evaluator
can compare the names of the non-held tasks with the recognised ones and the fitted parameters
with the true ones.

Joint limits are detected as in :mod:`sotseq.simulation.controller`: a joint that would cross
a limit (less :data:`~sotseq.simulation.controller.LIMIT_MARGIN`) within a step is locked and
the step is solved again; :attr:`GeneratedSimulation.saturated` reports it so scenarios can
reject the draw.
"""

from __future__ import annotations

import itertools
import logging
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from sotseq.errors import ControllerError
from sotseq.motion import Motion, make_motion
from sotseq.robots.model import RobotModel
from sotseq.simulation.controller import (
    SINGULAR_THRESHOLD,
    JointLimits,
    StackEntry,
    pseudo_inverse,
    task_record,
)
from sotseq.tasks import KinematicState, PostureTask, Task

logger = logging.getLogger(__name__)

HELD_FREQUENCY = 20.0  # [1/s] ω of held constraints in the second-order stack: k_p = ω², k_d = 2ω
DRIFT_STEP = 1e-6  # [s] step ε of the finite difference giving J̇q̇
TRACKING_GAIN = 20.0  # [1/s] λ of the feedback around a minimum-jerk reference


def _checked_target(task: Task, target: np.ndarray | None) -> np.ndarray | None:
    """The target as a float array of the task's target shape; None stays None if holdable."""
    if target is None:
        if not task.holdable:
            raise ControllerError(
                f"task {task.name!r} ({task.kind}) cannot hold its feature: give a target"
            )
        return None
    array = np.asarray(target, dtype=float)
    if array.shape != (task.target_dim,) or not np.all(np.isfinite(array)):
        raise ControllerError(
            f"task {task.name!r}: target must be {task.target_dim} finite values, "
            f"got shape {array.shape}"
        )
    return array


def _positive(task: Task, what: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0:
        raise ControllerError(f"task {task.name!r}: {what} must be > 0, got {value}")


@dataclass(frozen=True)
class SecondOrderEntry:
    """A task of a second-order stack: ë* = −k_d ė − k_p e.

    Attributes:
        task: the task function.
        kp: stiffness k_p [1/s²]; ω = √k_p is the natural frequency.
        kd: damping k_d [1/s]; ζ = k_d / (2√k_p), critically damped at ζ = 1.
        target: s* ``(target_dim,)``; None holds the feature where it is when the phase starts.
        held: a constraint (contact, feature kept still) rather than a task to recognise.
    """

    task: Task
    kp: float
    kd: float
    target: np.ndarray | None = None
    held: bool = False

    def __post_init__(self) -> None:
        _positive(self.task, "kp", self.kp)
        _positive(self.task, "kd", self.kd)
        object.__setattr__(self, "target", _checked_target(self.task, self.target))

    @classmethod
    def critically_damped(
        cls, task: Task, frequency: float, target: np.ndarray | None = None, held: bool = False
    ) -> SecondOrderEntry:
        """k_p = ω², k_d = 2ω for ``frequency`` ω [1/s]."""
        return cls(task, frequency**2, 2.0 * frequency, target, held)


@dataclass(frozen=True)
class WeightedEntry:
    """A task of a weighted IK: cost w‖Jq̇ + λe‖², or the hard equality Jq̇ = −λe if held.

    Attributes:
        task: the task function.
        gain: λ [1/s].
        weight: w (dimensionless, relative to the other tasks); ignored for held entries.
        target: s* ``(target_dim,)``; None holds the feature where it is when the phase starts.
        held: a hard equality (a contact) rather than a soft task.
    """

    task: Task
    gain: float
    weight: float = 1.0
    target: np.ndarray | None = None
    held: bool = False

    def __post_init__(self) -> None:
        _positive(self.task, "gain", self.gain)
        _positive(self.task, "weight", self.weight)
        object.__setattr__(self, "target", _checked_target(self.task, self.target))


@dataclass(frozen=True)
class MinimumJerkEntry:
    """A task tracking s_ref(t) = s₀ + (s* − s₀) u((t − t₀)/D), u(τ) = 10τ³ − 15τ⁴ + 6τ⁵.

    s₀ is the feature when the phase starts. The reference ė* = ṡ_ref − λ(s − s_ref) carries the
    profile's velocity as feed-forward, so a feasible task follows it to the integration error.
    Exact for tasks whose error is s − s* (positions, CoM, postures).

    Attributes:
        task: the task function (its target must be a feature value: :attr:`Task.holdable`).
        target: s* ``(target_dim,)``, where the profile ends.
        t0: [s] after the phase start when the motion begins.
        duration: D [s] of the profile.
        gain: λ [1/s] of the feedback around the reference.
    """

    task: Task
    target: np.ndarray
    t0: float
    duration: float
    gain: float = TRACKING_GAIN
    held: ClassVar[bool] = False

    def __post_init__(self) -> None:
        _positive(self.task, "duration", self.duration)
        _positive(self.task, "gain", self.gain)
        if not np.isfinite(self.t0) or self.t0 < 0:
            raise ControllerError(f"task {self.task.name!r}: t0 must be ≥ 0, got {self.t0}")
        if not self.task.holdable:
            raise ControllerError(
                f"task {self.task.name!r} ({self.task.kind}): a minimum-jerk reference needs a "
                "target that is a feature value"
            )
        object.__setattr__(self, "target", _checked_target(self.task, self.target))


@dataclass(frozen=True)
class StrokesEntry:
    """A task through a sequence of minimum-jerk strokes, superposed (Flash & Henis 1991):
    s_ref(t) = s₀ + Σᵢ (xᵢ − xᵢ₋₁) u((t − t0ᵢ)/Dᵢ), with x₋₁ = s₀ the feature when the phase
    starts, xᵢ = ``targets[i]``, t0ᵢ = ``starts[i]`` [s after the phase start] and
    Dᵢ = ``durations[i]``. Strokes that do not overlap go from rest to rest, each from where
    the last one ended; a stroke that starts before the last one ended blends into it, as a
    punch's return starts before the arm has stopped. Tracked with feed-forward as
    :class:`MinimumJerkEntry` (which is one stroke).

    Attributes:
        task: the task function (holdable: its target is a feature value).
        targets: ``(n, target_dim)`` where each stroke ends.
        starts, durations: ``(n,)`` [s], the starts in increasing order.
        gain: λ [1/s] of the feedback around the reference.
    """

    task: Task
    targets: np.ndarray
    starts: np.ndarray
    durations: np.ndarray
    gain: float = TRACKING_GAIN
    held: ClassVar[bool] = False

    def __post_init__(self) -> None:
        _positive(self.task, "gain", self.gain)
        if not self.task.holdable:
            raise ControllerError(
                f"task {self.task.name!r} ({self.task.kind}): strokes need a target that is a "
                "feature value"
            )
        targets = np.asarray(self.targets, dtype=float)
        starts = np.asarray(self.starts, dtype=float)
        durations = np.asarray(self.durations, dtype=float)
        n = len(starts)
        if n == 0 or targets.shape != (n, self.task.target_dim) or durations.shape != (n,):
            raise ControllerError(
                f"task {self.task.name!r}: strokes need n ≥ 1 targets ({self.task.target_dim} "
                "values each), starts and durations"
            )
        finite = np.all(np.isfinite(targets)) and np.all(np.isfinite(starts))
        if not finite or np.any(starts < 0) or not np.all(durations > 0):
            raise ControllerError(f"task {self.task.name!r}: stroke times must be finite, ≥ 0")
        if np.any(np.diff(starts) < 0):
            raise ControllerError(f"task {self.task.name!r}: strokes must start in time order")
        object.__setattr__(self, "targets", targets)
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "durations", durations)

    @property
    def target(self) -> np.ndarray:
        """Where the last stroke ends."""
        return np.asarray(self.targets[-1])

    def reference(self, start: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(s_ref, ṡ_ref) at ``t`` [s after the phase start] from ``start``."""
        increments = np.diff(self.targets, axis=0, prepend=np.asarray(start)[None])
        tau = np.clip((t - self.starts) / self.durations, 0.0, 1.0)
        u = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        du = 30.0 * tau**2 * (1.0 - tau) ** 2 / self.durations
        return start + u @ increments, du @ increments


Entry = SecondOrderEntry | WeightedEntry | StackEntry | MinimumJerkEntry | StrokesEntry


@dataclass(frozen=True)
class Phase:
    """Entries (highest priority first) active from ``t_start`` [s] to the next phase."""

    t_start: float
    entries: tuple[Entry, ...]
    label: str = ""


@dataclass(frozen=True)
class GeneratedSimulation:
    """A generated motion and the phases behind it (``motion.truth`` holds them as JSON).

    Attributes:
        motion: the motion; ``truth["controller"]`` names the controller that made it.
        phases: the schedule.
        targets: per phase, the resolved target s* of every entry.
        saturated: ``(T,)`` bool, a joint position limit was active while reaching that frame.
        velocity_saturated: ``(T,)`` bool, a joint velocity limit was (weighted IK only).
    """

    motion: Motion
    phases: tuple[Phase, ...]
    targets: tuple[tuple[np.ndarray, ...], ...]
    saturated: np.ndarray
    velocity_saturated: np.ndarray


def minimum_jerk(
    start: np.ndarray, target: np.ndarray, t: float, t0: float, duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """(s_ref, ṡ_ref) at time ``t`` [s] of the quintic from ``start`` at t0 to ``target``.

    u(τ) = 10τ³ − 15τ⁴ + 6τ⁵ with τ = (t − t₀)/D clamped to [0, 1] has zero velocity and
    acceleration at both ends: the minimum of ∫ jerk² (Flash & Hogan 1985).
    """
    tau = min(max((t - t0) / duration, 0.0), 1.0)
    u = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    du = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration
    return start + (target - start) * u, (target - start) * du


def solve_strict_priority(
    jacobians: list[np.ndarray],
    references: list[np.ndarray],
    projector: np.ndarray,
    initial: np.ndarray,
    threshold: float = SINGULAR_THRESHOLD,
) -> np.ndarray:
    """x ``(nv,)`` of the strict-priority recursion (paper eqs. 3–4) from x₀, P₀.

    xᵢ = xᵢ₋₁ + (JᵢPᵢ₋₁)⁺(rᵢ − Jᵢxᵢ₋₁), Pᵢ = Pᵢ₋₁ − (JᵢPᵢ₋₁)⁺JᵢPᵢ₋₁: velocities with rᵢ = ė*ᵢ,
    accelerations with rᵢ = ë*ᵢ − J̇ᵢq̇. Coordinates outside P₀'s range keep their value in x₀.
    """
    x = initial.copy()
    for jacobian, reference in zip(jacobians, references, strict=True):
        projected = jacobian @ projector
        inverse = pseudo_inverse(projected, threshold)
        x = x + inverse @ (reference - jacobian @ x)
        projector = projector - inverse @ projected
    return x


def jacobian_drifts(
    tasks: list[Task],
    targets: list[np.ndarray],
    state: KinematicState,
    velocity: np.ndarray,
    shifted: KinematicState | None = None,
    step: float = DRIFT_STEP,
) -> list[np.ndarray]:
    """J̇ᵢq̇ ``(dimᵢ,)`` of every task: (Jᵢ(q ⊕ εq̇)q̇ − Jᵢ(q)q̇)/ε.

    A finite difference along the flow works for every task kind (gaze, relative position,
    orientation errors through Jlog₃), where pinocchio's classical accelerations cover frames
    and the CoM only. ``shifted`` is a scratch state (one is made if None); ``state`` is left
    as it is.
    """
    if not np.any(velocity):
        return [np.zeros(task.dim) for task in tasks]
    shifted = shifted or KinematicState(state.robot)
    shifted.update(pin.integrate(state.robot.model, state.q, velocity * step))
    return [
        (task.jacobian(shifted, target) @ velocity - task.jacobian(state, target) @ velocity) / step
        for task, target in zip(tasks, targets, strict=True)
    ]


@dataclass
class _Active:
    """The phase being simulated, with its targets and features resolved at its start."""

    phase: Phase
    targets: list[np.ndarray]
    starts: list[np.ndarray]


class _PhasedController(ABC):
    """The schedule, integration loop and truth shared by the controllers of this module."""

    controller: ClassVar[str]  # truth["controller"]
    entry_types: ClassVar[tuple[type, ...]]

    def __init__(self, robot: RobotModel, substeps: int) -> None:
        if substeps < 1:
            raise ControllerError(f"substeps must be ≥ 1, got {substeps}")
        self.robot = robot
        self.substeps = substeps
        self.limits = JointLimits(robot)
        self._state = KinematicState(robot)

    @abstractmethod
    def _step(
        self, q: np.ndarray, v: np.ndarray, t: float, active: _Active, h: float
    ) -> tuple[np.ndarray, np.ndarray, bool, bool]:
        """(q, q̇, position limit hit, velocity limit hit) after ``h`` [s] from time ``t``."""

    @abstractmethod
    def _model_fields(
        self, entry: Any, phase: Phase, start: np.ndarray
    ) -> tuple[float, dict[str, Any]]:
        """The record's ``gain`` and the model-specific fields of an entry."""

    def _controller_fields(self) -> dict[str, Any]:
        """Controller parameters the truth records besides its name."""
        return {}

    def simulate(
        self,
        phases: list[Phase],
        duration: float,
        dt: float,
        q0: np.ndarray | None = None,
        contacts: tuple[str, ...] = (),
    ) -> GeneratedSimulation:
        """Integrate the phases from ``q0`` (at rest) over ``duration`` [s], sampling every ``dt``.

        Returns ``round(duration / dt) + 1`` frames; ``truth["segments"]`` lists, per phase that
        ran, its span, label and entries as truth records.
        """
        if not phases:
            raise ControllerError("a simulation needs at least one phase")
        starts = [p.t_start for p in phases]
        if starts[0] != 0.0 or any(b <= a for a, b in itertools.pairwise(starts)):
            raise ControllerError(f"phase start times must begin at 0 and increase: {starts}")
        if dt <= 0 or duration <= 0:
            raise ControllerError(f"dt and duration must be > 0, got {dt} and {duration}")
        for phase in phases:
            for entry in phase.entries:
                if not isinstance(entry, self.entry_types):
                    allowed = ", ".join(t.__name__ for t in self.entry_types)
                    raise ControllerError(
                        f"{type(self).__name__} takes {allowed}, got {type(entry).__name__} "
                        f"for task {entry.task.name!r}"
                    )
        robot = self.robot
        n_frames = round(duration / dt) + 1
        q = np.array(robot.reference_posture if q0 is None else q0, dtype=float)
        v = np.zeros(robot.nv)
        trajectory = np.empty((n_frames, robot.nq))
        trajectory[0] = q
        saturated = np.zeros(n_frames, dtype=bool)
        velocity_saturated = np.zeros(n_frames, dtype=bool)
        resolved: list[_Active] = []
        h = dt / self.substeps
        for k in range(1, n_frames):
            t = (k - 1) * dt
            while len(resolved) < len(phases) and phases[len(resolved)].t_start <= t + 1e-12:
                phase = phases[len(resolved)]
                state = self._state.update(q)
                features = [e.task.feature(state) for e in phase.entries]
                targets = [
                    f if e.target is None else e.target
                    for e, f in zip(phase.entries, features, strict=True)
                ]
                resolved.append(_Active(phase, targets, features))
            for i in range(self.substeps):
                q, v, hit, too_fast = self._step(q, v, t + i * h, resolved[-1], h)
                saturated[k] |= hit
                velocity_saturated[k] |= too_fast
            trajectory[k] = q
        truth = {
            "controller": self.controller,
            **self._controller_fields(),
            "segments": self._segments(resolved, dt, n_frames),
        }
        motion = make_motion(robot, trajectory, dt=dt, contacts=contacts, truth=truth)
        return GeneratedSimulation(
            motion=motion,
            phases=tuple(phases),
            targets=tuple(tuple(a.targets) for a in resolved),
            saturated=saturated,
            velocity_saturated=velocity_saturated,
        )

    def _segments(self, resolved: list[_Active], dt: float, n_frames: int) -> list[dict[str, Any]]:
        end = (n_frames - 1) * dt  # phases starting at or after the last sample never ran
        segments = []
        for i, active in enumerate(resolved):
            phase = active.phase
            records = []
            for priority, (entry, target, start) in enumerate(
                zip(phase.entries, active.targets, active.starts, strict=True)
            ):
                gain, fields = self._model_fields(entry, phase, start)
                # the first-order record supplies the shared contract (name, kind, frame…)
                record = task_record(StackEntry(entry.task, 1.0, target), priority, target)
                record.update(gain=float(gain), held=entry.held, **fields)
                records.append(record)
            segments.append(
                {
                    "t_start": float(phase.t_start),
                    "t_end": float(resolved[i + 1].phase.t_start if i + 1 < len(resolved) else end),
                    "label": phase.label,
                    "tasks": records,
                }
            )
        return segments


class AccelerationStackController(_PhasedController):
    """Second-order strict-priority stack (acceleration resolved, as TSID does kinematically).

    With q̈₀ = 0, P₀ = I (locked joints removed)::

        q̈ᵢ = q̈ᵢ₋₁ + (JᵢPᵢ₋₁)⁺ (ë*ᵢ − J̇ᵢq̇ − Jᵢq̈ᵢ₋₁),   ë*ᵢ = −k_d,ᵢ ėᵢ − k_p,ᵢ eᵢ
        Pᵢ = Pᵢ₋₁ − (JᵢPᵢ₋₁)⁺ (JᵢPᵢ₋₁)

    A task with room converges as a damped oscillator, ë + k_d ė + k_p e = 0. Velocities the
    tasks leave free would otherwise never decay (nothing commands their acceleration), so a
    last level damps them, q̈ += Pₙ(−k_v q̇), as the low-priority posture task of TSID does;
    it leaves every task's dynamics as they are.

    (q, q̇) is integrated on the manifold by the explicit midpoint rule on ``substeps``
    sub-intervals per sample, from rest. A joint that would cross its limit within a sub-step
    (plus the braking distance q̇ⱼh/2) is braked to a stop over that sub-step (its acceleration
    fixed to −q̇ⱼ/h, its column removed from P₀) and the stack is solved again.

    Args:
        robot: the robot.
        threshold: singular-value truncation of the pseudo-inverses.
        substeps: midpoint-rule integration steps per recorded sample.
        null_space_damping: k_v [1/s]; 0 leaves null-space velocities undamped.
    """

    controller = "acceleration-stack"
    entry_types = (SecondOrderEntry,)

    def __init__(
        self,
        robot: RobotModel,
        threshold: float = SINGULAR_THRESHOLD,
        substeps: int = 4,
        null_space_damping: float = 10.0,
    ) -> None:
        if not np.isfinite(null_space_damping) or null_space_damping < 0:
            raise ControllerError(f"null_space_damping must be ≥ 0, got {null_space_damping}")
        super().__init__(robot, substeps)
        self.threshold = threshold
        self.null_space_damping = null_space_damping
        self._shifted = KinematicState(robot)

    def acceleration(
        self,
        state: KinematicState,
        velocity: np.ndarray,
        entries: tuple[SecondOrderEntry, ...],
        targets: list[np.ndarray],
        step: float,
    ) -> tuple[np.ndarray, bool]:
        """q̈ ``(nv,)`` of the stack at (q, q̇) with joint limits over ``step`` [s]; True if hit."""
        tasks = [e.task for e in entries]
        jacobians = [t.jacobian(state, s) for t, s in zip(tasks, targets, strict=True)]
        drifts = jacobian_drifts(tasks, targets, state, velocity, self._shifted)
        references = [
            -e.kd * (jacobian @ velocity) - e.kp * e.task.error(state, target) - drift
            for e, jacobian, target, drift in zip(entries, jacobians, targets, drifts, strict=True)
        ]
        if self.null_space_damping > 0:
            jacobians.append(np.eye(len(velocity)))
            references.append(-self.null_space_damping * velocity)
        free = self.limits.controlled.copy()
        initial = np.zeros(len(free))
        saturated = False
        for _ in range(self.limits.count + 1):
            accel = solve_strict_priority(
                jacobians, references, np.diag(free), initial, self.threshold
            )
            accel[free == 0] = initial[free == 0]  # exactly: SVD round-off leaks ~1e-33
            # the step's displacement plus the v·h/2 a joint braked over the next step travels
            ahead = 1.5 * velocity * step + 0.5 * accel * step**2
            hit = self.limits.crossing(state.q, ahead, free)
            if not hit.any():
                break
            free[hit] = 0.0
            initial[hit] = -velocity[hit] / step
            saturated = True
        return accel, saturated

    def _step(
        self, q: np.ndarray, v: np.ndarray, t: float, active: _Active, h: float
    ) -> tuple[np.ndarray, np.ndarray, bool, bool]:
        model, state = self.robot.model, self._state
        entries: Any = active.phase.entries
        a1, hit1 = self.acceleration(state.update(q), v, entries, active.targets, h)
        v_mid = v + a1 * (h / 2)
        q_mid = pin.integrate(model, q, v * (h / 2))
        a2, hit2 = self.acceleration(state.update(q_mid), v_mid, entries, active.targets, h / 2)
        return pin.integrate(model, q, v_mid * h), v + a2 * h, hit1 or hit2, False

    def _controller_fields(self) -> dict[str, Any]:
        return {"null_space_damping": self.null_space_damping}

    def _model_fields(
        self, entry: SecondOrderEntry, phase: Phase, start: np.ndarray
    ) -> tuple[float, dict[str, Any]]:
        omega = float(np.sqrt(entry.kp))
        return omega, {
            "model": "second-order",
            "kp": float(entry.kp),
            "kd": float(entry.kd),
            "damping_ratio": float(entry.kd / (2.0 * omega)),
        }


class WeightedIKController(_PhasedController):
    """Weighted-QP differential IK with hard contacts (pink / placo / mink)::

        q̇ = argmin Σᵢ wᵢ‖Jᵢq̇ + λᵢeᵢ‖² + δ‖q̇‖²   subject to   J_c q̇ = −λ_c e_c

    where the held entries make up the equality (J_c, e_c) and a posture regulariser is an
    ordinary low-weight entry (:func:`posture_regulariser`). The equality is solved exactly:
    q̇ = q̇_c + N z with q̇_c = J_c⁺(−λ_c e_c) and N an orthonormal basis of ker J_c, and z is the
    least-squares solution of the weighted cost restricted to it, so no QP solver is needed.

    Limits are enforced by saturation, as a QP would with box constraints: a joint that would
    cross its position limit within the step is locked (q̇ⱼ = 0), one above its velocity limit is
    fixed at that limit, and the problem is solved again over the other joints (clipping the
    solution instead would break the contacts). Frames where either happened are flagged.

    Args:
        robot: the robot.
        damping: δ, the Levenberg–Marquardt regularisation (relative to task weights ~1).
        substeps: midpoint-rule integration steps per recorded sample.
        threshold: singular values of J_c below this are treated as zero.
    """

    controller = "weighted-ik"
    entry_types = (WeightedEntry,)

    def __init__(
        self,
        robot: RobotModel,
        damping: float = 1e-6,
        substeps: int = 2,
        threshold: float = SINGULAR_THRESHOLD,
    ) -> None:
        if not np.isfinite(damping) or damping < 0:
            raise ControllerError(f"damping must be ≥ 0, got {damping}")
        super().__init__(robot, substeps)
        self.damping = damping
        self.threshold = threshold

    def velocity(
        self,
        state: KinematicState,
        entries: tuple[WeightedEntry, ...],
        targets: list[np.ndarray],
        step: float,
    ) -> tuple[np.ndarray, bool, bool]:
        """q̇ ``(nv,)`` at the state, with limits over ``step`` [s]; (position, velocity) hits."""
        hard_rows, hard_refs, soft_rows, soft_refs = [], [], [], []
        for entry, target in zip(entries, targets, strict=True):
            jacobian = entry.task.jacobian(state, target)
            reference = -entry.gain * entry.task.error(state, target)
            if entry.held:
                hard_rows.append(jacobian)
                hard_refs.append(reference)
            else:
                scale = np.sqrt(entry.weight)
                soft_rows.append(scale * jacobian)
                soft_refs.append(scale * reference)
        nv = self.robot.nv
        hard = np.vstack(hard_rows) if hard_rows else np.zeros((0, nv))
        soft = np.vstack(soft_rows) if soft_rows else np.zeros((0, nv))
        hard_ref = np.concatenate(hard_refs) if hard_refs else np.zeros(0)
        soft_ref = np.concatenate(soft_refs) if soft_refs else np.zeros(0)
        free = self.limits.controlled.copy()
        fixed = np.zeros(nv)
        limited = fast = False
        for _ in range(nv + 1):
            qdot = self._solve(hard, hard_ref, soft, soft_ref, free > 0, fixed)
            hit = self.limits.crossing(state.q, qdot * step, free)
            over = (free > 0) & ~hit & (np.abs(qdot) > self.limits.velocity)
            if not (hit.any() or over.any()):
                break
            free[hit | over] = 0.0
            fixed[hit] = 0.0
            fixed[over] = np.sign(qdot[over]) * self.limits.velocity[over]
            limited |= bool(hit.any())
            fast |= bool(over.any())
        return qdot, limited, fast

    def _solve(
        self,
        hard: np.ndarray,
        hard_ref: np.ndarray,
        soft: np.ndarray,
        soft_ref: np.ndarray,
        free: np.ndarray,
        fixed: np.ndarray,
    ) -> np.ndarray:
        """The equality-constrained least squares over the ``free`` columns, others ``fixed``."""
        u, s, vt = np.linalg.svd(hard[:, free], full_matrices=True)
        rank = int(np.sum(s > self.threshold))
        rhs = hard_ref - hard @ fixed
        particular = vt[:rank].T @ ((u[:, :rank].T @ rhs) / s[:rank])
        null = vt[rank:].T
        a = soft[:, free]
        # ‖q̇_c + Nz‖² = ‖q̇_c‖² + ‖z‖² (q̇_c ⟂ ker J_c): the damping acts on z alone
        matrix = np.vstack([a @ null, np.sqrt(self.damping) * np.eye(null.shape[1])])
        residual = np.concatenate(
            [soft_ref - soft @ fixed - a @ particular, np.zeros(null.shape[1])]
        )
        z = np.linalg.lstsq(matrix, residual, rcond=None)[0]
        qdot = fixed.copy()
        qdot[free] = particular + null @ z
        return qdot

    def _step(
        self, q: np.ndarray, v: np.ndarray, t: float, active: _Active, h: float
    ) -> tuple[np.ndarray, np.ndarray, bool, bool]:
        model, state = self.robot.model, self._state
        entries: Any = active.phase.entries
        v1, hit1, fast1 = self.velocity(state.update(q), entries, active.targets, h)
        q_mid = pin.integrate(model, q, v1 * (h / 2))
        v2, hit2, fast2 = self.velocity(state.update(q_mid), entries, active.targets, h / 2)
        return pin.integrate(model, q, v2 * h), v2, hit1 or hit2, fast1 or fast2

    def _controller_fields(self) -> dict[str, Any]:
        return {"damping": self.damping}

    def _model_fields(
        self, entry: WeightedEntry, phase: Phase, start: np.ndarray
    ) -> tuple[float, dict[str, Any]]:
        # a held entry is a hard equality: it has no weight (JSON null)
        return entry.gain, {"model": "weighted", "weight": None if entry.held else entry.weight}


def posture_regulariser(
    task: Task, gain: float, weight: float, reference: np.ndarray | None = None
) -> WeightedEntry:
    """The low-weight entry w_p‖q̇ₐ + λ_p(q − q_ref)ₐ‖² on the task's (actuated) joints.

    ``task`` is the candidate library's ``posture`` task, so the truth record carries the name
    and feature that identification reports; ``reference`` ``(nq,)`` defaults to the robot's
    reference posture.
    """
    if not isinstance(task, PostureTask):
        raise ControllerError(f"a posture regulariser needs a posture task, got {task!r}")
    robot = task.robot
    posture = robot.reference_posture if reference is None else np.asarray(reference, float)
    return WeightedEntry(task, gain, weight, target=posture[task.idx_q])


class MinimumJerkController(_PhasedController):
    """Velocity-resolved strict-priority stack in which tasks may track minimum-jerk profiles.

    A :class:`~sotseq.simulation.controller.StackEntry` has ė* = −λe as in
    :mod:`sotseq.simulation.controller`; a
    :class:`MinimumJerkEntry` (or :class:`StrokesEntry`, a sequence of them) has
    ė* = ṡ_ref(t) − λ(s − s_ref(t)). Integration (midpoint rule,
    references at the sub-step times) and joint-limit locking are those of the velocity stack.

    Args:
        robot: the robot.
        threshold: singular-value truncation of the pseudo-inverses.
        substeps: midpoint-rule integration steps per recorded sample.
    """

    controller = "minimum-jerk-stack"
    entry_types = (StackEntry, MinimumJerkEntry, StrokesEntry)

    def __init__(
        self,
        robot: RobotModel,
        threshold: float = SINGULAR_THRESHOLD,
        substeps: int = 2,
        velocity_limits: bool = False,
    ) -> None:
        super().__init__(robot, substeps)
        self.threshold = threshold
        self.velocity_limits = velocity_limits
        # max q̇ / limit asked for at each solve of the last simulation (velocity_limits)
        self.speeds: list[float] = []

    def simulate(
        self,
        phases: list[Phase],
        duration: float,
        dt: float,
        q0: np.ndarray | None = None,
        contacts: tuple[str, ...] = (),
    ) -> GeneratedSimulation:
        """As :meth:`_PhasedController.simulate`; :attr:`speeds` restart with it."""
        self.speeds = []
        return super().simulate(phases, duration, dt, q0, contacts)

    def velocity(
        self,
        state: KinematicState,
        t: float,
        active: _Active,
        step: float,
        origin: np.ndarray | None = None,
    ) -> tuple[np.ndarray, bool, bool]:
        """q̇ ``(nv,)`` at the state and time ``t`` [s], with the position limits checked over
        ``step`` [s] from ``origin`` (default: the state's q); (q̇, position limit hit,
        velocity limit hit). With ``velocity_limits``, a q̇ that would take a joint faster
        than its limit is scaled down as a whole until none is: the stack slows down along
        its own direction, its contacts (J q̇ = 0) kept, rather than one joint being fixed
        against the others."""
        jacobians, references = [], []
        for entry, target, start in zip(
            active.phase.entries, active.targets, active.starts, strict=True
        ):
            if isinstance(entry, MinimumJerkEntry):
                t0 = active.phase.t_start + entry.t0
                target, feedforward = minimum_jerk(start, target, t, t0, entry.duration)
                reference = feedforward - entry.gain * entry.task.error(state, target)
            elif isinstance(entry, StrokesEntry):
                target, feedforward = entry.reference(start, t - active.phase.t_start)
                reference = feedforward - entry.gain * entry.task.error(state, target)
            elif isinstance(entry, StackEntry):
                reference = -entry.gain * entry.task.error(state, target)
            else:  # simulate() admits no other entry type
                raise ControllerError(f"unexpected entry {entry!r}")
            jacobians.append(entry.task.jacobian(state, target))
            references.append(reference)
        free = self.limits.controlled.copy()
        limited = False
        q = state.q if origin is None else origin
        for _ in range(self.limits.count + 1):
            qdot = solve_strict_priority(
                jacobians, references, np.diag(free), np.zeros(len(free)), self.threshold
            )
            qdot[free == 0] = 0.0  # exactly: SVD round-off leaks ~1e-33
            hit = self.limits.crossing(q, qdot * step, free)
            if not hit.any():
                break
            free[hit] = 0.0
            limited = True
        if not self.velocity_limits:
            return qdot, limited, False
        speed = float(np.max(np.abs(qdot) / self.limits.velocity))
        self.speeds.append(speed)
        if speed > 1.0:
            qdot = qdot / speed
        return qdot, limited, speed > 1.0

    def _step(
        self, q: np.ndarray, v: np.ndarray, t: float, active: _Active, h: float
    ) -> tuple[np.ndarray, np.ndarray, bool, bool]:
        model, state = self.robot.model, self._state
        v1, hit1, fast1 = self.velocity(state.update(q), t, active, h)
        q_mid = pin.integrate(model, q, v1 * (h / 2))
        # the step taken is v2·h from q: check the limits over it
        v2, hit2, fast2 = self.velocity(state.update(q_mid), t + h / 2, active, h, origin=q)
        return pin.integrate(model, q, v2 * h), v2, hit1 or hit2, fast1 or fast2

    def _model_fields(
        self, entry: StackEntry | MinimumJerkEntry | StrokesEntry, phase: Phase, start: np.ndarray
    ) -> tuple[float, dict[str, Any]]:
        if isinstance(entry, StackEntry):
            return entry.gain, {"model": "first-order"}
        if isinstance(entry, StrokesEntry):
            return 0.0, {
                "model": "minimum-jerk-strokes",
                "strokes": [
                    {
                        "t0": float(phase.t_start + a),
                        "duration": float(d),
                        "target": list(map(float, x)),
                    }
                    for a, d, x in zip(entry.starts, entry.durations, entry.targets, strict=True)
                ],
                "tracking_gain": float(entry.gain),
            }
        # no exponential gain describes the profile (JSON has no NaN): gain 0 and its parameters
        return 0.0, {
            "model": "minimum-jerk",
            "t0": float(phase.t_start + entry.t0),
            "duration": float(entry.duration),
            "start": [float(x) for x in start],
            "tracking_gain": float(entry.gain),
        }
