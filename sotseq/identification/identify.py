"""Task identification: the stack of tasks behind a motion (paper §III, the reverse step).

Given q(t), :func:`identify_stack`

1. estimates q̇ with a Savitzky–Golay filter on the manifold (:mod:`sotseq.identification.velocity`);
2. runs one kinematics sweep: every candidate's feature and Jacobian at every frame, stacked
   into ``(T, m, nv)`` arrays that every later step reuses (:mod:`sotseq.robots.kinematics`);
3. puts the known contacts and the *held* features in the projector from the start. A feature
   is held when it stays still although the joints that move it move: the displacement it
   shows is a small fraction of the displacement its joints would give it without cancelling
   (a CoM kept in place while the legs compensate an arm). Without these the projected motion
   never vanishes;
4. loops (§III-A): among the candidates that still show motion in the current null space,
   selects the one whose feature trajectory the task model fits best, pushes it on the stack
   and projects its Jacobian out, P ← P − (JP)⁺(JP) (eq. 4, batched over time);
5. stops when the remaining motion is insignificant. Significance is measured on the projected
   displacement D(t) = ∫₀ᵗ P q̇ dτ, compared with (a) the same quantity for synthetic noise of
   the estimated level pushed through the same filter and projector (the noise floor) and
   (b) a fraction of the motion before any selection. This is what tells a controlled left hand
   from a left hand dragged along by the chest (§III-B): after projecting out the right hand,
   only the controlled one leaves motion;
6. reports each selected task's fitted parameters (target, gain) and the remaining-motion ratio
   after every selection (the curve of Fig. 7).

Fits are made on each candidate's *observed* feature trajectory, which for an achieved task of a
strict-priority stack is exponential whatever its rank, rather than on its projected motion
(which for a lower task mixes its own decay with the higher tasks'). The null-space projection
decides which candidates are still needed, the fit decides which of them comes first.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

from sotseq.errors import MotionError, SotseqError, UnknownTaskError
from sotseq.identification.task_models import (
    TASK_MODELS,
    GazeExponentialModel,
    TaskFit,
    TaskModel,
)
from sotseq.identification.velocity import POLYORDER, VelocityEstimate, estimate_velocity
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.kinematics import KinematicsSweep, sweep_kinematics
from sotseq.robots.model import RobotModel, load_robot
from sotseq.tasks import FrameTask, GazeTask, RelativePositionTask, Task
from sotseq.tasks.gaze_task import batched_gaze_jacobian

logger = logging.getLogger(__name__)

STACK_SCHEMA = "sotseq/stack/v1"
MIN_FRAMES = 10  # fewer frames cannot show a decay, whatever the filter


AUTO_MODEL = "auto"
EXPLAINED_ENOUGH = 0.05  # an exponential stack leaving less of the motion than this is kept
FIT_SHARE_FLOOR = 0.5  # a stack whose tasks fit worse than this explains nothing


@dataclass(frozen=True)
class IdentificationSettings:
    """Thresholds of identification; all are relative (to the motion or to the noise floor).

    Attributes:
        window: velocity filter window [s].
        noise_std: joint noise σ [rad], or None to estimate it from the data.
        noise_factor: remaining motion must exceed this many times the noise floor.
        relative_threshold: ... and this fraction of the motion before any selection.
        held_ratio: a feature is held when its displacement is below this fraction of the
            displacement its joints would give it.
        model_tolerance: fit residual accepted beyond the noise, as a fraction of the
            feature's motion (a task model is a model).
        max_fit_chi: a candidate whose fit residual exceeds this many expected residuals
            (noise and model tolerance) is not selected: the motion it leaves stays
            unexplained.
        min_fit_snr: a candidate whose (free) motion is below this many times its noise
            cannot show whether the model fits, and is not selected on it.
        min_fit_r2: nor is one whose model explains less of its trajectory than this.
        noise_draws: synthetic noise sequences used to estimate the floor.
        decimate: run the projections on every k-th frame, k = filter window / 5 (the
            filtered velocity has nothing faster); fits always use every frame.
        rcond: relative singular-value cut-off of the batched pseudo-inverses.
        model: the task model: ``auto`` chooses one per window among :data:`TASK_MODELS`
            (exponential, second-order, minimum-jerk; see :func:`identify_window`), or one of
            them by name.
        seed: seed of the noise-floor draws.
    """

    window: float = 0.1
    noise_std: float | None = None
    noise_factor: float = 3.0
    relative_threshold: float = 0.02
    held_ratio: float = 0.02
    model_tolerance: float = 0.01
    max_fit_chi: float = 5.0
    min_fit_snr: float = 10.0
    min_fit_r2: float = 0.9
    noise_draws: int = 4
    decimate: bool = True
    rcond: float = 1e-4
    model: str = "auto"
    seed: int = 0


@dataclass(frozen=True)
class RecognisedTask:
    """One task of a recognised stack.

    Attributes:
        name, kind, frame, other_frame: the candidate (frames None where not applicable).
        priority: selection order, 0 first.
        target: s* in the candidate's feature coordinates (for gaze the fitted point [m]
            whose depth along ``target_direction`` only the head's translation reveals).
        gain: λ [1/s].
        model: the task model that fitted it.
        residual_rms: fit residual [feature units]; r2: its coefficient of determination.
        explained: share of the motion (energy of P q̇) its selection removed.
        confidence: in [0, 1], from the fit quality.
        alternatives: candidates equivalent to it under the constraints (same null space).
        target_direction: for gaze, the unit direction of the target from the head.
        parameters: the model's named parameters (second-order: kp, kd, zeta; minimum-jerk:
            t0…t3 [s], K1…K3); empty for the exponential, whose gain says it all.
    """

    name: str
    kind: str
    frame: str | None
    other_frame: str | None
    priority: int
    target: np.ndarray
    gain: float
    model: str
    residual_rms: float
    r2: float
    explained: float
    confidence: float
    alternatives: tuple[str, ...] = ()
    target_direction: np.ndarray | None = None
    parameters: dict[str, float] = field(default_factory=dict)
    fit: TaskFit | None = field(default=None, repr=False, compare=False)

    @property
    def law(self) -> str:
        """The fitted convergence law in a few words (λ, PD gains, or minimum-jerk timing)."""
        if self.model == "second-order":
            return f"PD kp={self.parameters['kp']:.1f} kd={self.parameters['kd']:.1f}"
        if self.model == "minimum-jerk":
            duration = sum(self.parameters[k] for k in ("t1", "t2", "t3"))
            return f"min-jerk from {self.parameters['t0']:.2f} s over {duration:.2f} s"
        return f"λ={self.gain:.2f}/s"


@dataclass(frozen=True)
class HeldConstraint:
    """A constraint put in the projector before selection: a contact or a held feature.

    ``value`` is the feature's mean over the window; ``ratio`` the held test statistic
    (observed / attainable displacement; nan for given contacts).
    """

    name: str
    kind: str
    reason: str  # "contact" | "held"
    value: np.ndarray
    ratio: float


@dataclass(frozen=True)
class Stack:
    """The recognised stack of tasks of a motion (or of a window of it).

    Attributes:
        robot: the robot.
        tasks: recognised tasks in selection order.
        constraints: contacts and held features used from the start.
        remaining_ratio: ``(len(tasks) + 1,)`` energy of P q̇ after the constraints and after
            each selection, over the energy after the constraints (paper Fig. 7).
        unexplained: significance of the motion left at the end, as a fraction of that before
            any selection (projected displacement; 0 when everything is explained).
        confidence: in [0, 1]: 1 − unexplained, times the weakest task's confidence.
        noise_std: joint noise σ [rad] used.
        t_start, t_end: the window [s].
        projected_norms: ``(len(tasks) + 2, T')`` ‖P q̇‖(t) before any projection, after the
            constraints and after each selection (paper Figs. 3 and 7), at ``projection_times``.
        times: ``(T,)`` [s] of the window's frames.
        projection_times: ``(T',)`` [s], the frames the projections run on.
        velocity: the velocity estimate (not serialised).
        sweep: the kinematics sweep (not serialised).
    """

    robot: str
    tasks: tuple[RecognisedTask, ...]
    constraints: tuple[HeldConstraint, ...]
    remaining_ratio: np.ndarray
    unexplained: float
    confidence: float
    noise_std: float
    t_start: float
    t_end: float
    projected_norms: np.ndarray = field(repr=False)
    times: np.ndarray = field(repr=False)
    projection_times: np.ndarray = field(repr=False)
    velocity: VelocityEstimate | None = field(default=None, repr=False, compare=False)
    sweep: KinematicsSweep | None = field(default=None, repr=False, compare=False)

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.tasks]

    def task(self, name: str) -> RecognisedTask:
        for recognised in self.tasks:
            if recognised.name == name:
                return recognised
        raise UnknownTaskError(name, self.names)


@dataclass
class IdentificationContext:
    """The per-motion arrays identification works on (one sweep, reused by every window).

    ``features[name]`` ``(T, f)``, ``jacobians[name]`` ``(T, f, nv)`` of the smoothed motion;
    ``velocity`` the estimate; ``noise`` ``(draws, T, nv)`` filtered synthetic velocity noise.
    """

    robot: RobotModel
    library: CandidateLibrary
    motion: Motion
    velocity: VelocityEstimate
    sweep: KinematicsSweep
    noise: np.ndarray
    settings: IdentificationSettings

    @property
    def dt(self) -> float:
        return self.motion.dt


def _noise_velocities(
    robot: RobotModel, velocity: VelocityEstimate, n_frames: int, settings: IdentificationSettings
) -> np.ndarray:
    """Synthetic joint noise of the estimated σ through the same derivative filter."""
    draws = max(settings.noise_draws, 1)
    noise = np.zeros((draws, n_frames, robot.nv))
    if velocity.noise_std <= 0:
        return noise
    rng = np.random.default_rng(settings.seed)
    white = rng.normal(0.0, velocity.noise_std, (draws, n_frames, robot.nv - robot.root_nv))
    if velocity.window:
        filtered = savgol_filter(
            white, velocity.window, POLYORDER, deriv=1, delta=1.0, axis=1, mode="interp"
        )
    else:
        filtered = np.gradient(white, axis=1)
    noise[:, :, robot.root_nv :] = filtered
    return noise  # per sample; divide by dt for [rad/s]


def prepare_identification(
    motion: Motion,
    candidates: CandidateLibrary | None = None,
    settings: IdentificationSettings | None = None,
) -> IdentificationContext:
    """Velocity estimate and kinematics sweep of a motion, done once for any number of windows."""
    settings = settings or IdentificationSettings()
    if settings.model not in TASK_MODELS and settings.model != AUTO_MODEL:
        known = sorted([*TASK_MODELS, AUTO_MODEL])
        raise SotseqError(f"unknown task model {settings.model!r}; known: {known}")
    robot = load_robot(motion.robot)
    library = candidates if candidates is not None else load_candidates(robot)
    velocity = estimate_velocity(robot, motion, settings.window, settings.noise_std)
    sweep = sweep_kinematics(robot, motion, library, q=velocity.q)
    noise = _noise_velocities(robot, velocity, motion.n_frames, settings) / motion.dt
    return IdentificationContext(robot, library, motion, velocity, sweep, noise, settings)


def _projector_update(projector: np.ndarray, jacobian: np.ndarray, rcond: float) -> np.ndarray:
    """P − (JP)⁺(JP), batched over time: ``(T, nv, nv)``.

    With A = JP (few rows), (A)⁺A = Aᵀ(AAᵀ)⁺A; the small Gram matrix AAᵀ is inverted through
    its eigen-decomposition, dropping eigenvalues below rcond² times the largest (the same
    cut as singular values below rcond times the largest).
    """
    projected = jacobian @ projector
    gram = projected @ np.swapaxes(projected, -1, -2)
    values, vectors = np.linalg.eigh(gram)
    cut = (rcond**2) * np.max(values, axis=-1, keepdims=True)
    inverse = np.where(
        values > np.maximum(cut, 1e-300), 1.0 / np.where(values > 0, values, 1.0), 0.0
    )
    gram_pinv = (vectors * inverse[..., None, :]) @ np.swapaxes(vectors, -1, -2)
    return projector - np.swapaxes(projected, -1, -2) @ gram_pinv @ projected


def _displacement(velocity: np.ndarray, dt: float) -> np.ndarray:
    """∫₀ᵗ v dτ with the trapezoidal rule: ``(..., T, n)`` → same shape."""
    steps = 0.5 * (velocity[..., 1:, :] + velocity[..., :-1, :]) * dt
    zero = np.zeros_like(velocity[..., :1, :])
    return np.concatenate([zero, np.cumsum(steps, axis=-2)], axis=-2)


def _significance(velocity: np.ndarray, dt: float) -> np.ndarray:
    """RMS over time of ‖∫ v‖: ``(..., T, n)`` → ``(...)``."""
    displacement = _displacement(velocity, dt)
    return np.sqrt(np.mean(np.sum(displacement * displacement, axis=-1), axis=-1))


def _gaze_chart(values: np.ndarray) -> np.ndarray:
    """Tan-angles (d·e₁, d·e₂)/(d·e₀) of unit directions ``(T, 3)`` about the final one."""
    e0 = values[-1] / np.linalg.norm(values[-1])
    helper = np.array([0.0, 0.0, 1.0]) if abs(e0[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, e0)
    e1 /= np.linalg.norm(e1)
    local = values @ np.vstack([e0, e1, np.cross(e0, e1)]).T
    return local[:, 1:] / local[:, :1]


def _gram(rows: np.ndarray) -> np.ndarray:
    """Σₜ AₜAₜᵀ ``(f, f)`` of stacked matrices ``(T, f, n)``, as one BLAS product."""
    flat = np.swapaxes(rows, 0, 1).reshape(rows.shape[1], -1)
    return flat @ flat.T


def _free_directions(remaining: np.ndarray, gram0: np.ndarray, keep: float) -> np.ndarray:
    """Orthonormal task-space directions ``(f, k)`` a candidate still moves the robot along.

    ``remaining`` is its Jacobian projected by the current projector ``(T, f, nv)`` and
    ``gram0`` the Gram matrix Σₜ (JP_c)(JP_c)ᵀ under the constraints alone; a direction is
    kept when its mobility Σₜ ‖uᵀJP‖² is at least ``keep`` times what it was under the
    constraints (after com_xy is selected, the com keeps only z).
    """
    values, vectors = np.linalg.eigh(_gram(remaining))
    before = np.einsum("fk,fg,gk->k", vectors, gram0, vectors)
    return vectors[:, values > keep * np.maximum(before, 1e-300)]


class _Selection:
    """State of the selection loop over one window ``[start, stop)`` of a context."""

    def __init__(self, context: IdentificationContext, start: int, stop: int, model: str) -> None:
        self.context = context
        self.window = slice(start, stop)
        stride = max(1, context.velocity.window // 5) if context.settings.decimate else 1
        self.coarse = slice(start, stop, stride)
        self.dt = context.dt * stride
        self.qdot = context.velocity.qdot[self.coarse]
        self.noise = context.noise[:, self.coarse]
        self.times = context.sweep.times[self.window]
        self.coarse_times = context.sweep.times[self.coarse]
        self.settings = context.settings
        self.model: TaskModel = TASK_MODELS[model]
        self._fits: dict[tuple[str, int], TaskFit] = {}
        self._grams: dict[str, np.ndarray] = {}

    def jacobian(self, name: str) -> np.ndarray:
        """The feature Jacobian on the (decimated) frames the projections run on."""
        return self.context.sweep.jacobians[name][self.coarse]

    def feature(self, name: str) -> np.ndarray:
        return self.context.sweep.features[name][self.window]

    def fit(self, name: str, directions: np.ndarray | None = None) -> TaskFit:
        """The task model fitted to the candidate's observed trajectory.

        With ``directions`` ``(f, k)``, only the trajectory's components along them are fitted:
        the part of the candidate not yet explained by the selected tasks.
        """
        task = self.context.library[name]
        partial = directions is not None and directions.shape[1] < task.feature_dim
        key = (name, directions.shape[1] if partial and directions is not None else -1)
        if partial and directions is not None:
            if isinstance(task, GazeTask):
                key = (name, -1)  # the image-plane model has no partial form
            else:
                return self.model.fit(self.times, self.feature(name) @ directions)
        if key not in self._fits:
            values = self.feature(name)
            if isinstance(task, GazeTask):
                first = TASK_MODELS["exponential"].fit(self.times, _gaze_chart(values))
                extras = self.context.sweep.extras[name]
                fit = GazeExponentialModel().fit(
                    self.times,
                    extras["origin"][self.window],
                    extras["rotation"][self.window],
                    first.gain,
                )
            else:
                fit = self.model.fit(self.times, values)
            self._fits[key] = fit
        return self._fits[key]

    def keep(self, name: str, fit: TaskFit) -> None:
        """Report ``fit`` for ``name`` (a fit made elsewhere, e.g. the posture regulariser's)."""
        self._fits[(name, -1)] = fit

    def control_jacobian(self, name: str) -> np.ndarray:
        """The Jacobian projected out once ``name`` is selected: its error's at the fitted
        target (differs from the feature's only for gaze, whose error depends on the target)."""
        task = self.context.library[name]
        if not isinstance(task, GazeTask):
            return self.jacobian(name)
        extras = self.context.sweep.extras[name]
        return batched_gaze_jacobian(
            self.fit(name).target,
            extras["origin"][self.coarse],
            extras["rotation"][self.coarse],
            extras["local_jacobian"][self.coarse],
        )

    def feature_noise(self, name: str, directions: np.ndarray | None = None) -> float:
        """RMS noise [feature units] the smoothed joint noise leaves on a feature coordinate."""
        if name not in self._grams:
            jacobian = self.jacobian(name)
            self._grams[name] = _gram(jacobian) / len(jacobian)
        gram = self._grams[name]
        if directions is not None and not isinstance(self.context.library[name], GazeTask):
            gram = directions.T @ gram @ directions
        sigma = self.context.velocity.position_noise_std
        return float(sigma * np.sqrt(np.trace(gram) / len(gram)))

    def chi(self, fit: TaskFit, noise: float) -> float:
        """Fit residual over the residual expected from noise and the model tolerance."""
        expected = np.hypot(noise, self.settings.model_tolerance * fit.amplitude_rms)
        return float(fit.residual_rms / expected) if expected > 0 else float("inf")

    def held(self, name: str) -> tuple[bool, float]:
        """Whether the feature is held: still although the joints that move it move.

        Still: its displacement is within the noise (``noise_factor`` times the noise it
        would show), or below ``held_ratio`` of Σⱼ |Jᵢⱼ| |Δqⱼ| — the displacement its joints
        would give it if their effects did not cancel — which must itself stand out of the
        noise. Returns (held, observed / attainable displacement).
        """
        jacobian = self.jacobian(name)
        feature = self.context.sweep.features[name][self.coarse]
        displacement = self.context.velocity.displacement[self.coarse]
        attainable = np.einsum(
            "tfv,tv->tf", np.abs(jacobian), np.abs(displacement - displacement[0])
        )
        observed = feature - feature[0]
        reach = float(np.sqrt(np.mean(np.sum(attainable * attainable, axis=-1))))
        shown = float(np.sqrt(np.mean(np.sum(observed * observed, axis=-1))))
        floor = self.settings.noise_factor * self.feature_noise(name) * np.sqrt(feature.shape[1])
        if reach <= 0 or reach <= 3.0 * floor:
            return False, float("nan")
        ratio = shown / reach
        return shown <= floor or ratio < self.settings.held_ratio, ratio


def _stack_json_task(task: RecognisedTask) -> dict[str, Any]:
    document: dict[str, Any] = {
        "name": task.name,
        "kind": task.kind,
        "frame": task.frame,
        "priority": task.priority,
        "target": [float(x) for x in task.target],
        "gain": float(task.gain),
        "model": task.model,
        "residual_rms": float(task.residual_rms),
        "r2": float(task.r2),
        "explained": float(task.explained),
        "confidence": float(task.confidence),
        "alternatives": list(task.alternatives),
        "parameters": {k: float(v) for k, v in task.parameters.items()},
    }
    if task.other_frame is not None:
        document["other_frame"] = task.other_frame
    if task.target_direction is not None:
        document["target_direction"] = [float(x) for x in task.target_direction]
    return document


def stack_to_json(stack: Stack) -> dict[str, Any]:
    """The Stack as JSON (``schema: sotseq/stack/v1``)."""
    return {
        "schema": STACK_SCHEMA,
        "robot": stack.robot,
        "t_start": stack.t_start,
        "t_end": stack.t_end,
        "tasks": [_stack_json_task(t) for t in stack.tasks],
        "constraints": [
            {
                "name": c.name,
                "kind": c.kind,
                "reason": c.reason,
                "value": [float(x) for x in c.value],
            }
            for c in stack.constraints
        ],
        "remaining_ratio": [float(x) for x in stack.remaining_ratio],
        "unexplained": float(stack.unexplained),
        "confidence": float(stack.confidence),
        "noise_std": float(stack.noise_std),
    }


def _energy(velocity: np.ndarray, dt: float) -> float:
    return float(np.sum(velocity * velocity) * dt)


def _projected_out(inner: np.ndarray, projector: np.ndarray) -> bool:
    """Whether ``inner`` P is negligible next to ``inner`` (its rows are explained by P's past)."""
    num = np.linalg.norm(inner @ projector, axis=(-2, -1))
    den = np.linalg.norm(inner, axis=(-2, -1))
    mask = den > 1e-12
    return bool(mask.any() and np.mean(num[mask] / den[mask]) < 1e-3)


def _per_candidate_significance(
    velocities: np.ndarray, offsets: np.ndarray, dt: float
) -> np.ndarray:
    """RMS over time of ‖∫ v‖ per candidate block of rows: ``(..., T, Σf)`` → ``(..., n)``."""
    displacement = _displacement(velocities, dt)
    squared = np.add.reduceat(displacement * displacement, offsets[:-1], axis=-1)
    return np.sqrt(np.mean(squared, axis=-2))


@dataclass
class _Candidate:
    """What one round of the loop measured for one candidate."""

    name: str
    shown: float
    fit: TaskFit
    chi: float
    snr: float
    directions: np.ndarray


def _posture_regulariser(
    selection: _Selection, name: str, projector: np.ndarray, noise: np.ndarray
) -> _Candidate | None:
    """A posture task below the others, q̇ ∋ −λ (q − q_ref), fitted in the velocity domain.

    A regulariser (weighted IK's low-weight posture, a stack's last level) acts in what the
    tasks above leave free, which turns as the robot moves: its joint trajectories are not a
    decay along fixed directions, but with Q(t) the projector onto the joint directions still
    free (Q = SP(SP)⁺, S the posture Jacobian, P the current null-space projector),

        Q S q̇ = −λ Q S q + Q (λ q_ref)

    holds at every frame, linear in (λ, λ q_ref): one least-squares solve over the window.
    Its residual is compared with the same projection of the noise, like any candidate's.
    """
    settings = selection.context.settings
    jacobian = selection.jacobian(name)  # (T, m, nv), constant for a posture
    values = selection.context.sweep.features[name][selection.coarse]  # (T, m)
    # Q = SP(SP)⁺ projects onto the range of SP, which is that of SPSᵀ (P is a symmetric
    # projector): an eigendecomposition of an m × m matrix instead of a pseudo-inverse
    gram = jacobian @ projector @ np.swapaxes(jacobian, -1, -2)
    eigenvalues, vectors = np.linalg.eigh(gram)
    kept = eigenvalues > settings.rcond * np.maximum(eigenvalues[:, -1:], 1e-300)
    vectors = vectors * kept[:, None, :]
    range_ = vectors @ np.swapaxes(vectors, -1, -2)  # Q (T, m, m)
    if selection.model.name == "second-order":
        return _second_order_regulariser(selection, name, range_, jacobian, values, noise)
    observed = (range_ @ (jacobian @ selection.qdot[..., None]))[..., 0]  # (T, m)
    m = observed.shape[1]
    design = np.concatenate([-(range_ @ values[..., None]), range_], axis=-1)  # (T, m, 1 + m)
    if not (np.all(np.isfinite(design)) and np.all(np.isfinite(observed))):
        return None
    try:
        coefficients, *_ = np.linalg.lstsq(design.reshape(-1, 1 + m), observed.ravel(), None)
    except np.linalg.LinAlgError:  # no regulariser can be told from this window
        return None
    gain = float(coefficients[0])
    if not gain > 0:
        return None
    shown_noise = range_[:, None] @ (jacobian[:, None] @ np.moveaxis(noise, -1, 1)[..., None])
    return _regulariser_candidate(
        selection, name, observed, design @ coefficients, shown_noise, gain,
        coefficients[1:] / gain, values[0], coefficients, {},
    )  # fmt: skip


def _second_order_regulariser(
    selection: _Selection,
    name: str,
    range_: np.ndarray,
    jacobian: np.ndarray,
    values: np.ndarray,
    noise: np.ndarray,
) -> _Candidate | None:
    """The regulariser of an acceleration-resolved stack (TSID's posture, or its null-space
    damping, kp = 0): Q S q̈ = −kp Q S q − kd Q S q̇ + Q (kp q_ref), linear in (kp, kd,
    kp q_ref); accelerations are the derivative of the filtered velocity. The velocity
    regressor carries noise, so kd comes out low (errors in variables: 22 % on pd-reach);
    correcting with the noise draws overshot (a spurious kp), so it is not done."""
    dt = selection.dt
    qddot = np.gradient(selection.qdot, dt, axis=0)
    observed = (range_ @ (jacobian @ qddot[..., None]))[..., 0]  # (T, m)
    speed = (range_ @ (jacobian @ selection.qdot[..., None]))[..., 0]
    m = observed.shape[1]
    design = np.concatenate(
        [-(range_ @ values[..., None]), -speed[..., None], range_], axis=-1
    )  # (T, m, 2 + m)
    if not (np.all(np.isfinite(design)) and np.all(np.isfinite(observed))):
        return None
    try:
        coefficients, *_ = np.linalg.lstsq(design.reshape(-1, 2 + m), observed.ravel(), None)
        kp, kd = float(coefficients[0]), float(coefficients[1])
        if kp < 0:  # no stiffness: pure damping, q̈ = −kd q̇ where the tasks leave room
            design = -speed[..., None]
            coefficients, *_ = np.linalg.lstsq(design.reshape(-1, 1), observed.ravel(), None)
            kp, kd = 0.0, float(coefficients[0])
    except np.linalg.LinAlgError:
        return None
    if not kd > 0:
        return None
    accelerations = np.moveaxis(np.gradient(noise, dt, axis=0), -1, 0)  # (draws, T, nv)
    shown_noise = range_ @ (jacobian @ accelerations[..., None])
    target = coefficients[2:] / kp if kp > 0 else values[-1]
    return _regulariser_candidate(
        selection, name, observed, design @ coefficients, shown_noise, kd, target, values[0],
        coefficients, {"kp": kp, "kd": kd},
    )  # fmt: skip


def _regulariser_candidate(
    selection: _Selection,
    name: str,
    observed: np.ndarray,
    predicted: np.ndarray,
    shown_noise: np.ndarray,
    gain: float,
    target: np.ndarray,
    start: np.ndarray,
    coefficients: np.ndarray,
    details: dict[str, float],
) -> _Candidate | None:
    """A fitted regulariser law as a candidate: its residual ``observed − predicted``
    ``(T, m)`` against the noise the same projection shows, like any candidate's."""
    residual = observed - predicted
    centred = observed - observed.mean(axis=0)
    total, cost = float(np.sum(centred * centred)), float(np.sum(residual * residual))
    if total <= 0:
        return None
    noise_rms = float(np.sqrt(np.mean(shown_noise**2)))
    amplitude = float(np.sqrt(total / observed.size))
    residual_rms = float(np.sqrt(cost / observed.size))
    expected = np.hypot(noise_rms, selection.context.settings.model_tolerance * amplitude)
    chi = residual_rms / expected if expected > 0 else float("inf")
    fit = TaskFit(
        model="posture-regulariser",
        target=np.asarray(target),
        gain=gain,
        start=start,
        residual_rms=residual_rms,
        amplitude_rms=amplitude,
        r2=1.0 - cost / total,
        parameters=np.asarray(coefficients),
        details={**details, "velocity_chi": chi},
    )
    logger.debug("posture regulariser: gain %.3g r2 %.5f chi %.3g %s", gain, fit.r2, chi, details)
    return _Candidate(name, float("nan"), fit, chi, float("nan"), np.eye(observed.shape[1]))


def _part_of(a: Task, b: Task) -> bool:
    """Whether ``a``'s feature is a proper part of ``b``'s: the horizontal CoM of the CoM, a
    frame's position or orientation of its pose."""
    if a.kind == "com" and b.kind == "com":
        return bool(getattr(a, "horizontal", False)) and not getattr(b, "horizontal", False)
    return (
        isinstance(a, FrameTask)
        and isinstance(b, FrameTask)
        and a.frame == b.frame
        and b.kind == "frame_pose"
        and a.kind in ("frame_position", "frame_orientation")
    )


def _choose(
    acceptable: list[_Candidate], library: CandidateLibrary, selected: Sequence[str]
) -> _Candidate:
    """The round's choice among candidates whose model fits: the best fit (lowest chi), with
    two preferences for the simpler explanation.

    - The best-fitting proper part of it (com_xy over com, a frame's position over its pose)
      when one fits too. If the larger feature is the task, a later round chooses it from
      the directions the part leaves, and it replaces the part…
    - … unless a posture regulariser fits that round as well: then what moves in those
      directions (the CoM's height under horizontal balance) is the regulariser's doing.
    """
    best = min(acceptable, key=lambda c: c.chi)
    parts = [c for c in acceptable if _part_of(library[c.name], library[best.name])]
    if parts:
        return min(parts, key=lambda c: c.chi)
    regulariser = next((c for c in acceptable if library[c.name].kind == "posture"), None)
    grows = any(_part_of(library[name], library[best.name]) for name in selected)
    return regulariser if grows and regulariser is not None else best


def _same_feature(a: Task, b: Task) -> bool:
    """Whether one task's feature can be part of the other's: the CoM and its horizontal part,
    a frame's position, orientation and pose. Only such a choice may replace an earlier one;
    a posture contains every task's joints but is a regulariser below them, never one of them."""
    if a.kind == "com" or b.kind == "com":
        return a.kind == b.kind
    return isinstance(a, FrameTask) and isinstance(b, FrameTask) and a.frame == b.frame


def _recognised(
    selection: _Selection,
    name: str,
    priority: int,
    explained: float,
    alternatives: tuple[str, ...],
) -> RecognisedTask:
    task = selection.context.library[name]
    fit = selection.fit(name)
    if "velocity_chi" in fit.details:  # fitted on velocities: its chi is already relative
        chi = fit.details["velocity_chi"]
    else:
        chi = selection.chi(fit, selection.feature_noise(name))
    direction = None
    if isinstance(task, GazeTask):
        origin = selection.context.sweep.extras[name]["origin"][selection.window.stop - 1]
        direction = (fit.target - origin) / np.linalg.norm(fit.target - origin)
    return RecognisedTask(
        name=name,
        kind=task.kind,
        frame=task.frame if isinstance(task, FrameTask) else None,
        other_frame=task.other_frame if isinstance(task, RelativePositionTask) else None,
        priority=priority,
        target=np.array(fit.target),
        gain=fit.gain,
        model=fit.model,
        residual_rms=fit.residual_rms,
        r2=fit.r2,
        explained=explained,
        confidence=float(np.clip(1.5 - 0.5 * chi, 0.0, 1.0) * np.clip(fit.r2, 0.0, 1.0)),
        alternatives=alternatives,
        target_direction=direction,
        parameters=dict(fit.details),
        fit=fit,
    )


def _constraint_projector(
    selection: _Selection, contacts: Sequence[str], constraints: Sequence[str]
) -> tuple[list[HeldConstraint], np.ndarray]:
    """The contacts, given constraints and detected held features, and the projector
    ``(T, nv, nv)`` onto the null space of all of them (step 3 of the module doc)."""
    library, settings = selection.context.library, selection.settings
    n_frames, nv = selection.qdot.shape
    fixed = list(dict.fromkeys([*contacts, *constraints]))
    held: list[HeldConstraint] = [
        HeldConstraint(
            name,
            library[name].kind,
            "contact" if name in contacts else "given",
            selection.feature(name).mean(axis=0),
            float("nan"),
        )
        for name in fixed
    ]
    for task in library:
        if task.name not in fixed:
            is_held, ratio = selection.held(task.name)
            if is_held:
                value = selection.feature(task.name).mean(axis=0)
                held.append(HeldConstraint(task.name, task.kind, "held", value, ratio))
    projector = np.broadcast_to(np.eye(nv), (n_frames, nv, nv)).copy()
    if held:
        stacked = np.concatenate([selection.jacobian(c.name) for c in held], axis=1)
        projector = _projector_update(projector, stacked, settings.rcond)
    return held, projector


def identify_window(
    context: IdentificationContext,
    start: int = 0,
    stop: int | None = None,
    contacts: Sequence[str] = (),
    constraints: Sequence[str] = (),
) -> Stack:
    """Identify the stack of tasks on frames ``[start, stop)`` of a prepared context.

    With ``settings.model = "auto"`` the task model is chosen for the window, as the
    controller that made it is one: the exponential (velocity-resolved stack, the paper's
    model) is kept when its stack explains the motion (:data:`EXPLAINED_ENOUGH`) with tasks
    that fit (:func:`_fit_share` ≥ 0.9); otherwise the minimum-jerk and second-order models
    are tried too. Among the stacks that explain the motion with tasks that fit at all
    (:data:`FIT_SHARE_FLOOR`) the one with the fewest tasks wins — a richer model fits side
    effects too, and must not win by adding tasks — then the better-fitting, then the simpler
    model; if none does, the one explaining most with the best-fitting tasks. Robot logs cost
    one identification, other motions three.

    Args:
        context: from :func:`prepare_identification`.
        start, stop: the frame window.
        contacts: candidate names known to be held contacts (put in the projector first).
        constraints: other candidate names to hold; held features are detected as well.
    """
    if context.settings.model != AUTO_MODEL:
        return _identify_with(context, context.settings.model, start, stop, contacts, constraints)
    first = _identify_with(context, "exponential", start, stop, contacts, constraints)
    if first.unexplained <= EXPLAINED_ENOUGH and _fit_share(first) >= 0.9:
        return first
    stacks = [first]
    for model in ("minimum-jerk", "second-order"):
        stacks.append(_identify_with(context, model, start, stop, contacts, constraints))
    explaining = [
        stack
        for stack in stacks
        if stack.unexplained <= EXPLAINED_ENOUGH and _fit_share(stack) >= FIT_SHARE_FLOOR
    ]
    if explaining:  # the fewest tasks explaining the motion; max keeps the simplest of equals
        return max(explaining, key=lambda stack: (-len(stack.tasks), _fit_share(stack)))
    return max(stacks, key=lambda stack: (1.0 - stack.unexplained) * _fit_share(stack))


def _fit_share(stack: Stack) -> float:
    """The motion a stack explains, weighted by how well each task fits, over all it explains:
    a weak last task (a regulariser, a soft blend) costs its share, not the whole stack."""
    total = sum(t.explained for t in stack.tasks)
    if total <= 0:
        return 0.0
    return sum(t.explained * t.confidence for t in stack.tasks) / total


def _identify_with(
    context: IdentificationContext,
    model: str,
    start: int,
    stop: int | None,
    contacts: Sequence[str],
    constraints: Sequence[str],
) -> Stack:
    """:func:`identify_window` with one task model."""
    stop = context.motion.n_frames if stop is None else stop
    if not 0 <= start < stop <= context.motion.n_frames:
        raise SotseqError(f"window [{start}, {stop}) is not inside the motion's frames")
    shortest = max(2 * context.velocity.window, MIN_FRAMES)
    if stop - start < shortest:
        raise MotionError(
            f"{stop - start} frames ({(stop - start) * context.dt:.3g} s) are too few to identify "
            f"tasks: at least {shortest} (two velocity-filter windows) are needed"
        )
    library, settings = context.library, context.settings
    for name in (*contacts, *constraints):
        library[name]
    selection = _Selection(context, start, stop, model)
    dt, qdot = selection.dt, selection.qdot
    noise = np.moveaxis(selection.noise, 0, -1)  # (T, nv, draws)
    n_frames, nv = qdot.shape

    held, projector = _constraint_projector(selection, contacts, constraints)
    constrained = projector

    taken = {c.name for c in held}
    names = [t.name for t in library if t.name not in taken]
    blocks = [selection.jacobian(n) for n in names]
    offsets = np.cumsum([0, *(b.shape[1] for b in blocks)])
    everything = np.concatenate(blocks, axis=1) if blocks else np.zeros((n_frames, 0, nv))

    constrained_grams = [
        _gram(everything[:, offsets[i] : offsets[i + 1]] @ constrained) for i in range(len(names))
    ]

    def project(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (p @ qdot[..., None])[..., 0], p @ noise

    def measure(r: np.ndarray, r_noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Significance of each candidate's feature motion in the null space, and its floor."""
        shown = (everything @ r[..., None])[..., 0]
        shown_noise = np.moveaxis(everything @ r_noise, -1, 0)
        significance = _per_candidate_significance(shown, offsets, dt)
        floor = np.max(_per_candidate_significance(shown_noise, offsets, dt), axis=0)
        return significance, floor

    remaining, remaining_noise = project(projector)
    norms = [np.linalg.norm(qdot, axis=1), np.linalg.norm(remaining, axis=1)]
    energy0 = _energy(remaining, dt)
    significance0 = float(_significance(remaining[None], dt)[0])
    floor0 = float(np.max(_significance(np.moveaxis(remaining_noise, -1, 0), dt)))
    moving = significance0 > settings.noise_factor * floor0 and significance0 > 1e-9
    baseline, baseline_floor = measure(remaining, remaining_noise)
    shown_significance, shown_floor = baseline, baseline_floor
    ratios = [1.0]
    selected: list[str] = []
    explained: dict[str, float] = {}
    alternatives: dict[str, tuple[str, ...]] = {}
    significance = significance0
    while moving and len(taken) < len(library):
        floor = float(np.max(_significance(np.moveaxis(remaining_noise, -1, 0), dt)))
        if significance <= max(
            settings.noise_factor * floor, settings.relative_threshold * significance0
        ):
            break
        mobility = everything @ projector
        round_: list[_Candidate] = []
        for i, name in enumerate(names):
            if name in taken:
                continue
            if shown_significance[i] <= settings.noise_factor * shown_floor[i]:
                continue
            if shown_significance[i] <= settings.relative_threshold * baseline[i]:
                continue
            if library[name].kind == "posture" and selected:  # a regulariser is below tasks
                regulariser = _posture_regulariser(selection, name, projector, remaining_noise)
                if regulariser is not None:  # its motion's standing out of the noise, as
                    # displacements (velocities are too noisy per sample to say it)
                    regulariser.snr = float(shown_significance[i] / max(shown_floor[i], 1e-300))
                if regulariser is not None:
                    round_.append(regulariser)
                continue
            block = slice(offsets[i], offsets[i + 1])
            directions = _free_directions(mobility[:, block], constrained_grams[i], 0.1)
            if directions.shape[1] == 0:
                continue
            fit = selection.fit(name, directions)
            noise_level = selection.feature_noise(name, directions)
            chi = selection.chi(fit, noise_level)
            snr = fit.amplitude_rms / max(noise_level, 1e-300)
            logger.debug(
                "candidate %s: shown %.3g (noise %.3g), %d free directions, r2 %.5f chi %.3g"
                " snr %.3g", name, shown_significance[i], shown_floor[i], directions.shape[1],
                fit.r2, chi, snr,
            )  # fmt: skip
            round_.append(_Candidate(name, float(shown_significance[i]), fit, chi, snr, directions))
        acceptable = [
            c
            for c in round_
            # a velocity-domain fit's R² is bounded by the velocity noise: its chi says enough
            if (c.fit.r2 >= settings.min_fit_r2 or c.fit.model == "posture-regulariser")
            and c.chi <= settings.max_fit_chi
            and c.snr >= settings.min_fit_snr
        ]
        if not acceptable:
            break
        best = _choose(acceptable, library, selected)
        chosen = best.name
        if library[chosen].kind == "posture":
            selection.keep(chosen, best.fit)  # what is reported: the regulariser's fit
        control = selection.control_jacobian(chosen)
        updated = _projector_update(projector, control, settings.rcond)
        # candidates with the same null space under the constraints are one task
        new_remaining, new_noise = project(updated)
        shown_significance, shown_floor = measure(new_remaining, new_noise)
        vanished = {
            names[i]
            for i in range(len(names))
            if shown_significance[i] <= settings.noise_factor * shown_floor[i]
        }
        equivalent = tuple(
            c.name
            for c in round_
            if c.name != chosen
            and c.name in vanished
            and _projected_out(selection.jacobian(c.name) @ projector, updated)
            and _projected_out(
                control @ projector,
                _projector_update(projector, selection.jacobian(c.name), settings.rcond),
            )
        )
        # a choice that contains an earlier one (com after com_xy) replaces it; only a choice
        # that had lost free directions can
        replaced = None
        if best.directions.shape[1] < control.shape[1]:
            alone = _projector_update(constrained, control, settings.rcond)
            replaced = next(
                (
                    earlier
                    for earlier in selected
                    if _same_feature(library[earlier], library[chosen])
                    and _projected_out(selection.control_jacobian(earlier) @ constrained, alone)
                ),
                None,
            )
        if replaced is not None:
            selected[selected.index(replaced)] = chosen
            explained[chosen] = explained.pop(replaced)
            alternatives[chosen] = (*alternatives.pop(replaced), replaced)
        else:
            selected.append(chosen)
            explained[chosen] = 0.0
            alternatives[chosen] = ()
        alternatives[chosen] = (*alternatives[chosen], *equivalent)
        projector = updated
        remaining_noise = new_noise
        if energy0 > 0:
            explained[chosen] += (_energy(remaining, dt) - _energy(new_remaining, dt)) / energy0
        remaining = new_remaining
        significance = float(_significance(remaining[None], dt)[0])
        norms.append(np.linalg.norm(remaining, axis=1))
        ratios.append(_energy(remaining, dt) / energy0 if energy0 > 0 else 0.0)
        taken.add(chosen)
        taken.update(equivalent)

    recognised = [
        _recognised(selection, name, i, explained[name], alternatives[name])
        for i, name in enumerate(selected)
    ]
    unexplained = float(significance / significance0) if moving else 0.0
    weakest = min((t.confidence for t in recognised), default=1.0)
    return Stack(
        robot=context.robot.source,
        tasks=tuple(recognised),
        constraints=tuple(held),
        remaining_ratio=np.array(ratios),
        unexplained=unexplained,
        confidence=float(np.clip(1.0 - unexplained, 0.0, 1.0) * weakest),
        noise_std=context.velocity.noise_std,
        t_start=float(selection.times[0]),
        t_end=float(selection.times[-1]),
        projected_norms=np.array(norms),
        times=selection.times,
        projection_times=selection.coarse_times,
        velocity=context.velocity,
        sweep=context.sweep,
    )


def identify_stack(
    motion: Motion,
    candidates: CandidateLibrary | None = None,
    contacts: Sequence[str] | None = None,
    constraints: Sequence[str] = (),
    settings: IdentificationSettings | None = None,
) -> Stack:
    """Recognise the stack of tasks that produced ``motion`` (see the module doc).

    Args:
        motion: the observed motion.
        candidates: the candidate library (the robot's default if None).
        contacts: candidate names held as contacts; ``motion.contacts`` if None.
        constraints: further candidate names to hold from the start.
        settings: thresholds and filter settings.
    """
    context = prepare_identification(motion, candidates, settings)
    chosen = motion.contacts if contacts is None else tuple(contacts)
    return identify_window(context, contacts=chosen, constraints=constraints)


def projected_motion_norms(
    context: IdentificationContext, tasks: Sequence[str], contacts: Sequence[str] = ()
) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(T',)`` and ‖P q̇‖(t) ``(len(tasks) + 1, T')`` after the constraints (contacts and
    held features, as identification puts them first), then after each named task in turn.

    The curve of the paper's Fig. 3 (right hand projected out of a "task" and a "no task"
    motion) for any choice of tasks, with no selection involved.
    """
    context.library.check([*contacts, *tasks])
    selection = _Selection(context, 0, context.motion.n_frames, "exponential")
    _, projector = _constraint_projector(selection, contacts, ())
    norms = [np.linalg.norm((projector @ selection.qdot[..., None])[..., 0], axis=1)]
    for name in tasks:
        jacobian = selection.jacobian(name)
        projector = _projector_update(projector, jacobian, context.settings.rcond)
        norms.append(np.linalg.norm((projector @ selection.qdot[..., None])[..., 0], axis=1))
    return selection.coarse_times, np.array(norms)
