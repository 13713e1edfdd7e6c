"""Weighted-task identification: the weighted-QP differential IK whose velocities the motion shows.

A weighted IK (pink, placo, mink, :class:`~sotseq.simulation.generators.WeightedIKController`)
chooses at each frame

    q̇ = argmin Σᵢ wᵢ‖Jᵢ q̇ + λᵢ eᵢ‖² + ‖J_r q̇ + λ_r e_r‖² + δ‖q̇‖²   subject to   J_c q̇ = 0,

the reference task r (the posture regulariser, :data:`REFERENCE`) at weight 1 and the
others' weights relative to it. In the null space N(t) of the hard rows (contacts, and the
joints sitting at a position or velocity limit at that frame, which a QP's box holds),
q̇ = N z with

    H(w) z = −g,   H = Σᵢ wᵢ ÑᵢᵀÑᵢ + ÑᵣᵀÑᵣ + δ I,   g = Σᵢ aᵢ Ñᵢᵀ eᵢ + λ_r Ñᵣᵀ e_r,   Ñ = J N,

aᵢ = wᵢλᵢ. Every error is written e = c + M s*, linear in the target: s − s* for features
(frame positions, CoM, relative positions, posture), the translation of pink's body-frame
log₆ to the pose (R₀, s*) (R₀ the frame's orientation when the window starts), and a gaze's
error linearised about its current point. With the weights fixed, g — hence the predicted
velocity z = −H⁻¹g — is linear in (aᵢ, bᵢ = aᵢ sᵢ*) and the regulariser's (λ_r, λ_r s_r*):
one least-squares problem over all frames against the measured z = Nᵀq̇. The weights (and δ)
are searched for around it, on a log scale, by least squares (variable projection); targets
whose Jacobian depends on them are then moved to b/a and the fit repeated
(:data:`TARGET_ROUNDS`). Then λᵢ = aᵢ/wᵢ, sᵢ* = bᵢ/aᵢ.

Why the predicted velocity and not the stationarity Σᵢ wᵢ Jᵢᵀ(Jᵢq̇ + λᵢeᵢ) + … = 0 (the
inverse KKT of Englert, Vien & Toussaint, IJRR 2017, which this module fitted before, and
which is linear in every unknown): its terms are the tasks' residuals times their weights.
With weights 10³ the regulariser's, a target 0.1 mm off moves them more than the whole
regulariser's term, so its minimum is a needle no search finds from first guesses 1–2 mm
off, and joint noise of 1e-3 rad, multiplied by 10³ as well, buries it. In the prediction a
target δ off costs λδ of velocity, and noise enters once.

Tasks are chosen by backward elimination from every candidate: one whose gain comes out
non-positive or whose weight is below the regulariser's goes first, then the one whose
removal lowers the Bayesian information criterion most, while one does. Error conventions
are fitted as hypotheses (:data:`CONVENTIONS`), the one leaving the smaller misfit kept: a
frame position's ``world`` (p − p*) or ``body-log6`` (pink's ``FrameTask`` with no
orientation cost) for the candidates whose library entry lists ``body-log``; a gaze's
``image-plane`` (this project's :class:`~sotseq.tasks.GazeTask`) or ``axis`` (e = R x̂ − u,
pink-style). The measured velocity is the identification's filtered one.

Scope (issue 13 continues): the velocity level only; posture, CoM, relative positions, frame
positions and gazes (orientation and pose candidates are not tried); one stack per window;
the strict-priority identifier (:mod:`sotseq.identification.identify`) stays the default.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from sotseq.errors import IdentificationError
from sotseq.identification.context import IdentificationContext
from sotseq.identification.limits import joints_at_limits
from sotseq.identification.selection import _same_feature
from sotseq.identification.task_models import (
    body_log_translation,
    fit_exponential_decay,
    gaze_image_error,
)
from sotseq.tasks import FramePositionTask, GazeTask, Task
from sotseq.tasks.gaze_task import batched_axis_gaze, batched_gaze_jacobian
from sotseq.threads import single_blas_thread

REFERENCE = "posture"  # the candidate whose weight the others are relative to
STRIDE_SECONDS = 0.02  # [s] frames used: one per stride (the filtered q̇ has nothing faster)
MAX_FRAMES = 500  # frames used at most (a 10 s window at the stride), whatever the window
TARGET_ROUNDS = 6  # fits, each moving the targets a Jacobian depends on to where it put them
TARGET_TOLERANCE = 1e-7  # [m] targets that moved less than this end the rounds
TARGET_STEP = 0.02  # [m] a round moves a frame position's target by at most this…
GAZE_TURN = 0.05  # [rad] …and a gaze's direction by at most this
START_WEIGHT = 100.0  # the weights' first guess, relative to the regulariser's
START_DAMPING = 1e-6  # δ's first guess (pink: 1e-12, this project's weighted IK: 1e-6)
# the range searched: weights relative to the regulariser's; δ down to where H stays
# invertible in double precision, up to a damping that dominates the regulariser
MIN_WEIGHT, MAX_WEIGHT = 1e-3, 1e9
MIN_DAMPING, MAX_DAMPING = 1e-10, 10.0
WEIGHT_EVALUATIONS = 20  # misfit evaluations per weight searched, at most
WEIGHT_SPREAD = 0.2  # a weight whose log the misfit allows to vary more than this: undetermined
GAZE_START_DEPTH = 2.0  # [m] a gaze point's first guess: this far along the axis's limit
# a hypothesis: (frame-position convention, gaze convention)
CONVENTIONS = (
    ("world", "image-plane"),
    ("world", "axis"),
    ("body-log6", "image-plane"),
    ("body-log6", "axis"),
)


@dataclass(frozen=True)
class WeightedTask:
    """One task of a recognised weighted IK.

    Attributes:
        name, kind: the candidate.
        weight: wᵢ / w_reference.
        gain: λᵢ [1/s].
        target: sᵢ* (for the reference posture: in the joint directions the contacts and the
            tasks leave free only; elsewhere it is not identified; for a gaze, a point along
            the direction found, whose distance is weakly determined).
        convention: the error fitted: ``world`` (s(q) − s*); for a frame position
            ``body-log6`` (the translation of pink's body-frame log₆ to (R₀, s*)); for a
            gaze ``image-plane`` or ``axis``.
        share: the share of the measured velocities' energy the fit loses without it.
        evidence: how much the BIC rises when the task is left out (inf for the reference):
            the evidence that the motion needs it (≥ 10: very strong).
        weight_spread: the standard deviation of log wᵢ the misfit allows
            (:func:`_weight_spreads`; 0 for the reference): above :data:`WEIGHT_SPREAD`
            the motion does not determine the weight (a task competing with the regulariser
            alone, or one pinned at a bound of the search).
    """

    name: str
    kind: str
    weight: float
    gain: float
    target: np.ndarray
    convention: str = "world"
    evidence: float = float("inf")
    weight_spread: float = 0.0
    share: float = 1.0


@dataclass(frozen=True)
class WeightedStack:
    """The weighted IK recognised in a window: its tasks (the reference included), the
    damping δ / w_reference, the velocity misfit left over the measured velocity's norm (in
    the hard rows' null space), its RMS [rad/s] and the fit's Bayesian information criterion
    (:func:`_bic`); ``rival``, the candidate left out by the smallest margin, and that margin
    ``rival_margin``: how much the BIC rose when it was tried in the last round of forward
    selection, or fell when backward elimination dropped it (inf when none was)."""

    robot: str
    tasks: tuple[WeightedTask, ...]
    damping: float
    relative_residual: float
    t_start: float
    t_end: float
    bic: float = float("nan")
    residual_rms: float = float("nan")
    rival: str | None = None
    rival_margin: float = float("inf")

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.tasks]

    def task(self, name: str) -> WeightedTask:
        return next(t for t in self.tasks if t.name == name)


def linear_error(task: Task) -> bool:
    """Whether the task's error is s(q) − s* with J = ∂s/∂q (fitted with the world error)."""
    return type(task).error is Task.error and type(task).jacobian is Task.jacobian


@single_blas_thread
def identify_weighted(
    context: IdentificationContext,
    contacts: Sequence[str],
    start: int = 0,
    stop: int | None = None,
    reference: str = REFERENCE,
    candidates: Sequence[str] | None = None,
    problem: _Problem | None = None,
) -> WeightedStack:
    """The weighted IK behind frames ``[start, stop)`` of a prepared context.

    Each hypothesis of :data:`CONVENTIONS` is fitted with every candidate (or those named in
    ``candidates``: the strict-priority stack's, :mod:`sotseq.identification.family`), the
    one leaving the smallest misfit is kept, and its tasks are chosen by backward
    elimination. Candidates whose error this module cannot write (orientations, poses) are
    left out.

    ``problem``: the window's :func:`velocity_problem`, if already made.

    Raises:
        IdentificationError: the library has no ``reference`` candidate with a linear error,
            or nothing moves in the contacts' null space.
    """
    if problem is None:
        problem = velocity_problem(context, contacts, start, stop, reference)
    if not problem.moving:
        raise IdentificationError(
            "nothing moves in the null space of the contacts and of the joints at a limit: "
            "there is no velocity for a weighted QP to explain"
        )
    library = context.library
    fittable = [
        n
        for n in library.names
        if n not in contacts and n != reference
        if linear_error(library[n]) or _searched(library[n], "")
    ]
    first = fittable if candidates is None else [n for n in fittable if n in candidates]
    hypotheses = {
        (frame, gaze)
        for frame, gaze in CONVENTIONS
        if frame == "world" or any(_searched(library[n], frame) for n in fittable)
        if gaze == "image-plane" or any(isinstance(library[n], GazeTask) for n in fittable)
    }
    fits = {}
    for frame, gaze in sorted(hypotheses):
        errors = {n: _Error.of(context, n, problem.frames, frame, gaze) for n in fittable}
        errors = {name: e for name, e in errors.items() if problem.moves(e)}
        start_set = {n: e for n, e in errors.items() if n in first}
        fits[frame, gaze] = (problem.fit(start_set, dict.fromkeys(start_set, START_WEIGHT)), errors)
    best, pool = min(fits.values(), key=lambda fit_pool: fit_pool[0].rss)
    grown, left_out = _grow(problem, best, pool)
    chosen, dropped = _eliminate(problem, grown)
    rivals = {**left_out, **dropped}  # disjoint, and none of them in the chosen set
    rival = min(rivals, key=rivals.__getitem__, default=None)
    stack = problem.stack(problem.fit(chosen.errors, chosen.weights, chosen.damping))
    if rival is None:
        return stack
    return replace(stack, rival=rival, rival_margin=float(rivals[rival]))


def velocity_problem(
    context: IdentificationContext,
    contacts: Sequence[str],
    start: int = 0,
    stop: int | None = None,
    reference: str = REFERENCE,
) -> _Problem:
    """The frames ``[start, stop)`` sampled every :data:`STRIDE_SECONDS` (at most
    :data:`MAX_FRAMES` of them), the hard rows' null spaces there and the measured velocity
    in them: what every fit of the window shares.

    Raises:
        IdentificationError: the library has no ``reference`` candidate with a linear
            error, or the window is not inside the frames the context swept.
    """
    library = context.library
    if reference not in library.names or not linear_error(library[reference]):
        raise IdentificationError(
            f"weighted identification needs a {reference!r} candidate (posture) as the weight "
            "reference"
        )
    first, last = context.span
    stop = last if stop is None else stop
    if not first <= start < stop <= last:
        raise IdentificationError(
            f"window [{start}, {stop}) is not inside the frames the context swept, "
            f"[{first}, {last})"
        )
    stride = max(1, round(STRIDE_SECONDS / context.dt))
    # a long window is sampled more sparsely: time and memory stay bounded
    stride = max(stride, -(-(stop - start) // MAX_FRAMES))
    frames = np.arange(start, stop - 1, stride)
    null = _null_spaces(context, contacts, frames)
    measured = np.einsum("tvk,tv->tk", null, context.velocity.qdot[frames])
    # the velocity estimate's errors are correlated over its filter window, and independent
    # from joint to joint: one sample per window (or sampled frame) and null-space direction
    windows = max(round((stop - start) / max(context.velocity.window, 1)), 2)
    samples = min(windows, frames.size) * null.shape[2]
    return _Problem(context, frames, null, measured, reference, samples)


def _searched(task: Task, convention: str) -> bool:
    """Whether a candidate's target is searched for under a frame-position convention
    (``""``: any): a gaze always; a frame position whose entry lists ``body-log``."""
    if isinstance(task, GazeTask):
        return True
    body = isinstance(task, FramePositionTask) and "body-log" in task.conventions
    return body and convention in ("", "body-log6")


class _Error:
    """A candidate's error e = c + M s* and Jacobian J at the frames used, for its target
    (``target``; those of ``world`` errors do not depend on it)."""

    def __init__(
        self,
        name: str,
        kind: str,
        convention: str,
        kinematics: tuple[np.ndarray, ...],
        target: np.ndarray | None,
    ) -> None:
        self.name, self.kind, self.convention = name, kind, convention
        self.kinematics, self.target = kinematics, None if target is None else np.array(target)
        self.parts = self._parts()
        self.terms: tuple[np.ndarray, np.ndarray] | None = None  # :meth:`_Problem._terms`

    @classmethod
    def of(
        cls,
        context: IdentificationContext,
        name: str,
        frames: np.ndarray,
        frame_convention: str,
        gaze_convention: str,
    ) -> _Error:
        task, sweep = context.library[name], context.sweep
        rows = frames - sweep.first
        kinematics: tuple[np.ndarray, ...]
        if isinstance(task, GazeTask):
            extras = sweep.extras[name]
            kinematics = (
                extras["origin"][rows],
                extras["rotation"][rows],
                extras["local_jacobian"][rows],
            )
            return cls(
                name, task.kind, gaze_convention, kinematics, _gaze_start(context, name, frames)
            )
        if frame_convention == "body-log6" and _searched(task, "body-log6"):
            extras = sweep.extras[name]
            kinematics = (
                sweep.features[name][rows][:, :3],
                extras["rotation"][rows],
                extras["local_jacobian"][rows],
            )
            start = _converging(context, name, frames)
            return cls(name, task.kind, "body-log6", kinematics, start)
        kinematics = (sweep.jacobians[name][rows], sweep.features[name][rows])
        return cls(name, task.kind, "world", kinematics, None)

    def at(self, target: np.ndarray) -> _Error:
        return _Error(self.name, self.kind, self.convention, self.kinematics, target)

    def _parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """J ``(T, f, nv)``, c ``(T, f)`` and M ``(T, f, d)``."""
        if self.convention == "world":
            jacobian, feature = self.kinematics
            frames, f = feature.shape
            return jacobian, feature, -np.broadcast_to(np.eye(f), (frames, f, f))
        assert self.target is not None  # a convention whose error depends on the target
        if self.convention == "body-log6":
            return _body_parts(self.kinematics, self.target)
        return _gaze_parts(self.kinematics, self.target, self.convention)

    def moved_to(self, target: np.ndarray) -> np.ndarray:
        """Towards where a fit's b/a puts the target, by at most :data:`TARGET_STEP` (its
        error is linearised about the current one: far from it, b/a is not where the task
        goes). A gaze turns by at most :data:`GAZE_TURN` and keeps its distance from the
        head: its error and Jacobian barely see the distance, it is found by its direction."""
        assert self.target is not None
        step = target - self.target
        if self.kind != "gaze":
            length = max(float(np.linalg.norm(step)), 1e-300)
            return self.target + step * min(1.0, TARGET_STEP / length)
        origin = self.kinematics[0][-1]
        current, wanted = self.target - origin, target - origin
        distance = float(np.linalg.norm(current))
        current, wanted = current / distance, wanted / max(float(np.linalg.norm(wanted)), 1e-300)
        angle = float(np.arccos(np.clip(current @ wanted, -1.0, 1.0)))
        if angle > GAZE_TURN:  # along the great circle, GAZE_TURN from the current direction
            normal = wanted - (current @ wanted) * current
            normal /= max(float(np.linalg.norm(normal)), 1e-300)
            wanted = np.cos(GAZE_TURN) * current + np.sin(GAZE_TURN) * normal
        return origin + distance * wanted


def _converging(context: IdentificationContext, name: str, frames: np.ndarray) -> np.ndarray:
    """Where an exponential fitted to the frame's path converges: both errors vanish there,
    and the fit extrapolates a task that has not converged (where the frame ends is 9 cm off
    for a hand at λ = 1.5 /s after 3 s)."""
    rows = np.arange(frames[0], frames[-1] + 1) - context.sweep.first
    path = context.sweep.features[name][rows][:, :3]
    fit = fit_exponential_decay(context.sweep.times[rows], path)
    return np.asarray(fit.target, float) if fit.gain > 0 else path[-1].copy()


def _gaze_start(context: IdentificationContext, name: str, frames: np.ndarray) -> np.ndarray:
    """A gaze point's first guess: :data:`GAZE_START_DEPTH` from the head's last position
    along the direction the axis converges to."""
    axis = _converging(context, name, frames)
    origin = context.sweep.extras[name]["origin"][frames[-1] - context.sweep.first]
    return origin + GAZE_START_DEPTH * axis / max(float(np.linalg.norm(axis)), 1e-12)


def _body_parts(
    kinematics: tuple[np.ndarray, ...], target: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """pink's body-frame error to T* = (R₀, p*): e = −log₆(T*⁻¹T).linear, the translation of
    log₆(T⁻¹T*) (:func:`body_log_translation`), linear in p*; its Jacobian
    −[Jlog₆(T*⁻¹T) J_b]₀:₃ is taken at ``target``."""
    positions, rotations, local = kinematics
    pose = pin.SE3(rotations[0], target)
    jacobian = np.stack(
        [
            -(pin.Jlog6(pose.actInv(pin.SE3(r, p))) @ j)[:3]
            for r, p, j in zip(rotations, positions, local, strict=True)
        ]
    )
    error = body_log_translation(target, rotations[0], positions, rotations)
    origin = np.zeros_like(positions)
    slope = np.stack(
        [body_log_translation(axis, rotations[0], origin, rotations) for axis in np.eye(3)],
        axis=2,
    )
    return jacobian, error - slope @ target, slope


def _gaze_parts(
    kinematics: tuple[np.ndarray, ...], target: np.ndarray, convention: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A gaze's error toward ``target`` linearised in the target, e ≈ e₀ + E(s* − target),
    with E = ∂e/∂s*: −(I − uuᵀ)/‖r‖ for the axis alignment e = R x̂ − u (u = r/‖r‖,
    r = s* − o), D Rᵀ for the image-plane e = (c_y, c_z)/c_x, c = Rᵀ(s* − o)."""
    origins, rotations, local = kinematics
    if convention == "axis":
        error, jacobian = batched_axis_gaze(target, origins, rotations, local)
        offsets = target - origins
        distances = np.linalg.norm(offsets, axis=1)[:, None, None]
        u = offsets / distances[:, :, 0]
        slope = -(np.eye(3) - u[:, :, None] * u[:, None, :]) / distances
    else:
        error = gaze_image_error(target, origins, rotations)
        jacobian = batched_gaze_jacobian(target, origins, rotations, local)
        c = np.einsum("tji,tj->ti", rotations, target - origins)
        depth = np.maximum(c[:, 0], 1e-3)
        quotient = np.zeros((len(c), 2, 3))
        quotient[:, :, 0] = -c[:, 1:] / depth[:, None] ** 2
        quotient[:, 0, 1] = quotient[:, 1, 2] = 1.0 / depth
        slope = quotient @ np.transpose(rotations, (0, 2, 1))
    return jacobian, error - slope @ target, slope


class _VariableProjection:
    """The misfit of the weights x = log(w₁…wₙ, δ), the coefficients θ projected out
    (Golub & Pereyra, SIAM J. Numer. Anal. 1973), and its Jacobian.

    With A(x) = −H(x)⁻¹F (the predicted velocities per coefficient, frames stacked) and
    θ = A⁺z, the residual is r = z − Aθ. Since ∂A/∂wᵢ = −H⁻¹GᵢA (Gᵢ = ÑᵢᵀÑᵢ; for δ, I),

        ∂r/∂xᵢ = wᵢ (I − AA⁺) H⁻¹Gᵢ ẑ + wᵢ (A⁺)ᵀ Aᵀ Gᵢ H⁻¹ r,   ẑ = Aθ,

    a solve with n + 2 right-hand sides instead of a finite difference's n + 1 solves with
    every coefficient's (~60). One state is kept: least squares asks for the Jacobian at the
    point whose residual it has just evaluated.
    """

    def __init__(
        self, fixed: np.ndarray, grams: np.ndarray, forces: np.ndarray, measured: np.ndarray
    ) -> None:
        self.fixed, self.grams, self.forces, self.measured = fixed, grams, forces, measured
        self.identity = np.eye(fixed.shape[1])
        self.logs: np.ndarray | None = None

    def at(self, logs: np.ndarray) -> _VariableProjection:
        if self.logs is None or not np.array_equal(logs, self.logs):
            self._evaluate(np.array(logs, float))
        return self

    def _evaluate(self, logs: np.ndarray) -> None:
        self.logs, values = logs, np.exp(logs)
        self.values = values
        self.hessian = (
            self.fixed
            + values[-1] * self.identity
            + np.einsum("n,ntkl->tkl", values[:-1], self.grams)
        )
        z = self.measured.ravel()
        try:
            predicted = -np.linalg.solve(self.hessian, self.forces)  # z = predicted · θ
        except np.linalg.LinAlgError:  # weights beyond double precision: no prediction
            self.matrix = None
            self.coefficients = np.zeros(self.forces.shape[-1])
            self.residual = z.copy()
            return
        matrix = predicted.reshape(-1, predicted.shape[-1])
        norms = np.linalg.norm(matrix, axis=0)
        norms[norms == 0] = 1.0
        u, s, vt = np.linalg.svd(matrix / norms, full_matrices=False)
        rank = int(np.sum(s > np.finfo(float).eps * max(matrix.shape) * s[0])) if s.size else 0
        self.u, self.s, self.vt, self.norms = u[:, :rank], s[:rank], vt[:rank], norms
        projected = self.u.T @ z
        self.matrix = matrix
        self.coefficients = (self.vt.T @ (projected / self.s)) / norms
        self.residual = z - self.u @ projected

    def jacobian(self) -> np.ndarray:
        """∂r/∂x ``(T·k, n + 1)``."""
        if self.matrix is None:
            return np.zeros((self.residual.size, self.values.size))
        shape = self.measured.shape
        fitted = (self.matrix @ self.coefficients).reshape(shape)
        residual = self.residual.reshape(shape)
        grams = [*self.grams, np.broadcast_to(self.identity, self.fixed.shape)]
        # Gᵢẑ for every i, and H⁻¹r: one solve
        rhs = np.stack([*(np.einsum("tkl,tl->tk", g, fitted) for g in grams), residual], axis=2)
        solved = np.linalg.solve(self.hessian, rhs)
        moved, inverse_residual = solved[..., :-1], solved[..., -1]
        first = moved.reshape(-1, len(grams))
        first = first - self.u @ (self.u.T @ first)
        # Aᵀ Gᵢ H⁻¹ r, summed over frames, then (A⁺)ᵀ = U S⁻¹ Vᵀ diag(1/norms)
        pulled = np.stack([np.einsum("tkl,tl->tk", g, inverse_residual) for g in grams], axis=2)
        predicted = self.matrix.reshape(*shape, -1)
        second = np.einsum("tkp,tkn->pn", predicted, pulled) / self.norms[:, None]
        second = self.u @ ((self.vt @ second) / self.s[:, None])
        return (first + second) * self.values


@dataclass(frozen=True)
class _Fit:
    errors: dict[str, _Error]  # the chosen tasks' errors, at their targets
    weights: dict[str, float]
    damping: float
    coefficients: np.ndarray  # each task's (a, b…), then the regulariser's (λ_r, λ_r s_r*)
    rss: float
    jacobian: np.ndarray = field(repr=False)  # ∂r/∂log(w, δ) at the fit

    def block(self, i: int) -> np.ndarray:
        sizes = [e.parts[2].shape[2] + 1 for e in self.errors.values()]
        start = sum(sizes[:i])
        return self.coefficients[start : start + sizes[i]]

    def gains(self) -> dict[str, float]:
        return {
            name: float(self.block(i)[0] / self.weights[name]) for i, name in enumerate(self.errors)
        }


class _Problem:
    """The measured velocities in the hard rows' null space and the regulariser's parts,
    shared by every fit of a window."""

    def __init__(self, context, frames, null, measured, reference: str, samples: int) -> None:
        self.context, self.frames, self.null, self.measured = context, frames, null, measured
        self.reference = _Error.of(context, reference, frames, "world", "")
        self.scale = float(np.linalg.norm(measured))
        self.samples = samples  # effective samples of the BIC

    @property
    def moving(self) -> bool:
        """Whether any velocity is left to fit in the hard rows' null space."""
        return self.null.shape[2] > 0 and self.scale > 0

    def moves(self, error: _Error) -> bool:
        """Whether a candidate moves in the hard rows' null space at all (a feature the
        contacts hold, the feet's distance, does not)."""

        def size(gram: np.ndarray) -> float:  # ‖Ñ‖_F² = Σ trace ÑᵀÑ
            return float(np.einsum("tkk->", gram))

        gram, reference = self._terms(error)[0], self._terms(self.reference)[0]
        return size(gram) > 1e-12 * size(reference)

    def fit(
        self,
        errors: dict[str, _Error],
        weights: dict[str, float],
        damping: float = START_DAMPING,
        rounds: int = TARGET_ROUNDS,
    ) -> _Fit:
        """The weights from ``weights`` and ``damping``, then the targets a Jacobian depends
        on, in up to ``rounds`` rounds."""
        fit = self._weights(errors, weights, damping)
        for _ in range(rounds):
            moved = {}
            for i, (name, error) in enumerate(fit.errors.items()):
                a, *b = fit.block(i)
                if error.target is not None and a > 0:
                    target = error.moved_to(np.array(b) / a)
                    if np.all(np.isfinite(target)):
                        moved[name] = target
            if not moved:
                break
            shift = max(float(np.linalg.norm(moved[n] - errors[n].target)) for n in moved)
            errors = {n: e.at(moved[n]) if n in moved else e for n, e in fit.errors.items()}
            fit = self._weights(errors, fit.weights, fit.damping)
            if shift < TARGET_TOLERANCE:
                break
        return fit

    def _weights(
        self, errors: dict[str, _Error], weights: dict[str, float], damping: float
    ) -> _Fit:
        names = list(errors)
        terms = [self._terms(e) for e in errors.values()]
        fixed, reference = self._terms(self.reference)
        grams = np.array([gram for gram, _ in terms]).reshape(len(terms), *fixed.shape)
        forces = np.concatenate([*(c for _, c in terms), reference], axis=2)  # g = forces · θ
        projection = _VariableProjection(fixed, grams, forces, self.measured)
        lower = np.log([*[MIN_WEIGHT] * len(names), MIN_DAMPING])
        upper = np.log([*[MAX_WEIGHT] * len(names), MAX_DAMPING])
        start = np.log([*(weights[n] for n in names), damping])
        start = np.clip(start, lower + 1e-9, upper - 1e-9)
        # searched as the step from the start: least squares' first trust region is the
        # start's norm (1 when it is 0), a factor e on each weight, not log 100 on all of them
        result = least_squares(
            lambda step: projection.at(start + step).residual,
            np.zeros_like(start),
            jac=lambda step: projection.at(start + step).jacobian(),
            x_scale=1.0,
            bounds=(lower - start, upper - start),
            # a weight or δ that does not matter drifts on a plateau towards its bound:
            # stopped once the misfit changes by less than 1e-6 of itself
            ftol=1e-6,
            xtol=1e-6,
            max_nfev=WEIGHT_EVALUATIONS * (len(names) + 1),
        )
        state = projection.at(start + result.x)
        values, coefficients, residual = state.values, state.coefficients, state.residual
        return _Fit(
            errors,
            dict(zip(names, values[:-1].tolist(), strict=True)),
            float(values[-1]),
            coefficients,
            float(residual @ residual),
            result.jac,  # least squares' own, at its solution (∂r/∂step = ∂r/∂log)
        )

    def _terms(self, error: _Error) -> tuple[np.ndarray, np.ndarray]:
        """A task's ÑᵀÑ ``(T, k, k)`` and its columns of g ``(T, k, 1 + d)``: Ñᵀc and ÑᵀM
        (for the regulariser, ÑᵣᵀÑᵣ and its (λ_r, λ_r s_r*) columns); computed once."""
        if error.terms is None:
            tilde = np.einsum("tfv,tvk->tfk", error.parts[0], self.null)
            _, c, slope = error.parts
            columns = np.concatenate(
                [
                    np.einsum("tfk,tf->tk", tilde, c)[..., None],
                    np.einsum("tfk,tfd->tkd", tilde, slope),
                ],
                axis=2,
            )
            error.terms = (np.einsum("tfk,tfl->tkl", tilde, tilde), columns)
        return error.terms

    def stack(self, fit: _Fit) -> WeightedStack:
        """The fit as a :class:`WeightedStack`, each task with the BIC's rise without it and
        its weight's spread."""
        context, bic = self.context, _bic(fit, self.samples)
        # a model is a model: its misfit is never taken below the identification's model
        # tolerance of the motion (noiseless, the filtered velocity's bias is no white noise)
        floor = (context.settings.model_tolerance * self.scale) ** 2
        spreads = _weight_spreads(fit, self.samples, floor)
        tasks = []
        for i, (name, error) in enumerate(fit.errors.items()):
            a, *b = fit.block(i)
            w = fit.weights[name]
            target = np.array(b) / a
            without = _without(self, fit, name)
            evidence = _bic(without, self.samples) - bic
            share = (without.rss - fit.rss) / max(self.scale**2, 1e-300)
            tasks.append(
                WeightedTask(
                    name,
                    error.kind,
                    w,
                    a / w,
                    target,
                    error.convention,
                    evidence,
                    spreads[i],
                    float(np.clip(share, 0.0, 1.0)),
                )
            )
        gain, *rest = fit.coefficients[-(1 + len(self.reference.parts[1][0])) :]
        reference = WeightedTask(
            self.reference.name, self.reference.kind, 1.0, float(gain), np.array(rest) / gain
        )
        times = context.sweep.times
        return WeightedStack(
            robot=context.robot.source,
            tasks=(reference, *tasks),
            damping=fit.damping,
            relative_residual=float(np.sqrt(fit.rss) / max(self.scale, 1e-300)),
            t_start=float(times[self.frames[0]]),
            t_end=float(times[self.frames[-1]]),
            bic=bic,
            residual_rms=float(np.sqrt(fit.rss / max(self.measured.size, 1))),
        )


def _weight_spreads(fit: _Fit, samples: int, floor: float = 0.0) -> np.ndarray:
    """The standard deviations of the log-weights ``(n,)``: the diagonal of
    (max(RSS, floor) / n_eff) (JᵀJ)⁺, J the misfit's Jacobian in log(w, δ). The frames'
    residuals are correlated within a filter window, so the information counts the effective
    samples: m residuals in n_eff groups give σ² = RSS/m per residual and JᵀJ/(m/n_eff) of
    information. A weight the misfit does not see (J's column ≈ 0) has an infinite spread."""
    jacobian = fit.jacobian
    information = jacobian.T @ jacobian
    scale = np.sqrt(np.maximum(np.diag(information), 1e-300))
    normalised = information / np.outer(scale, scale)
    covariance = np.linalg.pinv(normalised, rcond=1e-10, hermitian=True) / np.outer(scale, scale)
    variance = np.diag(covariance) * max(fit.rss, floor) / max(samples, 1)
    spreads = np.sqrt(np.maximum(variance, 0.0))
    spreads[np.diag(information) <= 1e-300] = np.inf
    return spreads[: len(fit.weights)]


def _grow(problem: _Problem, fit: _Fit, pool: dict[str, _Error]) -> tuple[_Fit, dict[str, float]]:
    """Forward selection from ``fit``: while one does, add the candidate of ``pool`` whose
    addition (from :data:`START_WEIGHT`, the others' weights kept) lowers the BIC most. A
    candidate that is part of a chosen one's feature, or contains it (the CoM and its
    horizontal part, a frame's position and pose), replaces it rather than joins it: one
    feature has one weight and gain. Returns the fit and, of each candidate the last round
    tried, how much it raised the BIC (the margin by which it was left out)."""
    library = problem.context.library
    while True:
        trials = {}
        for name, error in pool.items():
            if name in fit.errors:
                continue
            kept = {
                n: e for n, e in fit.errors.items() if not _same_feature(library[n], library[name])
            }
            replaced = [fit.weights[n] for n in fit.errors if n not in kept]
            weights = {
                **{n: fit.weights[n] for n in kept},
                name: max(replaced, default=START_WEIGHT),
            }
            trials[name] = problem.fit({**kept, name: error}, weights, fit.damping)
        if not trials:
            return fit, {}
        bics = {n: _bic(trial, problem.samples) for n, trial in trials.items()}
        best = min(bics, key=bics.__getitem__)
        current = _bic(fit, problem.samples)
        if bics[best] >= current:
            return fit, {n: b - current for n, b in bics.items()}
        fit = trials[best]


def _eliminate(problem: _Problem, fit: _Fit) -> tuple[_Fit, dict[str, float]]:
    """Backward elimination from every candidate. While any is, drop the one whose gain is
    the most negative or whose weight the furthest below the regulariser's (1: every task of
    the IK weighs more); then, while one does, the one whose removal lowers the BIC most.
    The BIC counts the problem's effective samples (:func:`velocity_problem`). Returns the
    fit and, of each task dropped for the BIC, how much its removal lowered it."""
    samples = problem.samples
    dropped: dict[str, float] = {}
    while fit.errors:
        gains = fit.gains()
        signs = {n: min(fit.weights[n] - 1.0, gains[n]) for n in fit.errors}
        worst = min(signs, key=signs.__getitem__)
        if signs[worst] <= 0:
            fit = _without(problem, fit, worst)
            continue
        trials = {name: _without(problem, fit, name) for name in fit.errors}
        best = min(trials, key=lambda n: _bic(trials[n], samples))
        fall = _bic(fit, samples) - _bic(trials[best], samples)
        if fall <= 0:
            break
        dropped[best] = fall
        fit = trials[best]
    return fit, dropped


def _without(problem: _Problem, fit: _Fit, name: str) -> _Fit:
    """The fit without ``name``, from the weights and targets of ``fit`` (not moved)."""
    errors = {n: e for n, e in fit.errors.items() if n != name}
    return problem.fit(errors, fit.weights, fit.damping, rounds=0)


def _bic(fit: _Fit, samples: int) -> float:
    """The fit's :func:`_bic_of`, its coefficients, weights and δ counted."""
    return _bic_of(fit.rss, fit.coefficients.size + len(fit.weights) + 1, samples)


def _bic_of(rss: float, parameters: int, samples: int) -> float:
    """n log(RSS / n) + p log n over ``samples`` effective samples."""
    return samples * np.log(max(rss, 1e-300) / samples) + parameters * np.log(samples)


def _null_spaces(
    context: IdentificationContext, contacts: Sequence[str], frames: np.ndarray
) -> np.ndarray:
    """``(T, nv, k)`` orthonormal bases of the null space of the hard rows at each frame: the
    contacts' Jacobians and the joints at a limit (the number k is the smallest over frames;
    at frames with fewer hard rows the basis is cut to the best-conditioned k directions)."""
    robot = context.robot
    nv = robot.nv
    rows = [context.sweep.jacobians[name][frames] for name in contacts]
    locked = _at_limits(context, frames)
    selection = np.zeros((frames.size, nv, nv))
    index = np.arange(nv)
    selection[:, index, index] = locked
    hard = np.concatenate([*rows, selection], axis=1) if rows else selection
    _, singular, vt = np.linalg.svd(hard, full_matrices=True)
    scale = np.maximum(singular[:, :1], 1e-300)
    rank = np.sum(singular > 1e-9 * scale, axis=1)
    k = nv - int(np.max(rank))
    return np.transpose(vt[:, nv - k :, :], (0, 2, 1))


def _at_limits(context: IdentificationContext, frames: np.ndarray) -> np.ndarray:
    """``(T, nv)`` 1 where a joint sits at a position or velocity limit (root: never;
    :func:`~sotseq.identification.limits.joints_at_limits`)."""
    q, qdot = context.velocity.q[frames], context.velocity.qdot[frames]
    return joints_at_limits(context.robot, q, qdot).astype(float)
