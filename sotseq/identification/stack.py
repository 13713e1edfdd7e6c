"""The recognised stack of tasks and its JSON document (``schema: sotseq/stack/v1``).

:class:`Stack` is what identification returns for a motion or a window of it: the recognised
tasks in selection (priority) order, each with its fitted parameters (:class:`RecognisedTask`),
the constraints put in the projector before any selection (:class:`HeldConstraint`), and the
curves of the motion left after each step (paper Fig. 7). :func:`stack_to_json` writes the
stable data contract of DESIGN.md §4; it leaves out the arrays a document does not carry
(projected norms, times, the velocity estimate and the kinematics sweep).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sotseq.errors import UnknownTaskError
from sotseq.identification.task_models import TaskFit
from sotseq.identification.velocity import VelocityEstimate
from sotseq.robots.kinematics import KinematicsSweep

STACK_SCHEMA = "sotseq/stack/v1"
# A stack leaving more of the motion's significance than this is no answer: its document says
# "not explained" and lists its tasks as the candidates that came closest.
UNEXPLAINED_LIMIT = 0.25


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
        residual_rms: fit residual [feature units] (in a ``weighted-qp`` stack, the stack's
            velocity misfit [rad/s]); r2: its coefficient of determination.
        explained: share of the motion (energy of P q̇) its selection removed.
        confidence: in [0, 1], from the fit quality.
        alternatives: candidates equivalent to it under the constraints (same null space).
        target_direction: for gaze, the unit direction of the target from the head.
        parameters: the model's named parameters (second-order: kp, kd, zeta; minimum-jerk:
            t0…t3 [s], K1…K3); empty for the exponential, whose gain says it all.
        unidentifiable: the parameters (``target``, ``gain``, a name of ``parameters``) the
            motion does not determine, with the reason (``target[i]``: one joint of a posture
            reference; :mod:`sotseq.identification.plausibility`): the document writes
            ``null`` for them.
        convention: the error convention that fitted (``world``: the feature minus its
            target; ``body-log``: a frame position as pink's ``FrameTask`` drives it, the
            target's rotation in ``parameters`` as target_rotation_x/y/z [rad];
            :mod:`sotseq.tasks.frame_position_task`); for a gaze of a weighted QP,
            ``image-plane`` or ``axis`` (:mod:`sotseq.identification.weighted`).
        weight: in a ``weighted-qp`` stack, the task's weight relative to the posture
            regulariser's (None in a strict-priority stack, whose ``priority`` says it all).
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
    unidentifiable: dict[str, str] = field(default_factory=dict)
    convention: str = "world"
    weight: float | None = None
    fit: TaskFit | None = field(default=None, repr=False, compare=False)

    @property
    def law(self) -> str:
        """The fitted convergence law in a few words (λ, PD gains, or minimum-jerk timing)."""
        if self.model == "second-order":
            return f"PD kp={self.parameters['kp']:.1f} kd={self.parameters['kd']:.1f}"
        if self.model in ("minimum-jerk", "minimum-jerk-path"):
            duration = sum(self.parameters[k] for k in ("t1", "t2", "t3"))
            along = " along its path" if self.model == "minimum-jerk-path" else ""
            return f"min-jerk{along} from {self.parameters['t0']:.2f} s over {duration:.2f} s"
        convention = f" ({self.convention})" if self.convention != "world" else ""
        weight = ""
        if self.weight is not None:
            weight = " w=?" if "weight" in self.unidentifiable else f" w={self.weight:.3g}"
        return f"λ={self.gain:.2f}/s{weight}{convention}"


@dataclass(frozen=True)
class HeldConstraint:
    """A constraint put in the projector before selection: a contact, a given constraint or a
    held feature.

    ``value`` is the feature's mean over the window; ``ratio`` the held test statistic
    (observed / attainable displacement; for ``balance`` the CoM's horizontal excursion over
    the balance margin; nan for given contacts).
    """

    name: str
    kind: str
    reason: str  # "contact" | "given" | "held" | "balance"
    value: np.ndarray
    ratio: float


@dataclass(frozen=True)
class Stack:
    """The recognised stack of tasks of a motion (or of a window of it).

    Attributes:
        robot: the robot.
        tasks: recognised tasks in selection order.
        constraints: contacts and held features used from the start.
        limited_joints: joints held at a position or velocity limit on some of the window's
            frames, held as constraints there (:mod:`sotseq.identification.limits`), with the
            share of the frames.
        remaining_ratio: ``(len(tasks) + 1,)`` energy of P q̇ after the constraints and after
            each selection, over the energy after the constraints (paper Fig. 7).
        unexplained: significance of the motion left at the end, as a fraction of that before
            any selection (projected displacement; 0 when everything is explained).
        confidence: in [0, 1]: 1 − unexplained, times the weakest task's confidence, times
            how surely the least needed task above a posture regulariser is needed (the
            regulariser refitted without it: a side effect it explains as well makes the
            stack doubtful; ``identify._needed``).
        noise_std: joint noise σ [rad] used.
        t_start, t_end: the window [s].
        projected_norms: ``(len(tasks) + 2, T')`` ‖P q̇‖(t) before any projection, after the
            constraints and after each selection (paper Figs. 3 and 7), at ``projection_times``.
        times: ``(T,)`` [s] of the frames the fits used: the window's, less those whose
            smoothing blends in a neighbouring window
            (:class:`~sotseq.identification.window._Window`).
        projection_times: ``(T',)`` [s], the frames the projections run on.
        near_misses: candidates whose motion stayed but whose task model did not fit, the
            best-fitting first (why the selection stopped short).
        family: the controller family that explains the window best
            (:mod:`sotseq.identification.family`): ``strict-priority`` (tasks in priority
            order) or ``weighted-qp`` (tasks of a weighted QP, each with its ``weight``).
        damping: a weighted QP's damping δ relative to the regulariser's weight (None for
            strict priority).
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
    near_misses: tuple[str, ...] = ()
    limited_joints: dict[str, float] = field(default_factory=dict)
    family: str = "strict-priority"
    damping: float | None = None
    velocity: VelocityEstimate | None = field(default=None, repr=False, compare=False)
    sweep: KinematicsSweep | None = field(default=None, repr=False, compare=False)

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.tasks]

    @property
    def explained(self) -> bool:
        """Whether the tasks explain the motion: at most :data:`UNEXPLAINED_LIMIT` is left."""
        return bool(self.unexplained <= UNEXPLAINED_LIMIT)

    def task(self, name: str) -> RecognisedTask:
        for recognised in self.tasks:
            if recognised.name == name:
                return recognised
        raise UnknownTaskError(name, self.names)


def _stack_json_task(task: RecognisedTask) -> dict[str, Any]:
    unknown = task.unidentifiable
    document: dict[str, Any] = {
        "name": task.name,
        "kind": task.kind,
        "frame": task.frame,
        "priority": task.priority,
        "target": None
        if "target" in unknown
        else [None if f"target[{i}]" in unknown else float(x) for i, x in enumerate(task.target)],
        # a minimum-jerk task has no gain (nan): JSON has no nan either
        "gain": None if "gain" in unknown or not np.isfinite(task.gain) else float(task.gain),
        "model": task.model,
        "error_convention": task.convention,
        "residual_rms": float(task.residual_rms),
        "r2": float(task.r2),
        "explained": float(task.explained),
        "confidence": float(task.confidence),
        "alternatives": list(task.alternatives),
        "parameters": {k: None if k in unknown else float(v) for k, v in task.parameters.items()},
        "weight": None if task.weight is None or "weight" in unknown else float(task.weight),
        "unidentifiable": dict(unknown),
    }
    if task.other_frame is not None:
        document["other_frame"] = task.other_frame
    if task.target_direction is not None:
        document["target_direction"] = [float(x) for x in task.target_direction]
    return document


def stack_to_json(stack: Stack) -> dict[str, Any]:
    """The Stack as JSON (``schema: sotseq/stack/v1``).

    ``verdict`` is ``"explained"`` with the recognised ``tasks``, or ``"not explained"``
    (:attr:`Stack.explained`) with ``tasks`` empty and the tasks that came closest in
    ``closest``; ``near_misses`` names the candidates that still moved but did not fit.
    """
    tasks = [_stack_json_task(t) for t in stack.tasks]
    return {
        "schema": STACK_SCHEMA,
        "robot": stack.robot,
        "t_start": stack.t_start,
        "t_end": stack.t_end,
        "family": stack.family,
        "damping": None if stack.damping is None else float(stack.damping),
        "verdict": "explained" if stack.explained else "not explained",
        "tasks": tasks if stack.explained else [],
        "closest": [] if stack.explained else tasks,
        "near_misses": list(stack.near_misses),
        "constraints": [
            {
                "name": c.name,
                "kind": c.kind,
                "reason": c.reason,
                "value": [float(x) for x in c.value],
            }
            for c in stack.constraints
        ],
        "limited_joints": {name: float(share) for name, share in stack.limited_joints.items()},
        "remaining_ratio": [float(x) for x in stack.remaining_ratio],
        "unexplained": float(stack.unexplained),
        "confidence": float(stack.confidence),
        "noise_std": float(stack.noise_std),
    }
