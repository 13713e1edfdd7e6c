"""Task identification: the stack of tasks behind a motion (paper §III, the reverse step).

Given q(t), :func:`identify_stack`

1. estimates q̇ with a Savitzky–Golay filter on the manifold and runs one kinematics sweep:
   every candidate's feature and Jacobian at every frame, stacked into ``(T, m, nv)`` arrays
   that every later step reuses (:func:`~sotseq.identification.context.prepare_identification`);
2. puts the known contacts and the *held* features in the projector from the start. A feature
   is held when it stays still although the joints that move it move: the displacement it
   shows is a small fraction of the displacement its joints would give it without cancelling
   (a CoM kept in place while the legs compensate an arm; :mod:`sotseq.identification.window`).
   So do the joints held at a limit, on the frames they sit there
   (:mod:`sotseq.identification.limits`). Without these the projected motion never vanishes
   (:mod:`sotseq.identification.projector`);
3. loops (§III-A): among the candidates that still show motion in the current null space,
   selects the one whose feature trajectory the task model fits best, pushes it on the stack
   and projects its Jacobian out, P ← P − (JP)⁺(JP) (eq. 4, batched over time), until the
   remaining motion is insignificant — against the noise floor and against the motion before
   any selection (:mod:`sotseq.identification.selection`). When the stack ends with a posture
   regulariser, the regulariser is refitted without each task above it: a task whose removal
   leaves its fit as good is the regulariser's side effect (pink's posture cost dragging the
   other hand), left out and the selection run again, once (:func:`_needed`);
4. reports each selected task's fitted parameters (target, gain) and the remaining-motion ratio
   after every selection, the curve of Fig. 7 (:mod:`sotseq.identification.stack`).

Fits are made on each candidate's *observed* feature trajectory, which for an achieved task of a
strict-priority stack is exponential whatever its rank, rather than on its projected motion
(which for a lower task mixes its own decay with the higher tasks'). The null-space projection
decides which candidates are still needed, the fit decides which of them comes first
(:mod:`sotseq.identification.window`). :func:`identify_window` chooses the task model per window
among those of :mod:`sotseq.identification.task_models`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np

from sotseq.errors import MotionError, SotseqError
from sotseq.identification.context import (
    AUTO_MODEL,
    IdentificationContext,
    IdentificationSettings,
    prepare_identification,
)
from sotseq.identification.family import (
    STRICT_FAMILY,
    SURE,
    WEIGHTED_FAMILY,
    soft,
    weighted_family,
    weighted_stack,
)
from sotseq.identification.limits import (
    joints_at_limits,
    limit_rows,
    limited_joint_names,
    widened,
)
from sotseq.identification.projector import (
    _constraint_projector,
    _norms_after,
    _projector_update,
)
from sotseq.identification.regulariser import _posture_regulariser
from sotseq.identification.selection import _select_tasks, _Selection, _start_selection
from sotseq.identification.stack import HeldConstraint, Stack
from sotseq.identification.window import _held_constraints, _recognised, _Window
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary
from sotseq.threads import single_blas_thread

MIN_FRAMES = 10  # fewer frames cannot show a decay, whatever the filter
EXPLAINED_ENOUGH = 0.05  # an exponential stack leaving less of the motion than this is kept
FIT_SHARE_FLOOR = 0.5  # a stack whose tasks fit worse than this explains nothing


@single_blas_thread
def identify_window(
    context: IdentificationContext,
    start: int = 0,
    stop: int | None = None,
    contacts: Sequence[str] = (),
    constraints: Sequence[str] = (),
    stack_continues: bool = False,
) -> Stack:
    """Identify the stack of tasks on frames ``[start, stop)`` of a prepared context.

    With ``settings.model = "auto"`` the task model is chosen for the window, as the
    controller that made it is one: the exponential (velocity-resolved stack, the paper's
    model) is kept when its stack explains the motion (:data:`EXPLAINED_ENOUGH`) with tasks
    that fit (:func:`_fit_share` ≥ 0.9); otherwise the minimum-jerk and second-order models
    are tried too. Among the stacks that explain the motion with tasks that fit at all
    (:data:`FIT_SHARE_FLOOR`, and no task with confidence 0: a regulariser at χ ≥ 3 does not
    fit, whatever share the others explain) the one with the fewest tasks wins — a richer
    model fits side effects too, and must not win by adding tasks — then the better-fitting,
    then the simpler model; if none does, the one explaining most with the best-fitting
    tasks. Robot logs cost one identification, other motions three.

    Then the controller family (``settings.family``, :mod:`sotseq.identification.family`):
    where the exponential stack has exponential tasks over the posture regulariser (or the
    chosen stack is not sure, below :data:`SURE`), it may be a weighted QP's; one is fitted
    from its tasks and reported instead when it explains the joint velocities better (a lower
    BIC on the same samples) — unless the stack chosen above follows another model and the
    weighted QP's confidence is below :data:`SURE` or the other's.

    Args:
        context: from :func:`prepare_identification`.
        start, stop: the frame window, inside ``context.span`` (the whole motion unless the
            context swept only its moving span).
        contacts: candidate names known to be held contacts (put in the projector first).
        constraints: other candidate names to hold; held features are detected as well.
        stack_continues: the window's stack goes on after ``stop`` (a window cut short inside
            one segment, as an online decision's first 0.2 s): its last frames blend in no
            other stack's and are fitted too (:class:`~sotseq.identification.window._Window`).
    """
    identify = functools.partial(
        _identify_with,
        context,
        start=start,
        stop=stop,
        contacts=contacts,
        constraints=constraints,
        stack_continues=stack_continues,
    )
    chosen, velocity_level = _strict_stacks(identify, context.settings.model)
    family = context.settings.family
    if family == STRICT_FAMILY or velocity_level is None:
        return chosen
    if family != WEIGHTED_FAMILY and not soft(velocity_level, chosen, context):
        return chosen
    stop = context.span[1] if stop is None else stop
    weighted, better = weighted_family(
        context, velocity_level, start, stop, contacts, forced=family == WEIGHTED_FAMILY
    )
    if weighted is None or not better:
        return chosen
    window = _Window(context, start, stop, "exponential", stack_continues)
    _, projector = _constraint_projection(window, velocity_level.constraints)
    found = weighted_stack(velocity_level, weighted, window, projector)
    # a stack of another model (second-order, minimum-jerk) is not on the velocities' scale:
    # it stays unless the weighted QP is sure (SURE) and surer
    sure = found.confidence >= SURE and found.confidence > chosen.confidence
    keep = chosen is not velocity_level and not sure
    return chosen if keep and family != WEIGHTED_FAMILY else found


def _strict_stacks(identify: Callable[[str], Stack], model: str) -> tuple[Stack, Stack | None]:
    """The strict-priority stack of a window with the task model ``model``, or, for
    ``auto``, the one chosen as :func:`identify_window` says; and the exponential
    (velocity-level) stack, which a weighted QP competes with (None when ``model`` is
    another)."""
    if model != AUTO_MODEL:
        stack = identify(model)
        return stack, stack if model == "exponential" else None
    first = identify("exponential")
    if first.unexplained <= EXPLAINED_ENOUGH and _fit_share(first) >= 0.9:
        return first, first
    stacks = [first]
    for other in ("minimum-jerk", "second-order"):
        stacks.append(identify(other))
    explaining = [
        stack
        for stack in stacks
        if stack.unexplained <= EXPLAINED_ENOUGH
        and _fit_share(stack) >= FIT_SHARE_FLOOR
        and all(t.confidence > 0 for t in stack.tasks)
    ]
    if explaining:  # the fewest tasks explaining the motion; max keeps the simplest of equals
        best = max(explaining, key=lambda stack: (-len(stack.tasks), _fit_share(stack)))
    else:
        best = max(stacks, key=lambda stack: (1.0 - stack.unexplained) * _fit_share(stack))
    return best, first


def _fit_share(stack: Stack) -> float:
    """The motion a stack explains, weighted by how well each task fits, over all it explains,
    Σᵢ eᵢ cᵢ / Σᵢ eᵢ (eᵢ a task's explained share, cᵢ its confidence; 0 when Σᵢ eᵢ ≤ 0):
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
    stack_continues: bool = False,
) -> Stack:
    """:func:`identify_window` with one task model: the constraints' projector, the selection
    loop, the stack. A task the posture regulariser below it explains as well
    (:func:`_needed` < 0.5: its side effect) is left out and the selection run again, once:
    a stack still carrying such a task is kept, doubtful (its confidence says so)."""
    stop = _checked_window(context, start, stop, contacts, constraints)
    window = _Window(context, start, stop, model, stack_continues)
    held, limited, projector = _constraints(window, contacts, constraints)
    selection = _selected(window, held, projector)
    ratios = _regulariser_ratios(selection)
    redundant = [name for name, ratio in ratios.items() if _needed(ratio) < 0.5]
    if redundant:  # the regulariser's side effect: left out, the selection run again
        window.forget(selection.selected[-1])  # the regulariser's fit is refitted
        selection = _selected(window, held, projector, min(redundant, key=ratios.__getitem__))
        ratios = _regulariser_ratios(selection)
    return _recognised_stack(selection, held, limited, ratios)


