"""Weighted-task identification: the inverse KKT of a weighted-QP differential IK.

A weighted IK (pink, placo, mink, :class:`~sotseq.simulation.generators.WeightedIKController`)
chooses at each frame

    q̇ = argmin Σᵢ wᵢ‖Jᵢ q̇ + λᵢ eᵢ‖² + δ‖q̇‖²   subject to   J_c q̇ = −λ_c e_c,

so its q̇ satisfies, in the null space N(t) of the hard rows J_c (contacts, and the joints
sitting at a position or velocity limit at that frame, which a QP's box holds),

    Nᵀ [Σᵢ wᵢ Jᵢᵀ(Jᵢ q̇ + λᵢ (sᵢ(q) − sᵢ*)) + δ q̇] = 0

(Englert, Vien & Toussaint, IJRR 2017). For a task whose error is linear in its target,
e = s(q) − s* with J = ∂s/∂q (frame positions, CoM, relative positions, postures), that is
linear in (wᵢ, aᵢ = wᵢλᵢ, bᵢ = wᵢλᵢsᵢ*, δ): one least-squares problem over all frames. The
reference task's weight is 1 (the posture regulariser's, :data:`REFERENCE`), which makes it
inhomogeneous. Tasks are chosen by backward elimination from every candidate: a candidate
whose weight comes out below the regulariser's, or whose gain non-positive, is no task of a
weighted IK and goes first, then one whose term in the stationarity does not stand out of
the residual left, then the one whose removal lowers the Bayesian information criterion
most, while one does. Then

    λᵢ = aᵢ / wᵢ,   sᵢ* = bᵢ / aᵢ,

and the weights are reported relative to the reference's.

Two things a controller decides that the stationarity must be written with are fitted as
hypotheses (:data:`HYPOTHESES`), the one leaving the smaller residual kept:

- the velocity: a continuous-time IK is seen through the filtered derivative; a controller
  solving one QP per sample and integrating its step (pink) satisfies the condition exactly
  with the forward step (q_{k+1} ⊖ q_k)/dt at q_k;
- a frame position's error: ``world``, p − p*; or ``body-log6``, the translation part of the
  body-frame log₆(T*⁻¹T) to the pose (R₀, p*) — pink's ``FrameTask`` with no orientation
  cost, R₀ the frame's orientation when the window starts, tried for the candidates whose
  library entry lists the ``body-log`` convention. That error is linear in p*, its Jacobian
  is not: each target is searched for (:func:`_refined_targets`).

Scope (issue 13 continues): the velocity level only; posture, CoM, relative positions and
frame positions (orientation, pose and gaze candidates are not tried); one stack per window;
weights need an exact velocity (noiseless motions); the strict-priority identifier
(:mod:`sotseq.identification.identify`) stays the default.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares, lsq_linear

from sotseq.errors import IdentificationError
from sotseq.identification.context import IdentificationContext
from sotseq.identification.limits import joints_at_limits
from sotseq.tasks import FramePositionTask, Task
from sotseq.threads import single_blas_thread

REFERENCE = "posture"  # the candidate whose weight the others are relative to
STAND_OUT = 3.0  # a task's term must exceed this many times the residual the fit leaves
TARGET_EVALUATIONS = 60  # residual evaluations refining the body-convention targets
# (velocity, frame-task error): a continuous-time IK seen through the filtered derivative,
# with world errors; a per-sample QP integrated forward (pink), with pink's body-frame
# errors; and the two mixed. World errors first: they cost one fit each.
HYPOTHESES = (
    ("filtered", "world"),
    ("forward", "world"),
    ("forward", "body"),
    ("filtered", "body"),
)
# a world-error hypothesis leaving less of the stationarity than this needs no body-frame one
# (whose target search costs ~20 fits): the project's own weighted IK leaves 0.1-2 %, pink's
# 5-16 % with world errors and 1e-9 with its own
EXPLAINED_RESIDUAL = 0.03
STRIDE_SECONDS = 0.02  # [s] frames used: one per stride (the filtered q̇ has nothing faster)


@dataclass(frozen=True)
class WeightedTask:
    """One task of a recognised weighted IK.

    Attributes:
        name, kind: the candidate.
        weight: wᵢ / w_reference.
        gain: λᵢ [1/s].
        target: sᵢ* (for the reference posture: in the joint directions the contacts and the
            tasks leave free only; elsewhere it is not identified).
        convention: the error fitted: ``world`` (s(q) − s*) or, for a frame position,
            ``body-log6`` (the translation of pink's body-frame log₆ to (R₀, p*)).
    """

    name: str
    kind: str
    weight: float
    gain: float
    target: np.ndarray
    convention: str = "world"


@dataclass(frozen=True)
class WeightedStack:
    """The weighted IK recognised in a window: its tasks (the reference included), the
    damping δ / w_reference, the residual left over the stationarity's scale, and the
    velocity hypothesis that fitted (``filtered`` or ``forward``, see :data:`HYPOTHESES`)."""

    robot: str
    tasks: tuple[WeightedTask, ...]
    damping: float
    relative_residual: float
    t_start: float
    t_end: float
    velocity: str = "filtered"

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.tasks]

    def task(self, name: str) -> WeightedTask:
        return next(t for t in self.tasks if t.name == name)


def linear_error(task: Task) -> bool:
    """Whether the task's error is s(q) − s* with J = ∂s/∂q (what this identifier fits)."""
    return type(task).error is Task.error and type(task).jacobian is Task.jacobian


@single_blas_thread
def identify_weighted(
    context: IdentificationContext,
    contacts: Sequence[str],
    start: int = 0,
    stop: int | None = None,
    reference: str = REFERENCE,
) -> WeightedStack:
    """The weighted IK behind frames ``[start, stop)`` of a prepared context.

    The hypotheses of :data:`HYPOTHESES` — how the controller's q̇ relates to the samples,
    and which error its frame-position tasks use — are fitted in turn (a body-frame one
    only while none so far leaves at most :data:`EXPLAINED_RESIDUAL`), and the one
    leaving the smallest relative residual is returned (it says which it is).

    Raises:
        IdentificationError: the library has no ``reference`` candidate with a linear error.
    """
    library = context.library
    if reference not in library.names or not linear_error(library[reference]):
        raise IdentificationError(
            f"weighted identification needs a {reference!r} candidate (posture) as the weight "
            "reference"
        )
    if context.span != (0, context.motion.n_frames):
        raise IdentificationError(
            "weighted identification needs a context swept over the whole motion "
            "(prepare_identification without moving_only)"
        )
    stop = context.motion.n_frames if stop is None else stop
    stride = max(1, round(STRIDE_SECONDS / context.dt))
    frames = np.arange(start, stop - 1, stride)
    null = _null_spaces(context, contacts, frames)
    candidates = [
        name
        for name in library.names
        if name not in contacts and name != reference and linear_error(library[name])
    ]
    # the velocity estimate's errors are correlated over its filter window: one sample each
    samples = max(round((stop - start) / max(context.velocity.window, 1)), 2)
    body = [  # the candidates whose library entry asks for pink's body-frame error
        name
        for name in candidates
        if isinstance(task := library[name], FramePositionTask) and "body-log" in task.conventions
    ]
    kinematics: dict[str, tuple[list[Any], np.ndarray]] = {}
    stacks: list[WeightedStack] = []
    for velocity, convention in HYPOTHESES:  # the cheap ones first
        if convention == "body":
            if min(stacks, key=_residual).relative_residual <= EXPLAINED_RESIDUAL:
                break  # explained with world errors: no target search
            kinematics = kinematics or _frame_kinematics(context, body, frames)
        frames_used = kinematics if convention == "body" else {}
        stacks.append(
            _hypothesis(
                context, reference, candidates, frames, null, samples, velocity, frames_used
            )
        )
    return min(stacks, key=_residual)


def _residual(stack: WeightedStack) -> float:
    return stack.relative_residual


def _hypothesis(
    context: IdentificationContext,
    reference: str,
    candidates: list[str],
    frames: np.ndarray,
    null: np.ndarray,
    samples: int,
    velocity: str,
    kinematics: dict[str, tuple[list[Any], np.ndarray]],
) -> WeightedStack:
    """The stack under one hypothesis: its velocity, and the frame positions fitted with the
    body-frame error (those of ``kinematics``; none: every error is the world one)."""
    qdot = _velocity(context, frames, velocity)
    body = set(kinematics)
    base = _regressors(context, reference, frames, null, qdot)
    damping = np.einsum("tvk,tv->tk", null, qdot)[..., None]  # Nᵀ q̇: δ's column
    rhs = -base[:, :, 0].ravel()  # the reference's w = 1 term
    fixed = [base[:, :, 1:], damping]
    world = {name: _regressors(context, name, frames, null, qdot) for name in candidates}
    # body targets: each refined alone with the regulariser, from where its frame ends; the
    # chosen ones refined together after the elimination (their Jacobians move with them)
    targets = {name: _final_position(context, name, frames) for name in body}

    def blocks_at(names: list[str], trial: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return _blocks(names, kinematics, world, null, qdot, {**targets, **trial})

    for name in body:
        targets.update(
            _refined_targets(
                fixed, rhs, [name], {name}, targets, lambda t, n=[name]: blocks_at(n, t)
            )
        )
    if len(body) > 1:  # then together: alone, each one's fit misses the others
        every = sorted(body)
        targets.update(
            _refined_targets(fixed, rhs, every, body, targets, lambda t: blocks_at(every, t))
        )
    blocks = _blocks(candidates, kinematics, world, null, qdot, targets)
    blocks = {name: block for name, block in blocks.items() if _moves(block, base)}
    chosen = _eliminate(fixed, blocks, rhs, samples)
    if body & set(chosen):
        together = body & set(chosen)
        targets.update(
            _refined_targets(fixed, rhs, chosen, together, targets, lambda t: blocks_at(chosen, t))
        )
        blocks.update(blocks_at(chosen, {}))
    fit = _solve(fixed, [blocks[name] for name in chosen], rhs)
    conventions = {name: "body-log6" if name in body else "world" for name in chosen}
    return _stack(context, reference, chosen, fit, rhs, frames, velocity, conventions)


def _refined_targets(
    fixed: list[np.ndarray],
    rhs: np.ndarray,
    candidates: list[str],
    body: set[str],
    targets: dict[str, np.ndarray],
    blocks_at: Any,
) -> dict[str, np.ndarray]:
    """The targets of the ``body`` candidates that minimise the residual of the fit of the
    ``candidates``, each target a parameter of its own error and Jacobian (variable
    projection: at each trial the weights and gains are solved for, bounded to be positive —
    unbounded, a target 3 mm off already fits better with a negative weight than the truth's
    neighbourhood, and the search runs away; scipy's least_squares)."""
    names = sorted(body)
    fixed_columns = sum(f.shape[-1] for f in fixed)

    def residual(vector: np.ndarray) -> np.ndarray:
        trial = {name: vector[3 * i : 3 * i + 3] for i, name in enumerate(names)}
        blocks = blocks_at(trial)
        columns = []
        for name in candidates:
            block = blocks[name]
            if name in body:  # the error at the trial target: e = c + M p*
                block = np.concatenate(
                    [block[..., :1], block[..., 1:2] + block[..., 2:] @ trial[name][:, None]],
                    axis=2,
                )
            columns.append(block)
        matrix = np.concatenate([c.reshape(-1, c.shape[-1]) for c in [*fixed, *columns]], axis=1)
        norms = np.linalg.norm(matrix, axis=0)
        norms[norms == 0] = 1.0
        # weights and gains of a weighted IK are positive: only such fits count
        lower = np.full(matrix.shape[1], -np.inf)
        lower[fixed_columns:] = 0.0
        solution = lsq_linear(matrix / norms, rhs, bounds=(lower, np.inf), method="bvls")
        return rhs - (matrix / norms) @ solution.x

    start = np.concatenate([targets[name] for name in names])
    result = least_squares(residual, start, x_scale=0.01, max_nfev=TARGET_EVALUATIONS)
    return {name: result.x[3 * i : 3 * i + 3] for i, name in enumerate(names)}


def _blocks(
    candidates: list[str],
    kinematics: dict[str, tuple[list[Any], np.ndarray]],
    world: dict[str, np.ndarray],
    null: np.ndarray,
    qdot: np.ndarray,
    targets: dict[str, np.ndarray],
) -> dict[str, np.ndarray]:
    """Every candidate's columns: body-convention ones at their current targets."""
    return {
        name: _body_regressors(kinematics[name], null, qdot, targets[name])
        if name in kinematics
        else world[name]
        for name in candidates
    }


def _velocity(context: IdentificationContext, frames: np.ndarray, kind: str) -> np.ndarray:
    """q̇ at ``frames``: the filtered estimate, or the forward step (q_{k+1} ⊖ q_k)/dt that a
    controller solving one QP per sample and integrating it (pink) applied at q_k."""
    if kind == "filtered":
        return context.velocity.qdot[frames]
    q, model = context.motion.q, context.robot.model
    return np.array([pin.difference(model, q[k], q[k + 1]) for k in frames]) / context.dt


def _final_position(context: IdentificationContext, name: str, frames: np.ndarray) -> np.ndarray:
    """Where the frame ends: the first guess of a body-convention target."""
    return np.array(context.sweep.features[name][frames[-1]][:3])


def _frame_kinematics(
    context: IdentificationContext, names: list[str], frames: np.ndarray
) -> dict[str, tuple[list[Any], np.ndarray]]:
    """Each frame position's placements and body (LOCAL) Jacobians ``(T, 6, nv)`` at
    ``frames``: what its body-frame error needs, whatever its target. The sweep records both
    for a candidate whose conventions include ``body-log`` (its rotation and LOCAL Jacobian
    extras, beside its position)."""
    rows = frames - context.sweep.first
    kinematics = {}
    for name in names:
        extras = context.sweep.extras[name]
        positions = context.sweep.features[name][rows]
        rotations = extras["rotation"][rows]
        poses = [pin.SE3(r, p) for r, p in zip(rotations, positions, strict=True)]
        kinematics[name] = (poses, extras["local_jacobian"][rows])
    return kinematics


def _body_regressors(
    kinematics: tuple[list[Any], np.ndarray],
    null: np.ndarray,
    qdot: np.ndarray,
    target: np.ndarray,
) -> np.ndarray:
    """``(T, k, 5)`` the columns of (w, a, b = a p*) for a frame position whose error is the
    translation of pink's body-frame log₆(T*⁻¹T) to the pose T* = (R₀, p*), R₀ the frame's
    orientation at the window's first frame: e = −V⁻¹(θ)R₀ᵀ(p − p*), linear in p* as
    e = c + M p*; its Jacobian −[Jlog₆(T*⁻¹T) J_b]₀:₃ depends on p* too, and is taken at
    ``target`` (:func:`_refined_targets` moves it)."""
    poses, local = kinematics
    pose = pin.SE3(poses[0].rotation.copy(), np.asarray(target, float))
    columns = np.zeros((len(poses), null.shape[2], 5))
    for i, placement in enumerate(poses):
        relative = pose.actInv(placement)
        jacobian = -(pin.Jlog6(relative) @ local[i])[:3]
        rotation = relative.rotation
        # M: e is linear in p* with slope V⁻¹(θ) R₀ᵀ (log₆'s translation part is linear)
        slope = (
            np.column_stack([pin.log6(pin.SE3(rotation, axis)).linear for axis in np.eye(3)])
            @ pose.rotation.T
        )
        error = -pin.log6(relative).linear
        projected = null[i].T @ jacobian.T  # NᵀJᵀ (k, 3)
        columns[i, :, 0] = projected @ (jacobian @ qdot[i])
        columns[i, :, 1] = projected @ (error - slope @ target)
        columns[i, :, 2:] = projected @ slope
    return columns


def _term(block: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """A task's term of the stationarity, Nᵀ wJᵀ(Jq̇ + λ(s − s*)), at every frame."""
    return block.reshape(-1, block.shape[-1]) @ coefficients


def _moves(block: np.ndarray, base: np.ndarray) -> bool:
    """Whether a candidate moves in the hard rows' null space at all (a feature the contacts
    hold, the feet's distance, has no column there)."""
    scale = np.linalg.norm(base[:, :, 2:])
    return bool(np.linalg.norm(block[:, :, 2:]) > 1e-6 * scale)


def _eliminate(
    fixed: list[np.ndarray], blocks: dict[str, np.ndarray], rhs: np.ndarray, samples: int
) -> list[str]:
    """Backward elimination from every candidate. While any is, drop the one whose weight is
    the furthest below the regulariser's or whose gain the most negative (the reference is
    the regulariser: every task weighs more); then, while any is, the one whose term stands
    least out of the residual (:data:`STAND_OUT`: a residual that is model error, not white
    noise, is partly absorbed by any further candidate); then, while one does, the one whose
    removal lowers the BIC most. (Forward selection takes a CoM first: it moves with every
    limb, so alone it explains more than any one hand, and the hands never displace it.)
    The BIC counts ``samples`` effective samples: one per window of the velocity filter,
    over which the errors of the estimate, shared by all of a frame's rows, are correlated.
    """
    chosen = list(blocks)
    while chosen:
        fit = _solve(fixed, [blocks[name] for name in chosen], rhs)
        # a weight below the regulariser's (1) or a non-positive gain: no task of a weighted IK
        signs = [min(fit.block(i)[0] - 1.0, fit.block(i)[1]) for i in range(len(chosen))]
        if min(signs) <= 0:
            chosen.pop(int(np.argmin(signs)))
            continue
        terms = [np.linalg.norm(_term(blocks[name], fit.block(i))) for i, name in enumerate(chosen)]
        if min(terms) < STAND_OUT * np.sqrt(fit.rss):
            chosen.pop(int(np.argmin(terms)))
            continue
        bic = _bic(fit, samples)
        trials = []
        for i in range(len(chosen)):
            rest = chosen[:i] + chosen[i + 1 :]
            trials.append(_bic(_solve(fixed, [blocks[name] for name in rest], rhs), samples))
        best = int(np.argmin(trials))
        if trials[best] >= bic:
            break
        chosen.pop(best)
    return chosen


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


def _regressors(
    context: IdentificationContext,
    name: str,
    frames: np.ndarray,
    null: np.ndarray,
    qdot: np.ndarray,
) -> np.ndarray:
    """``(T, k, 2 + dim)`` the columns of (w, a, b) for candidate ``name``:
    NᵀJᵀJq̇, NᵀJᵀs and −NᵀJᵀ."""
    jacobian = context.sweep.jacobians[name][frames]  # (T, f, nv)
    feature = context.sweep.features[name][frames]  # (T, f)
    projected = np.einsum("tvk,tfv->tkf", null, jacobian)  # NᵀJᵀ (T, k, f)
    task_velocity = np.einsum("tfv,tv->tf", jacobian, qdot)
    return np.concatenate(
        [
            np.einsum("tkf,tf->tk", projected, task_velocity)[..., None],
            np.einsum("tkf,tf->tk", projected, feature)[..., None],
            -projected,
        ],
        axis=2,
    )


@dataclass(frozen=True)
class _Fit:
    coefficients: np.ndarray  # fixed columns first, then each block's (w, a, b…)
    fixed_columns: int
    block_sizes: tuple[int, ...]
    rss: float

    def block(self, i: int) -> np.ndarray:
        start = self.fixed_columns + sum(self.block_sizes[:i])
        return self.coefficients[start : start + self.block_sizes[i]]


def _solve(fixed: list[np.ndarray], blocks: list[np.ndarray], rhs: np.ndarray) -> _Fit:
    columns = [c.reshape(-1, c.shape[-1]) for c in [*fixed, *blocks]]
    matrix = np.concatenate(columns, axis=1)
    norms = np.linalg.norm(matrix, axis=0)
    norms[norms == 0] = 1.0
    scaled, *_ = np.linalg.lstsq(matrix / norms, rhs, rcond=None)
    coefficients = scaled / norms
    residual = rhs - matrix @ coefficients
    return _Fit(
        coefficients,
        sum(c.shape[-1] for c in fixed),
        tuple(b.shape[-1] for b in blocks),
        float(residual @ residual),
    )


def _bic(fit: _Fit, samples: int) -> float:
    """n log(RSS / n) + p log n over ``samples`` effective samples."""
    parameters = fit.coefficients.size
    return samples * np.log(max(fit.rss, 1e-300) / samples) + parameters * np.log(samples)


def _stack(
    context: IdentificationContext,
    reference: str,
    chosen: list[str],
    fit: _Fit,
    rhs: np.ndarray,
    frames: np.ndarray,
    velocity: str,
    conventions: dict[str, str],
) -> WeightedStack:
    library = context.library
    dim = library[reference].dim
    reference_gain = float(fit.coefficients[0])
    reference_target = fit.coefficients[1 : 1 + dim] / reference_gain
    tasks = [
        WeightedTask(
            reference, library[reference].kind, 1.0, reference_gain, reference_target, "world"
        )
    ]
    for i, name in enumerate(chosen):
        w, a, *b = fit.block(i)
        kind = library[name].kind
        tasks.append(WeightedTask(name, kind, float(w), a / w, np.array(b) / a, conventions[name]))
    times = context.sweep.times
    return WeightedStack(
        robot=context.robot.source,
        tasks=tuple(tasks),
        damping=float(fit.coefficients[1 + dim]),
        relative_residual=float(np.sqrt(fit.rss / max(rhs @ rhs, 1e-300))),
        t_start=float(times[frames[0]]),
        t_end=float(times[frames[-1]]),
        velocity=velocity,
    )
