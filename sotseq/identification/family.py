"""Which controller family made a window: a strict-priority stack or a weighted QP.

A stack whose tasks all follow the exponential law and which ends with the posture
regulariser is what a soft controller leaves (pink, placo, mink, this project's weighted IK:
a regulariser under tasks of comparable weights) as well as what a strict-priority stack with a
regulariser at its bottom leaves. Both families are fitted on the same quantity — the joint
velocity, in the null space of the contacts and of the joints at a limit, at the frames
:func:`~sotseq.identification.weighted.velocity_problem` samples — and compared by the
Bayesian information criterion over the same effective samples:

- the strict-priority stack predicts, at the observed configuration, the velocity of its
  tasks in priority order, each task's wanted feature velocity −λᵢ eᵢ(q) resolved in what the
  tasks above leave free (pseudo-inverses, eq. 4), the regulariser's in what is left;
- the weighted QP predicts H(w)⁻¹ g (:mod:`sotseq.identification.weighted`), its tasks found
  from the strict stack's by forward selection and backward elimination.

The weighted QP is kept when its BIC is the lower, and reported as a :class:`Stack` of
family ``weighted-qp``: each task with its weight relative to the regulariser's (``null``,
with the reason, when the motion does not determine it), gain and target, the tasks in
decreasing weight.

The acceleration-level families (TSID) are not fitted as weighted QPs: a window whose stack
follows the second-order or minimum-jerk model stays strict unless the weighted QP is sure
(:data:`SURE`) and surer, the two misfits being on different scales.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sotseq.identification.context import FAMILIES, IdentificationContext
from sotseq.identification.projector import _norms_after
from sotseq.identification.stack import RecognisedTask, Stack
from sotseq.identification.weighted import (
    REFERENCE,
    WEIGHT_SPREAD,
    WeightedStack,
    WeightedTask,
    _bic_of,
    _Error,
    _Problem,
    identify_weighted,
    linear_error,
    velocity_problem,
)
from sotseq.identification.window import _Window, checked_target, task_frames
from sotseq.simulation.controller import SINGULAR_THRESHOLD
from sotseq.tasks import FramePositionTask, GazeTask

STRICT_FAMILY, WEIGHTED_FAMILY = FAMILIES[1:]
SURE = 0.9  # a stack this confident is exact nine times in ten (issue 13's bar)
STRONG_EVIDENCE = 10.0  # a BIC rise of this without a task: very strong evidence (Kass–Raftery)


def soft(stack: Stack, chosen: Stack, context: IdentificationContext) -> bool:
    """Whether the velocity-level strict ``stack`` is one a weighted QP may have left: its
    tasks exponential, the library with the weights' reference (the posture, with a linear
    error), and the stack ending with the posture regulariser — or the stack chosen for the
    window (``chosen``, perhaps of another model) not sure (confidence below :data:`SURE`):
    a regulariser too weak to be selected leaves a weighted QP's tasks looking like a strict
    stack's, with side effects that no strict stack fits, or motion that none explains (a
    strict stack of the weighted IK's four tasks left 29 % of noiseless `qp-hands-gaze-com`
    seed 7 unexplained, at confidence 0.71)."""
    library = context.library
    if not stack.tasks or REFERENCE not in library.names:
        return False
    if not linear_error(library[REFERENCE]):
        return False
    if not all(t.model in ("exponential", "posture-regulariser") for t in stack.tasks):
        return False
    regularised = stack.tasks[-1].name == REFERENCE and len(stack.tasks) > 1
    return regularised or chosen.confidence < SURE


def weighted_family(
    context: IdentificationContext,
    strict: Stack,
    start: int,
    stop: int,
    contacts: Sequence[str],
    forced: bool = False,
) -> tuple[WeightedStack | None, bool]:
    """The weighted QP of frames ``[start, stop)`` and whether it explains the velocities
    better than ``strict`` (always True when ``forced``: the settings ask for it; None and
    False when nothing moves in the contacts' null space)."""
    problem = velocity_problem(context, contacts, start, stop)
    if not forced and not problem.moving:  # nothing for a weighted QP to predict
        return None, False
    weighted = identify_weighted(
        context, contacts, start, stop, candidates=strict.names, problem=problem
    )
    if forced:
        return weighted, True
    return weighted, bool(weighted.bic < strict_bic(problem, strict))


def strict_bic(problem: _Problem, stack: Stack) -> float:
    """The BIC of the strict stack's velocity prediction (module doc) over the problem's
    effective samples, counting each task's target and gain as the weighted fit does."""
    predicted = strict_prediction(problem, stack)
    residual = problem.measured - predicted
    parameters = sum(t.target.size + 1 for t in stack.tasks)
    return _bic_of(float(np.sum(residual * residual)), parameters, problem.samples)


def strict_prediction(problem: _Problem, stack: Stack) -> np.ndarray:
    """``(T, k)`` the strict stack's joint velocity in the null-space coordinates of the
    problem: its held features kept still, then each task's −λ e(q) in priority order (the
    posture regulariser's last), resolved with batched pseudo-inverses in what the levels
    above leave free."""
    context = problem.context
    frames, k = problem.frames, problem.null.shape[2]
    z = np.zeros((frames.size, k))
    free = np.broadcast_to(np.eye(k), (frames.size, k, k)).copy()
    rows = frames - context.sweep.first
    levels: list[tuple[np.ndarray, np.ndarray | None]] = [
        # the held features first, kept still; contacts are in the null space already
        (context.sweep.jacobians[c.name][rows], None)
        for c in stack.constraints
        if c.reason in ("held", "balance")
    ]
    for task in stack.tasks:
        jacobian, error = _strict_error(problem, task)
        levels.append((jacobian, -task.gain * error))
    for jacobian, wanted in levels:
        tilde = np.einsum("tfv,tvk->tfk", jacobian, problem.null)
        matrix = tilde @ free
        inverse = _pseudo_inverses(matrix)
        change = -np.einsum("tfk,tk->tf", tilde, z) + (0.0 if wanted is None else wanted)
        z = z + np.einsum("tkf,tf->tk", inverse, change)
        free = free - inverse @ matrix
    return z


def _pseudo_inverses(matrix: np.ndarray) -> np.ndarray:
    """Batched pseudo-inverses ``(T, k, f)`` of ``(T, f, k)``, singular values below the
    strict controller's absolute :data:`~sotseq.simulation.controller.SINGULAR_THRESHOLD`
    dropped: a level the levels above (or the contacts) already fix — the feet's distance —
    has a Jacobian of rounding errors there, which a relative cut would invert."""
    u, s, vt = np.linalg.svd(matrix, full_matrices=False)
    inverse = np.where(s > SINGULAR_THRESHOLD, 1.0 / np.where(s > 0, s, 1.0), 0.0)
    return np.swapaxes(vt, -1, -2) @ (inverse[..., None] * np.swapaxes(u, -1, -2))


def _strict_error(problem: _Problem, task: RecognisedTask) -> tuple[np.ndarray, np.ndarray]:
    """J ``(T, f, nv)`` and e ``(T, f)`` of a recognised strict task at its fitted target:
    a gaze's image-plane error, a frame position's body-frame log under ``body-log`` (its
    target rotation taken as the frame's at the window's start), s(q) − s* otherwise."""
    context, frames = problem.context, problem.frames
    if task.name == problem.reference.name:
        error = problem.reference
    else:
        candidate = context.library[task.name]
        if isinstance(candidate, GazeTask):
            error = _Error.of(context, task.name, frames, "world", "image-plane")
        elif isinstance(candidate, FramePositionTask) and task.convention == "body-log":
            error = _Error.of(context, task.name, frames, "body-log6", "")
        else:
            error = _Error.of(context, task.name, frames, "world", "")
        if error.target is not None:
            error = error.at(np.asarray(task.target[:3], float))
    jacobian, offset, slope = error.parts
    target = np.asarray(task.target, float)
    return jacobian, offset + np.einsum("tfd,d->tf", slope, target)


def weighted_stack(
    strict: Stack, weighted: WeightedStack, window: _Window, projector: np.ndarray
) -> Stack:
    """``weighted`` as a :class:`Stack` of family ``weighted-qp`` over the window of
    ``strict`` (its constraints, held joints and times kept): tasks in decreasing weight, the
    regulariser last; ``unexplained`` the share of the velocities' energy left
    (relative residual²); each task's confidence min(evidence / :data:`STRONG_EVIDENCE`, 1),
    the stack's (1 − unexplained) times the weakest task's — or, if lower, the same measure
    of the margin by which the closest candidate was left out (``weighted.rival_margin``): a
    set is no surer than its closest call either way."""
    reference, *others = weighted.tasks
    ordered = [*sorted(others, key=lambda t: -t.weight), reference]
    unexplained = float(weighted.relative_residual**2)
    recognised = [_recognised(task, i, weighted, window) for i, task in enumerate(ordered)]
    weakest = min((t.confidence for t in recognised), default=1.0)
    weakest = min(weakest, max(weighted.rival_margin, 0.0) / STRONG_EVIDENCE)
    jacobians = [window.jacobian(t.name) for t in ordered]
    norms = _norms_after(projector, jacobians, window.qdot, window.settings.rcond)
    energy = np.array([np.sum(n * n) for n in norms])
    ratios = energy / max(float(energy[0]), 1e-300)
    return Stack(
        robot=strict.robot,
        tasks=tuple(recognised),
        constraints=strict.constraints,
        limited_joints=strict.limited_joints,
        remaining_ratio=ratios,
        unexplained=unexplained,
        confidence=float(np.clip(1.0 - unexplained, 0.0, 1.0) * weakest),
        noise_std=strict.noise_std,
        t_start=strict.t_start,
        t_end=strict.t_end,
        # before any projection as the strict stack has it, then after the constraints…
        projected_norms=np.array([strict.projected_norms[0], *norms]),
        times=strict.times,
        projection_times=strict.projection_times,
        near_misses=(),
        family=WEIGHTED_FAMILY,
        damping=weighted.damping,
        velocity=strict.velocity,
        sweep=strict.sweep,
    )


def _recognised(
    task: WeightedTask, priority: int, weighted: WeightedStack, window: _Window
) -> RecognisedTask:
    """A weighted task as a recognised one (``residual_rms``: the stack's velocity misfit
    [rad/s]; ``explained``: what the fit loses without it)."""
    unexplained, residual_rms = weighted.relative_residual**2, weighted.residual_rms
    candidate = window.context.library[task.name]
    direction, unknown = checked_target(window, candidate, task.target, task.gain, {})
    if task.weight_spread > WEIGHT_SPREAD:
        unknown["weight"] = (
            f"the motion determines the weight only within a factor "
            f"{np.exp(min(task.weight_spread, 700.0)):.3g} (one standard deviation): a task "
            "that competes with the regulariser alone, or held at a bound of the search"
        )
    confidence = 1.0 if task.name == REFERENCE else min(task.evidence / STRONG_EVIDENCE, 1.0)
    frame, other_frame = task_frames(candidate)
    return RecognisedTask(
        name=task.name,
        kind=task.kind,
        frame=frame,
        other_frame=other_frame,
        priority=priority,
        target=np.array(task.target),
        gain=task.gain,
        model=WEIGHTED_FAMILY,
        residual_rms=residual_rms,
        r2=1.0 - unexplained,
        explained=task.share,
        confidence=float(max(confidence, 0.0)),
        target_direction=direction,
        unidentifiable=unknown,
        convention={"body-log6": "body-log"}.get(task.convention, task.convention),
        weight=task.weight,
    )