def _selected(
    window: _Window, held: list[HeldConstraint], projector: np.ndarray, excluded: str = ""
) -> _Selection:
    """The selection loop run on ``window`` from the constraints' projector, the candidate
    ``excluded`` (if any) left out."""
    selection = _start_selection(window, [c.name for c in held], projector)
    if excluded:
        selection.taken.add(excluded)
    _select_tasks(selection)
    return selection


def _checked_window(
    context: IdentificationContext,
    start: int,
    stop: int | None,
    contacts: Sequence[str],
    constraints: Sequence[str],
) -> int:
    """The window's end frame (the motion's end for None), once the window is inside the
    motion, long enough to show a decay (two velocity-filter windows, at least
    :data:`MIN_FRAMES`) and its contacts and constraints are candidates."""
    stop = context.span[1] if stop is None else stop
    first, last = context.span
    if not first <= start < stop <= last:
        raise SotseqError(
            f"window [{start}, {stop}) is not inside the frames the context swept, "
            f"[{first}, {last})"
        )
    shortest = max(2 * context.velocity.window, MIN_FRAMES)
    if stop - start < shortest:
        raise MotionError(
            f"{stop - start} frames ({(stop - start) * context.dt:.3g} s) are too few to identify "
            f"tasks: at least {shortest} (two velocity-filter windows) are needed"
        )
    for name in (*contacts, *constraints):
        context.library[name]
    return stop


