"""The selection loop (paper §III-A): which candidate goes on the stack next, and when to stop.

Starting from the projector of the constraints P_c (:mod:`sotseq.identification.projector`),
each round (:func:`_selection_round`)

1. keeps the candidates whose feature still moves in the current null space: the significance
   of J P q̇ stands out of the noise floor and of a fraction of what it was under P_c;
2. fits each one's task model to its observed trajectory along the task-space directions it
   still moves (:meth:`~sotseq.identification.window._Window.fit`), or, for the posture below
   selected tasks, the regulariser law (:mod:`sotseq.identification.regulariser`) — with the
   minimum-jerk-path model (human motion) the same model, along the joint directions the
   tasks leave free: the body follows the hand's stroke. Settings that name the tasks
   (``settings.tasks``, ``min_task_travel``, the motion-capture preset) leave the other
   candidates out (:func:`_may_be_task`), and the posture is then chosen only once no named
   task fits;
3. accepts the fits that fit (R², χ, signal-to-noise, :func:`_acceptable`) and chooses one,
   the lowest χ with two preferences for the simpler explanation (:func:`_choose`);
4. pushes it (:func:`_push`): P ← P − (J P)⁺(J P) with its control Jacobian; the candidates it
   makes vanish with the same null space become its alternatives, and a choice containing an
   earlier one (com after com_xy) replaces it.

The loop stops (:func:`_should_stop`) when the motion left is insignificant. Significance is
measured on displacements, not velocities (a filtered velocity is too noisy per sample to say
it): for a velocity v(t) ``(T, n)``,

    S(v) = RMSₜ ‖D(t)‖,   D(t) = ∫₀ᵗ v dτ (trapezoidal rule),

and the motion left, S(P q̇), is compared with the same measure of the synthetic noise draws
pushed through the same filter and projector, and with S(P_c q̇). This is what tells a
controlled left hand from a left hand dragged along by the chest (§III-B): after projecting out
the right hand, only the controlled one leaves motion.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sotseq.identification.context import IdentificationSettings
from sotseq.identification.projector import (
    _free_directions,
    _gram,
    _projected_out,
    _projector_update,
)
from sotseq.identification.regulariser import _posture_regulariser
from sotseq.identification.task_models import TaskFit
from sotseq.identification.window import _Window
from sotseq.robots.candidates import CandidateLibrary
from sotseq.tasks import FrameTask, Task

logger = logging.getLogger(__name__)

PATH_MODEL = "minimum-jerk-path"  # the task model whose posture below the tasks uses it too
FREE_DIRECTION_SHARE = 0.1  # a direction keeping less of its mobility under P_c is not free


NEAR_MISSES = 3  # candidates a stack names as the closest when none of a round fits


def _displacement(velocity: np.ndarray, dt: float) -> np.ndarray:
    """∫₀ᵗ v dτ with the trapezoidal rule: ``(..., T, n)`` → same shape."""
    steps = 0.5 * (velocity[..., 1:, :] + velocity[..., :-1, :]) * dt
    zero = np.zeros_like(velocity[..., :1, :])
    return np.concatenate([zero, np.cumsum(steps, axis=-2)], axis=-2)


def _significance(velocity: np.ndarray, dt: float) -> np.ndarray:
    """S(v) = RMS over time of ‖∫ v‖: ``(..., T, n)`` → ``(...)``."""
    displacement = _displacement(velocity, dt)
    return np.sqrt(np.mean(np.sum(displacement * displacement, axis=-1), axis=-1))


def _per_candidate_significance(
    velocities: np.ndarray, offsets: np.ndarray, dt: float
) -> np.ndarray:
    """RMS over time of ‖∫ v‖ per candidate block of rows: ``(..., T, Σf)`` → ``(..., n)``."""
    displacement = _displacement(velocities, dt)
    squared = np.add.reduceat(displacement * displacement, offsets[:-1], axis=-1)
    return np.sqrt(np.mean(squared, axis=-2))


def _noise_floor(noise: np.ndarray, dt: float) -> float:
    """max over the draws of S(noise): ``(T, n, draws)`` → a number."""
    return float(np.max(_significance(np.moveaxis(noise, -1, 0), dt)))


def _project(
    projector: np.ndarray, qdot: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """P q̇ ``(T, nv)`` and P ε̇ ``(T, nv, draws)`` of ``qdot`` ``(T, nv)``, ``noise``
    ``(T, nv, draws)`` and ``projector`` ``(T, nv, nv)``."""
    return (projector @ qdot[..., None])[..., 0], projector @ noise


def _energy(velocity: np.ndarray, dt: float) -> float:
    """E(v) = Σₜ ‖v(t)‖² dt, the energy of a velocity ``(T, n)``."""
    return float(np.sum(velocity * velocity) * dt)


@dataclass
class _Candidate:
    """What one round of the loop measured for one candidate.

    ``shown``: the significance of its feature's motion in the null space (nan for the
    regulariser); ``chi``, ``snr``: its fit's residual over the expected one and its motion
    over its noise; ``directions`` ``(f, k)``: the task-space directions it was fitted along.
    """

    name: str
    shown: float
    fit: TaskFit
    chi: float
    snr: float
    directions: np.ndarray


@dataclass
class _Selection:
    """State of the selection loop over one window (built by :func:`_start_selection`).

    Attributes:
        window: the window.
        names: the candidates not held as constraints, in library order; candidate i owns
            rows ``offsets[i]:offsets[i + 1]`` of ``jacobians`` ``(T', Σf, nv)``.
        constrained: ``(T', nv, nv)`` P_c, the projector of the constraints, and
            ``constrained_grams`` each candidate's Σₜ (J P_c)(J P_c)ᵀ.
        noise: ``(T', nv, draws)`` the velocity noise draws [rad/s].
        projector: the current P; ``remaining`` ``(T', nv)`` P q̇ and ``remaining_noise``
            ``(T', nv, draws)`` the noise through P.
        shown, shown_floor: ``(n,)`` each candidate's S(J P q̇) and max over draws of
            S(J P ε̇); ``baseline``: ``shown`` under P_c.
        energy0, significance0: E(P_c q̇) and S(P_c q̇); ``significance``: S(P q̇) now.
        moving: whether P_c q̇ stands out of the noise at all (else nothing is selected).
        taken: the names held, selected or equivalent to a selected one.
        selected, explained, alternatives: the stack so far, in selection order, with each
            task's share of E(P_c q̇) and its equivalent candidates.
        norms: ‖q̇‖(t), ‖P_c q̇‖(t), then ‖P q̇‖(t) after each selection, each ``(T',)``.
        ratios: E(P q̇) / E(P_c q̇) after the constraints, then after each selection.
        near_misses: when the loop ended on a round whose candidates all moved but none
            fitted, the :data:`NEAR_MISSES` of them that fitted best (lowest χ first).
    """

    window: _Window
    names: list[str]
    jacobians: np.ndarray
    offsets: np.ndarray
    constrained: np.ndarray
    constrained_grams: list[np.ndarray]
    noise: np.ndarray
    projector: np.ndarray
    remaining: np.ndarray
    remaining_noise: np.ndarray
    shown: np.ndarray
    shown_floor: np.ndarray
    baseline: np.ndarray
    energy0: float
    significance0: float
    significance: float
    moving: bool
    taken: set[str]
    norms: list[np.ndarray]
    selected: list[str] = field(default_factory=list)
    explained: dict[str, float] = field(default_factory=dict)
    alternatives: dict[str, tuple[str, ...]] = field(default_factory=dict)
    ratios: list[float] = field(default_factory=lambda: [1.0])
    near_misses: list[str] = field(default_factory=list)

    def project(self, projector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """P q̇ ``(T', nv)`` and P ε̇ ``(T', nv, draws)``."""
        return _project(projector, self.window.qdot, self.noise)

    def measure(self, remaining: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Significance of each candidate's feature motion in the null space, and its floor:
        S(J_i P q̇) and max over the draws of S(J_i P ε̇), both ``(n,)``."""
        dt = self.window.dt
        shown = (self.jacobians @ remaining[..., None])[..., 0]
        shown_noise = np.moveaxis(self.jacobians @ noise, -1, 0)
        significance = _per_candidate_significance(shown, self.offsets, dt)
        floor = np.max(_per_candidate_significance(shown_noise, self.offsets, dt), axis=0)
        return significance, floor


def _start_selection(window: _Window, held: Sequence[str], constrained: np.ndarray) -> _Selection:
    """The loop's state before any selection: the candidates left once ``held`` are, and the
    motion under the constraints' projector P_c ``constrained`` ``(T', nv, nv)``.

    The motion is moving when S(P_c q̇) > ``noise_factor`` · (max over draws of S(P_c ε̇)) and
    S(P_c q̇) > 10⁻⁹.
    """
    settings, dt = window.settings, window.dt
    n_frames, nv = window.qdot.shape
    taken = set(held)
    names = [t.name for t in window.context.library if t.name not in taken]
    blocks = [window.jacobian(n) for n in names]
    offsets = np.cumsum([0, *(b.shape[1] for b in blocks)])
    jacobians = np.concatenate(blocks, axis=1) if blocks else np.zeros((n_frames, 0, nv))
    constrained_grams = [
        _gram(jacobians[:, offsets[i] : offsets[i + 1]] @ constrained) for i in range(len(names))
    ]
    noise = np.moveaxis(window.noise, 0, -1)  # (T, nv, draws)
    remaining, remaining_noise = _project(constrained, window.qdot, noise)
    significance0 = float(_significance(remaining[None], dt)[0])
    floor0 = _noise_floor(remaining_noise, dt)
    state = _Selection(
        window, names, jacobians, offsets, constrained, constrained_grams, noise,
        projector=constrained, remaining=remaining, remaining_noise=remaining_noise,
        shown=np.zeros(0), shown_floor=np.zeros(0), baseline=np.zeros(0),
        energy0=_energy(remaining, dt), significance0=significance0, significance=significance0,
        moving=significance0 > settings.noise_factor * floor0 and significance0 > 1e-9,
        taken=taken,
        norms=[np.linalg.norm(window.qdot, axis=1), np.linalg.norm(remaining, axis=1)],
    )  # fmt: skip
    state.shown, state.shown_floor = state.measure(remaining, remaining_noise)
    state.baseline = state.shown
    return state


def _should_stop(state: _Selection) -> bool:
    """The stop test: the motion left is insignificant when

        S(P q̇) ≤ max(noise_factor · maxₖ S(P ε̇ₖ), relative_threshold · S(P_c q̇)),

    ε̇ₖ the synthetic noise draws through the same filter (the noise floor) and P_c the
    constraints' projector (the motion before any selection).
    """
    settings = state.window.settings
    floor = _noise_floor(state.remaining_noise, state.window.dt)
    return state.significance <= max(
        settings.noise_factor * floor, settings.relative_threshold * state.significance0
    )


def _still_moves(state: _Selection, i: int) -> bool:
    """Whether candidate i's feature still moves in the null space: its S(J P q̇) exceeds
    both ``noise_factor`` times its noise floor and ``relative_threshold`` times its S under
    P_c alone."""
    settings, shown = state.window.settings, state.shown[i]
    hidden = (
        shown <= settings.noise_factor * state.shown_floor[i]
        or shown <= settings.relative_threshold * state.baseline[i]
    )
    return not hidden


def _selection_round(state: _Selection) -> list[_Candidate]:
    """One round's candidates: every one not taken whose feature still moves
    (:func:`_still_moves`), measured — the posture below selected tasks as a regulariser
    (:func:`_regulariser_candidate`), any other by its task model along its free directions
    (:func:`_task_candidate`)."""
    library = state.window.context.library
    mobility = state.jacobians @ state.projector
    round_: list[_Candidate] = []
    for i, name in enumerate(state.names):
        if name in state.taken or not _still_moves(state, i):
            continue
        block = slice(state.offsets[i], state.offsets[i + 1])
        if library[name].kind == "posture" and state.selected:  # a regulariser is below tasks
            if state.window.model.name == PATH_MODEL:  # the posture follows the stroke
                candidate = _task_candidate(state, i, name, mobility[:, block])
            else:
                candidate = _regulariser_candidate(state, i, name)
        elif not _may_be_task(state.window, name):
            continue
        else:
            candidate = _task_candidate(state, i, name, mobility[:, block])
        if candidate is not None:
            round_.append(candidate)
    return round_


def _may_be_task(window: _Window, name: str) -> bool:
    """Whether a candidate may be selected as a task: it is one of ``settings.tasks`` (when
    given) and, a point candidate, travels at least ``settings.min_task_travel``
    (:meth:`_Window.travel`). Robots' settings name no tasks and ask no travel: all may."""
    settings = window.settings
    if settings.tasks is not None and name not in settings.tasks:
        return False
    if settings.min_task_travel > 0:
        travel = window.travel(name)
        if np.isfinite(travel) and travel < settings.min_task_travel:
            return False
    return True


def _regulariser_candidate(state: _Selection, i: int, name: str) -> _Candidate | None:
    """The posture as a regulariser (:mod:`sotseq.identification.regulariser`); its χ is the
    velocity-domain fit's, its signal-to-noise that of its motion standing out of the noise as
    displacements, S(J P q̇) / maxₖ S(J P ε̇ₖ) (velocities are too noisy per sample to say
    it)."""
    fit = _posture_regulariser(state.window, name, state.projector, state.remaining_noise)
    if fit is None:
        return None
    snr = float(state.shown[i] / max(state.shown_floor[i], 1e-300))
    dim = int(state.offsets[i + 1] - state.offsets[i])
    return _Candidate(name, float("nan"), fit, fit.details["velocity_chi"], snr, np.eye(dim))


def _task_candidate(
    state: _Selection, i: int, name: str, mobility: np.ndarray
) -> _Candidate | None:
    """A candidate fitted by the task model along the directions it still moves the robot
    (``mobility`` ``(T', f, nv)`` its J P; see :func:`_free_directions`), None when it has
    none. With σ_s its feature noise along them and a the fitted trajectory's RMS amplitude,
    χ is :meth:`_Window.chi` and the signal-to-noise a / σ_s."""
    window = state.window
    directions = _free_directions(mobility, state.constrained_grams[i], FREE_DIRECTION_SHARE)
    if directions.shape[1] == 0:
        return None
    fit = window.fit(name, directions)
    noise_level = window.feature_noise(name, directions)
    chi = window.chi(fit, noise_level)
    snr = fit.amplitude_rms / max(noise_level, 1e-300)
    logger.debug(
        "candidate %s: shown %.3g (noise %.3g), %d free directions, r2 %.5f chi %.3g"
        " snr %.3g", name, state.shown[i], state.shown_floor[i], directions.shape[1],
        fit.r2, chi, snr,
    )  # fmt: skip
    return _Candidate(name, float(state.shown[i]), fit, chi, snr, directions)


def _acceptable(round_: list[_Candidate], settings: IdentificationSettings) -> list[_Candidate]:
    """The round's candidates whose model fits: R² ≥ ``min_fit_r2`` (not asked of a
    velocity-domain fit, whose R² the velocity noise bounds: its χ says enough), χ ≤
    ``max_fit_chi`` and signal-to-noise ≥ ``min_fit_snr``."""
    return [
        c
        for c in round_
        if (c.fit.r2 >= settings.min_fit_r2 or c.fit.model == "posture-regulariser")
        and c.chi <= settings.max_fit_chi
        and c.snr >= settings.min_fit_snr
    ]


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


def _equivalents(
    state: _Selection,
    chosen: str,
    control: np.ndarray,
    updated: np.ndarray,
    round_: list[_Candidate],
) -> tuple[str, ...]:
    """The round's other candidates that are one task with ``chosen``: their motion vanished
    with it (``state.shown`` already measured under ``updated``) and they have the same null
    space under the current P — J_c P is projected out by ``updated`` = P − (J P)⁺(J P), J
    ``control``, and J P by P − (J_c P)⁺(J_c P)."""
    window, settings = state.window, state.window.settings
    vanished = {
        state.names[i]
        for i in range(len(state.names))
        if state.shown[i] <= settings.noise_factor * state.shown_floor[i]
    }
    return tuple(
        c.name
        for c in round_
        if c.name != chosen
        and c.name in vanished
        and _projected_out(window.jacobian(c.name) @ state.projector, updated)
        and _projected_out(
            control @ state.projector,
            _projector_update(state.projector, window.jacobian(c.name), settings.rcond),
        )
    )


def _replaced(state: _Selection, best: _Candidate, control: np.ndarray) -> str | None:
    """The earlier choice ``best`` contains (com after com_xy), which it replaces: one of the
    same feature (:func:`_same_feature`) whose control Jacobian under P_c alone is projected out
    by P_c − (J P_c)⁺(J P_c), J ``control``. Only a choice that had lost free directions can."""
    if best.directions.shape[1] >= control.shape[1]:
        return None
    window, library = state.window, state.window.context.library
    alone = _projector_update(state.constrained, control, window.settings.rcond)
    return next(
        (
            earlier
            for earlier in state.selected
            if _same_feature(library[earlier], library[best.name])
            and _projected_out(window.control_jacobian(earlier) @ state.constrained, alone)
        ),
        None,
    )


def _push(state: _Selection, best: _Candidate, round_: list[_Candidate]) -> None:
    """Push the round's choice on the stack and project it out, P ← P − (J P)⁺(J P) with J its
    control Jacobian; its alternatives and the earlier choice it replaces come along. Its share
    of the motion is the energy it removed, (E(P q̇) − E(P' q̇)) / E(P_c q̇)."""
    window, dt = state.window, state.window.dt
    chosen = best.name
    if best.fit.model == "posture-regulariser":
        window.keep(chosen, best.fit)  # what is reported: the regulariser's fit
    # (the posture following the stroke reports its fit over all its joints, window.fit)
    control = window.control_jacobian(chosen)
    updated = _projector_update(state.projector, control, window.settings.rcond)
    new_remaining, new_noise = state.project(updated)
    state.shown, state.shown_floor = state.measure(new_remaining, new_noise)
    equivalent = _equivalents(state, chosen, control, updated, round_)
    replaced = _replaced(state, best, control)
    if replaced is not None:
        state.selected[state.selected.index(replaced)] = chosen
        state.explained[chosen] = state.explained.pop(replaced)
        state.alternatives[chosen] = (*state.alternatives.pop(replaced), replaced)
    else:
        state.selected.append(chosen)
        state.explained[chosen] = 0.0
        state.alternatives[chosen] = ()
    state.alternatives[chosen] = (*state.alternatives[chosen], *equivalent)
    state.projector = updated
    state.remaining_noise = new_noise
    if state.energy0 > 0:
        removed = _energy(state.remaining, dt) - _energy(new_remaining, dt)
        state.explained[chosen] += removed / state.energy0
    state.remaining = new_remaining
    state.significance = float(_significance(new_remaining[None], dt)[0])
    state.norms.append(np.linalg.norm(new_remaining, axis=1))
    state.ratios.append(_energy(new_remaining, dt) / state.energy0 if state.energy0 > 0 else 0.0)
    state.taken.add(chosen)
    state.taken.update(equivalent)


def _select_tasks(state: _Selection) -> None:
    """Run selection rounds until the stop test holds, no candidate is left, or none of a
    round's candidates fits."""
    library, settings = state.window.context.library, state.window.settings
    while state.moving and len(state.taken) < len(library):
        if _should_stop(state):
            break
        round_ = _selection_round(state)
        acceptable = _acceptable(round_, settings)
        if not acceptable:
            nearest = sorted(round_, key=lambda c: c.chi if np.isfinite(c.chi) else np.inf)
            state.near_misses = [c.name for c in nearest[:NEAR_MISSES]]
            break
        if settings.tasks is None:
            best = _choose(acceptable, library, state.selected)
        else:
            best = _choose_effector(acceptable, library, state.window)
        _push_or_regulariser(state, best, acceptable, round_)


def _push_or_regulariser(
    state: _Selection, best: _Candidate, acceptable: list[_Candidate], round_: list[_Candidate]
) -> None:
    """Push the round's choice, unless it would end the stack while a posture regulariser
    fits the same round and the motion it leaves still stands out of the noise
    (:func:`_out_of_noise`: the stop came from the relative threshold): then the regulariser
    is pushed instead. Both would be the stack's last level; the regulariser's one law
    explains every direction still free, the task its own few, leaving motion that is no
    noise unexplained. A null-space damping makes every feature it moves decay smoothly: a
    second-order fit of the torso beat the damping's χ on noiseless pd-reach (1.3 against
    2.6) and left 0.3 % of the motion, far above the noise. Where the task leaves only
    noise (a strict stack's last task), it stays: a regulariser with a reference per joint
    fits noise as well. A task chosen before a later round is unaffected."""
    regulariser = next(
        (c for c in acceptable if c is not best and c.fit.model == "posture-regulariser"),
        None,
    )
    if regulariser is None:
        _push(state, best, round_)
        return
    before = _snapshot(state)
    _push(state, best, round_)
    if _should_stop(state) and _out_of_noise(state):
        _restore(state, before)
        _push(state, regulariser, round_)


def _out_of_noise(state: _Selection) -> bool:
    """Whether the motion left still stands out of the noise, S(P q̇) > ``noise_factor`` ·
    maxₖ S(P ε̇ₖ): the stop test then held by the relative threshold alone."""
    floor = _noise_floor(state.remaining_noise, state.window.dt)
    return state.significance > state.window.settings.noise_factor * floor


def _snapshot(state: _Selection) -> dict[str, object]:
    """What :func:`_push` changes: arrays are replaced, never written to; the containers
    are copied."""
    fields = {f: getattr(state, f) for f in _PUSHED_ARRAYS}
    containers = {f: copy.copy(getattr(state, f)) for f in _PUSHED_CONTAINERS}
    return {**fields, **containers}


def _restore(state: _Selection, snapshot: dict[str, object]) -> None:
    for name, value in snapshot.items():
        setattr(state, name, value)


_PUSHED_ARRAYS = (
    "projector",
    "remaining",
    "remaining_noise",
    "shown",
    "shown_floor",
    "significance",
)
_PUSHED_CONTAINERS = ("selected", "explained", "alternatives", "norms", "ratios", "taken")


def _choose_effector(
    acceptable: list[_Candidate], library: CandidateLibrary, window: _Window
) -> _Candidate:
    """The round's choice when the settings name the tasks (effectors, human motion): the
    named task that travels farthest in the window (:meth:`_Window.travel`; a candidate
    without a position by its motion in the null space, ``shown``), and the posture, their
    regulariser, only once no named task fits.

    A smooth rest-to-rest stroke fits minimum jerk along its path whether it is the hand that
    reaches or the guard hand and the foot stepping under a punch (R² ≈ 1 for all), so χ
    does not rank them; the effector that goes farthest is the movement's, the others
    accompany it."""
    named = [c for c in acceptable if library[c.name].kind != "posture"]
    if not named:
        return min(acceptable, key=lambda c: c.chi)
    return max(named, key=lambda c: (np.nan_to_num(window.travel(c.name), nan=-1.0), c.shown))