def _constraints(
    window: _Window, contacts: Sequence[str], constraints: Sequence[str]
) -> tuple[list[HeldConstraint], dict[str, float], np.ndarray]:
    """The contacts, given constraints and detected held features; the joints held at a
    limit, each with the share of the window's frames it sits there
    (:mod:`sotseq.identification.limits`); and the projector P_c ``(T', nv, nv)`` onto the
    null space of all of them (a joint's row only on the frames it sits at its limit)."""
    held = _held_constraints(window, contacts, constraints)
    limited, projector = _constraint_projection(window, held)
    return held, limited, projector


def _constraint_projection(
    window: _Window, held: Sequence[HeldConstraint]
) -> tuple[dict[str, float], np.ndarray]:
    """The joints held at a limit with their shares, and the projector P_c onto the null
    space of ``held`` and of them (:func:`_constraints`, the held features already found)."""
    n_frames, nv = window.qdot.shape
    jacobians = [window.jacobian(c.name) for c in held]
    robot = window.context.robot
    at = _limits_on_coarse_frames(window)
    indices, rows = limit_rows(at)
    if indices.size:
        jacobians.append(rows)
    names = limited_joint_names(robot, indices)
    limited = {name: float(np.mean(at[:, i])) for name, i in zip(names, indices, strict=True)}
    return limited, _constraint_projector(jacobians, n_frames, nv, window.settings.rcond)


def _limits_on_coarse_frames(window: _Window) -> np.ndarray:
    """``(T', nv)`` the joints at a limit on the window's coarse frames, each lock widened by
    half a filter window either side: the smoothed velocity spreads a joint's stop over those
    frames, where it is neither the limit's nor the tasks'."""
    velocity = window.context.velocity
    at = joints_at_limits(
        window.context.robot, velocity.q[window.frames], velocity.qdot[window.frames]
    )
    at = widened(at, velocity.window // 2)
    stride = window.coarse.step or 1
    return at[::stride]


# a task the stack needs raises the regulariser's χ by this share or more once removed;
# measured at σ = 1e-3 rad: tasks a regulariser dragged (the other hand, com_xy) 0.994–1.017,
# true tasks 1.033–2.9 (pink and the weighted IK's motions; noiseless true tasks 68–1156)
NEEDED_RISE = 0.05


def _needed(ratio: float) -> float:
    """How surely a task is needed, from its :func:`_regulariser_ratios` ratio r:
    clip((r − 1) / :data:`NEEDED_RISE`, 0, 1) — 0.5 at half the rise, where the stack is as
    likely wrong as right."""
    return float(np.clip((ratio - 1.0) / NEEDED_RISE, 0.0, 1.0))


def _regulariser_ratios(selection: _Selection) -> dict[str, float]:
    """Task → χ of the posture regulariser refitted without that task, over its χ with every
    selected task (``{}`` unless the stack ends with a regulariser). A task the stack needs
    leaves motion the regulariser cannot follow once removed (a ratio above 1); one the
    regulariser explains as well (its side effect: the other hand dragged toward the
    reference posture) leaves the ratio at 1."""
    window = selection.window
    library, names = window.context.library, selection.selected
    if len(names) < 2 or library[names[-1]].kind != "posture":
        return {}
    kept = window.fit(names[-1])
    if kept.model != "posture-regulariser" or "velocity_chi" not in kept.details:
        return {}
    ratios = {}
    rcond = window.settings.rcond
    for name in names[:-1]:
        projector = selection.constrained
        for other in names[:-1]:
            if other != name:
                projector = _projector_update(projector, window.control_jacobian(other), rcond)
        _, noise = selection.project(projector)
        refit = _posture_regulariser(window, names[-1], projector, noise)
        chi = refit.details["velocity_chi"] if refit is not None else float("inf")
        ratios[name] = float(chi / max(kept.details["velocity_chi"], 1e-300))
    return ratios


def _recognised_stack(
    selection: _Selection,
    held: list[HeldConstraint],
    limited: dict[str, float],
    ratios: dict[str, float],
) -> Stack:
    """The selection's outcome as a :class:`Stack`: each selected task with its full fit, and

        unexplained = S(P q̇) / S(P_c q̇) at the end,
        confidence = clip(1 − unexplained, 0, 1) · min over tasks of their confidence
                     · min over tasks above a posture regulariser of :func:`_needed`,

    with unexplained = 0 when P_c q̇ did not stand out of the noise (nothing to explain).
    """
    window, context = selection.window, selection.window.context
    recognised = [
        _recognised(window, name, i, selection.explained[name], selection.alternatives[name])
        for i, name in enumerate(selection.selected)
    ]
    moving = selection.moving
    unexplained = float(selection.significance / selection.significance0) if moving else 0.0
    weakest = min((t.confidence for t in recognised), default=1.0)
    needed = min((_needed(r) for r in ratios.values()), default=1.0)
    return Stack(
        robot=context.robot.source,
        tasks=tuple(recognised),
        constraints=tuple(held),
        limited_joints=limited,
        remaining_ratio=np.array(selection.ratios),
        unexplained=unexplained,
        confidence=float(np.clip(1.0 - unexplained, 0.0, 1.0) * weakest * needed),
        noise_std=context.velocity.noise_std,
        t_start=window.t_start,
        t_end=window.t_end,
        projected_norms=np.array(selection.norms),
        times=window.times,
        projection_times=window.coarse_times,
        near_misses=tuple(selection.near_misses),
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

    The stack is identified on the span where the robot moves (:func:`moving_span`; only its
    frames are swept): the
    stillness before and after it says nothing of which tasks moved the robot, and would
    dilute every statistic measured over the window (a converged reach followed by 75 s of
    stillness gave another stack). ``t_start`` and ``t_end`` say which span it was.

    Args:
        motion: the observed motion.
        candidates: the candidate library (the robot's default if None).
        contacts: candidate names held as contacts; ``motion.contacts`` if None.
        constraints: further candidate names to hold from the start.
        settings: thresholds and filter settings.
    """
    context = prepare_identification(motion, candidates, settings, moving_only=True)
    chosen = motion.contacts if contacts is None else tuple(contacts)
    start, stop = context.span
    return identify_window(context, start, stop, contacts=chosen, constraints=constraints)


def projected_motion_norms(
    context: IdentificationContext, tasks: Sequence[str], contacts: Sequence[str] = ()
) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(T',)`` and ‖P q̇‖(t) ``(len(tasks) + 1, T')`` after the constraints (contacts and
    held features, as identification puts them first), then after each named task in turn.

    The curve of the paper's Fig. 3 (right hand projected out of a "task" and a "no task"
    motion) for any choice of tasks, with no selection involved.
    """
    context.library.check([*contacts, *tasks])
    window = _Window(context, *context.span, "exponential")
    _, _, projector = _constraints(window, contacts, ())
    jacobians = [window.jacobian(name) for name in tasks]
    norms = _norms_after(projector, jacobians, window.qdot, context.settings.rcond)
    return window.coarse_times, np.array(norms)
