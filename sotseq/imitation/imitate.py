"""Imitation: run what was recognised on a teacher's motion on another robot (issue 16).

Recognising *which controllers* moved the teacher makes imitation "run the same stack of
tasks" (paper, abstract and §III): no joint-space retargeting. :func:`imitate` takes the
teacher's recognised stack or segments (:mod:`sotseq.imitation.plan`) and runs, on the imitator
and from its stance (:attr:`RobotModel.stance`), each segment's stack in turn over the
teacher's clock:

- the teacher's contacts are held on the imitator where they are at its start, its other held
  features (a hand kept still, a held CoM, balance) where they are when the segment starts;
- each task runs with the teacher's gain (or PD gains, or minimum-jerk timing) and its target
  carried to the imitator's body (:mod:`sotseq.imitation.bodies`), clipped to the imitator's
  workspace where it lies beyond;
- the controller is the project's controller of the recognised family: the strict-priority
  velocity stack (which also tracks minimum-jerk profiles, a quintic over the fitted onset and
  duration) or the second-order stack; consecutive segments of one family run as phases of one
  simulation, a change of family restarts the other controller from the last configuration;
- balance first: a task that lifts a foot (its frame is a foot's sole) beside a CoM task waits,
  the foot held, until the CoM task has covered 90 % of its way (ln 10 / λ; 3.9/ω for a
  critically damped PD), counted from when it set out: a CoM task going on from the segment
  before with the same model and mapped target (within :data:`CONTINUED`) has already run
  that long. So the CoM is over the other sole before this one leaves the ground. The teacher
  may do both at once (a kinematic simulation does not fall); a robot would not;
- before the first segment's window (a single stack's moving span starts later than the
  motion), the imitator holds its posture.

Tasks whose target or gain the recogniser left unidentifiable are not run and are reported,
as are segments it called "not explained". The imitated motion's ``truth`` records the stacks
that were run, in the contract the generators use, so the project can score its own
recognition of the imitator against them (the round trip).
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from sotseq.errors import ControllerError, ImitationError, MotionError
from sotseq.identification.context import moving_span, prepare_identification
from sotseq.identification.identify import identify_stack, identify_window
from sotseq.identification.stack import Stack
from sotseq.imitation.bodies import FEET, BodyMap, MappedTarget, TargetMapping, measure_body
from sotseq.imitation.plan import (
    MINIMUM_JERK,
    SECOND_ORDER,
    Plan,
    PlannedSegment,
    PlannedTask,
    plan_from,
)
from sotseq.motion import Motion, make_motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import RobotModel, load_robot
from sotseq.sequences.segmentation import Segmentation, segment_motion
from sotseq.simulation.controller import StackEntry
from sotseq.simulation.generators import (
    HELD_FREQUENCY,
    AccelerationStackController,
    MinimumJerkController,
    MinimumJerkEntry,
    Phase,
    SecondOrderEntry,
)
from sotseq.tasks import KinematicState

logger = logging.getLogger(__name__)

CONSTRAINT_GAIN = 50.0  # [1/s] gain holding contacts and held features (the generators')
HOLD = "hold"
PD_NINETY = 3.89  # ωt at which a critically damped PD from rest has covered 90 %


@dataclass(frozen=True)
class ImitatedTask:
    """A task as run on the imitator: the teacher's, its mapped target and its parameters."""

    name: str
    model: str
    teacher_target: np.ndarray
    mapped: MappedTarget
    gain: float | None
    parameters: dict[str, float]


@dataclass(frozen=True)
class ImitatedSegment:
    """One segment as run: its frames on the common clock and what ran in it.

    Attributes:
        start, stop: frames [start, stop) of the teacher's (and the imitator's) motion.
        label: the teacher's segment label.
        family: the controller family that ran it (``hold`` before a stack's window).
        constraints: candidates held.
        contacts: those held where they were at the imitator's start (the others: where
            they are when the segment starts).
        tasks: the tasks run.
        skipped: task name → why it was not run.
        delays: task name → [s] it waited after the segment's start (balance first).
        running: task name → [s] it had run toward the same target before the segment's
            start (a task going on from the segments before).
    """

    start: int
    stop: int
    label: str | None
    family: str
    constraints: tuple[str, ...]
    tasks: tuple[ImitatedTask, ...]
    skipped: dict[str, str] = field(default_factory=dict)
    contacts: tuple[str, ...] = ()
    delays: dict[str, float] = field(default_factory=dict)
    running: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Imitation:
    """The imitator's motion and the schedule that made it.

    Attributes:
        motion: the imitator's motion, on the teacher's clock (same frames and dt).
        teacher: the teacher's motion.
        segments: what ran, segment by segment.
        mapping: the target mapping used.
        position_limited: ``(T,)`` bool, a joint position limit was active reaching that frame.
        body_map: the teacher → imitator map (body measures of both).
    """

    motion: Motion
    teacher: Motion
    segments: tuple[ImitatedSegment, ...]
    mapping: TargetMapping
    position_limited: np.ndarray = field(repr=False)
    body_map: BodyMap = field(repr=False)


def _check_candidates(plan: Plan, teacher: CandidateLibrary, imitator: CandidateLibrary) -> None:
    """Every name the plan runs must exist on both robots, with targets of its size."""
    for index, segment in enumerate(plan.segments):
        for task in segment.tasks:
            size = teacher[task.name].target_dim if task.name in teacher else None
            if task.target is not None and size is not None and len(task.target) != size:
                raise ImitationError(
                    f"segment {index}: task {task.name!r} has a target of {len(task.target)} "
                    f"values; the candidate's has {size}"
                )
        names = [*segment.constraints, *(t.name for t in segment.tasks)]
        for name in names:
            if name not in teacher:
                raise ImitationError(
                    f"segment {index}: {name!r} is not a candidate of the teacher "
                    f"{plan.robot!r}: is the document from another robot?"
                )
            if name not in imitator:
                raise ImitationError(
                    f"segment {index}: the imitator {imitator.robot.name!r} has no candidate "
                    f"{name!r} the stack needs (its candidates: {', '.join(imitator.names)})"
                )


def _frame(t: float, dt: float, n_frames: int) -> int:
    return int(min(max(round(t / dt), 0), n_frames - 1))


def _schedule(plan: Plan, n_frames: int, dt: float) -> list[tuple[int, int, PlannedSegment | None]]:
    """Frames [start, stop) of each planned segment; a hold before the first one's window."""
    starts = [_frame(s.t_start, dt, n_frames) for s in plan.segments]
    if len(plan.segments) > 1:  # segments tile the motion: each runs until the next begins
        starts[0] = 0
    spans: list[tuple[int, int, PlannedSegment | None]] = []
    if starts[0] > 0:
        spans.append((0, starts[0], None))
    stops = [*starts[1:], n_frames]
    for segment, start, stop in zip(plan.segments, starts, stops, strict=True):
        if stop > start:
            spans.append((start, stop, segment))
    return spans


def _runnable(task: PlannedTask) -> str | None:
    """Why a planned task cannot run (None: it can)."""
    if task.target is None:
        return "its target is unidentifiable"
    if task.model in MINIMUM_JERK:
        timing = [task.parameters.get(k) for k in ("t0", "t1", "t2", "t3")]
        if any(v is None for v in timing):
            return "its minimum-jerk timing is unidentifiable"
        return None
    if task.model == SECOND_ORDER:
        if task.parameters.get("kp") is None or task.parameters.get("kd") is None:
            return "its PD gains are unidentifiable"
        return None
    if task.gain is None or not task.gain > 0:
        return "its gain is unidentifiable"
    return None


class _Imitator:
    """Builds and runs the imitator's controllers over the schedule."""

    def __init__(self, robot: RobotModel, library: CandidateLibrary, body_map: BodyMap) -> None:
        self.robot, self.library, self.body_map = robot, library, body_map
        self.velocity_stack = MinimumJerkController(robot)
        self.second_order = AccelerationStackController(robot)
        state = KinematicState(robot).update(robot.stance)
        # held features keep the imitator's values at its start throughout: no drift
        self.held_values = {
            name: library[name].feature(state) for name in library.names if library[name].holdable
        }

    def segment(
        self,
        start: int,
        stop: int,
        planned: PlannedSegment | None,
        dt: float,
        previous: ImitatedSegment | None = None,
    ) -> ImitatedSegment:
        """The segment as the imitator runs it; ``previous``, the one run just before, tells
        which tasks go on toward the same target (see :meth:`_balance_delays`)."""
        if planned is None or not planned.explained:
            feet = tuple(c for c in FEET if c in self.library)
            why = {} if planned is None else {"*": "the recogniser did not explain it"}
            label = None if planned is None else planned.label
            return ImitatedSegment(start, stop, label, HOLD, feet, (), why, contacts=feet)
        constraints = tuple(c for c in planned.constraints if self.library[c].holdable)
        contacts = tuple(c for c in constraints if c in planned.contacts)
        tasks: list[ImitatedTask] = []
        skipped: dict[str, str] = {}
        for task in planned.tasks:
            if task.name in constraints:
                continue
            reason = _runnable(task)
            if reason is not None:
                skipped[task.name] = reason
                continue
            assert task.target is not None
            feet = tuple(c for c in contacts if c in FEET)
            mapped = self.body_map.map(task.name, task.target, feet)
            parameters = {k: float(v) for k, v in task.parameters.items() if v is not None}
            if task.model in MINIMUM_JERK:  # onset from the segment's start, on its clock
                parameters["t0"] = max(0.0, parameters["t0"] - start * dt)
            tasks.append(
                ImitatedTask(task.name, task.model, task.target, mapped, task.gain, parameters)
            )
        running = _running(tasks, previous, start, dt)
        return ImitatedSegment(
            start,
            stop,
            planned.label,
            planned.family,
            constraints,
            tuple(tasks),
            skipped,
            contacts,
            self._balance_delays(tasks, constraints, running),
            running,
        )

    def _lifted_foot(self, task: ImitatedTask) -> str | None:
        """The foot candidate whose sole ``task`` moves (a relative position moves its other
        frame; a frame task its frame), if any."""
        if task.name in FEET:
            return task.name
        candidate = self.library[task.name]
        moved = getattr(candidate, "other_frame", None) or getattr(candidate, "frame", None)
        feet = [f for f in FEET if f in self.library]
        return next((f for f in feet if getattr(self.library[f], "frame", None) == moved), None)

    def _balance_delays(
        self, tasks: list[ImitatedTask], constraints: tuple[str, ...], running: dict[str, float]
    ) -> dict[str, float]:
        """Task → delay [s] of the tasks that lift a foot while a CoM task moves the CoM: the
        time the CoM task still needs to cover 90 % of its way, ``running`` [s] being how long
        each task has already run toward its target (in the segments before)."""
        times = [  # 90 % of the way: e^{-λt} = 0.1, or (1 + ωt) e^{-ωt} ≈ 0.1 at ωt = 3.9
            (
                PD_NINETY / np.sqrt(t.parameters["kp"])
                if t.model == SECOND_ORDER
                else np.log(10.0) / t.gain
            )
            - running.get(t.name, 0.0)
            for t in tasks
            if self.library[t.name].kind == "com"
            and t.model not in MINIMUM_JERK
            and (t.model == SECOND_ORDER or (t.gain is not None and t.gain > 0))
        ]
        if not times or max(times) <= 0:
            return {}
        delay = float(max(times))
        return {
            t.name: delay
            for t in tasks
            if self._lifted_foot(t) is not None and self._lifted_foot(t) not in constraints
        }

    def _held_target(self, segment: ImitatedSegment, name: str) -> np.ndarray | None:
        return self.held_values[name] if name in segment.contacts else None

    def _velocity_entries(
        self, segment: ImitatedSegment, waiting: tuple[str, ...] = ()
    ) -> tuple[Any, ...]:
        """The segment's velocity-stack entries; ``waiting`` tasks not yet, their feet held."""
        held = [*segment.constraints, *(self._lifted_foot_of(segment, n) for n in waiting)]
        entries: list[Any] = [
            StackEntry(self.library[c], CONSTRAINT_GAIN, self._held_target(segment, c), held=True)
            for c in held
        ]
        if segment.family == HOLD and "posture" in self.library:  # stand still
            entries.append(StackEntry(self.library["posture"], CONSTRAINT_GAIN))
        for task in segment.tasks:
            if task.name in waiting:
                continue
            candidate, target = self.library[task.name], task.mapped.target
            if task.model in MINIMUM_JERK:
                duration = sum(task.parameters[k] for k in ("t1", "t2", "t3"))
                entries.append(MinimumJerkEntry(candidate, target, task.parameters["t0"], duration))
            else:
                gain = task.gain if task.gain is not None else CONSTRAINT_GAIN
                entries.append(StackEntry(candidate, gain, target))
        return tuple(entries)

    def _lifted_foot_of(self, segment: ImitatedSegment, name: str) -> str:
        task = next(t for t in segment.tasks if t.name == name)
        foot = self._lifted_foot(task)
        assert foot is not None  # only such tasks wait
        return foot

    def _second_order_entries(
        self, segment: ImitatedSegment, waiting: tuple[str, ...] = ()
    ) -> tuple[Any, ...]:
        """The segment's second-order entries; ``waiting`` tasks not yet, their feet held."""
        held = [*segment.constraints, *(self._lifted_foot_of(segment, n) for n in waiting)]
        entries: list[Any] = [
            SecondOrderEntry.critically_damped(
                self.library[c], HELD_FREQUENCY, self._held_target(segment, c), held=True
            )
            for c in held
        ]
        for task in segment.tasks:
            if task.name in waiting:
                continue
            candidate, target = self.library[task.name], task.mapped.target
            if task.model == SECOND_ORDER:
                kp, kd = task.parameters["kp"], task.parameters["kd"]
                entries.append(SecondOrderEntry(candidate, kp, kd, target))
            else:  # an exponential task beside PD ones: the critically damped PD of that rate
                gain = task.gain if task.gain is not None else HELD_FREQUENCY
                entries.append(SecondOrderEntry.critically_damped(candidate, gain, target))
        return tuple(entries)

    def simulate(
        self, run: list[ImitatedSegment], q0: np.ndarray, dt: float, last: int
    ) -> tuple[np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Consecutive segments of one controller from ``q0`` at frame ``run[0].start`` to
        frame ``last``: (q ``(last − start + 1, nq)``, position limit flags, truth segments
        on the motion's clock)."""
        first = run[0].start
        second_order = run[0].family == SECOND_ORDER
        controller = self.second_order if second_order else self.velocity_stack
        build = self._second_order_entries if second_order else self._velocity_entries
        phases = []
        for segment in run:
            label, begin = segment.label or segment.family, (segment.start - first) * dt
            waiting = tuple(segment.delays)
            wait = round(max(segment.delays.values(), default=0.0) / dt) * dt
            if wait > 0:  # balance first: the foot waits (see the module doc)
                phases.append(Phase(begin, build(segment, waiting), label))
                begin += wait
                if begin >= (segment.stop - first) * dt:
                    continue
            phases.append(Phase(begin, build(segment), label))
        simulation = controller.simulate(phases, (last - first) * dt, dt, q0=q0)
        assert simulation.motion.truth is not None
        truth = simulation.motion.truth["segments"]
        for record in truth:
            record["t_start"] += first * dt
            record["t_end"] += first * dt
        return simulation.motion.q, simulation.saturated, truth

    def run(
        self, segments: list[ImitatedSegment], n_frames: int, dt: float
    ) -> tuple[np.ndarray, np.ndarray, list[dict[str, Any]], list[ImitatedSegment]]:
        """(q ``(T, nq)``, position limit flags ``(T,)``, truth segments, the segments as
        they ran) of the schedule."""
        q = np.empty((n_frames, self.robot.nq))
        q[0] = self.robot.stance
        limited = np.zeros(n_frames, dtype=bool)
        truth: list[dict[str, Any]] = []
        ran: list[ImitatedSegment] = []
        for _, group in itertools.groupby(segments, key=lambda s: s.family == SECOND_ORDER):
            run = list(group)
            first = run[0].start
            last = min(run[-1].stop, n_frames - 1)  # the next run starts from this frame
            try:
                q[first : last + 1], flags, records = self.simulate(run, q[first], dt, last)
            except ControllerError:
                if run[0].family != SECOND_ORDER:
                    raise
                # the acceleration stack diverged (PD gains the imitator cannot follow): the
                # segments run as velocity stacks at the PDs' pace instead, and say so
                run = [_as_first_order(s) for s in run]
                q[first : last + 1], flags, records = self.simulate(run, q[first], dt, last)
            limited[first : last + 1] |= flags
            truth.extend(records)
            ran.extend(run)
        return q, limited, truth, ran


CONTINUED = 0.01  # [m or rad] a task whose mapped target moved less than this goes on


def _running(
    tasks: list[ImitatedTask], previous: ImitatedSegment | None, start: int, dt: float
) -> dict[str, float]:
    """Task name → how long [s] it has run toward its target before frame ``start``: the
    tasks that go on from ``previous`` with the same model and (within :data:`CONTINUED`)
    the same mapped target, counted from when they set out (after any wait of theirs)."""
    if previous is None:
        return {}
    before = {t.name: t for t in previous.tasks}
    running = {}
    for task in tasks:
        earlier = before.get(task.name)
        if (
            earlier is not None
            and earlier.model == task.model
            and np.linalg.norm(earlier.mapped.target - task.mapped.target) <= CONTINUED
        ):
            ran = (start - previous.start) * dt - previous.delays.get(task.name, 0.0)
            running[task.name] = previous.running.get(task.name, 0.0) + max(ran, 0.0)
    return running


PD_HALF = 1.678  # ωt at which a critically damped PD from rest has covered half its way


def _as_first_order(segment: ImitatedSegment) -> ImitatedSegment:
    """The segment with its PD tasks as exponential ones of the same half time
    (λ = ln 2 · ω / 1.678, ω = √k_p)."""
    tasks = tuple(
        replace(
            t, model="exponential", gain=float(np.log(2.0) * np.sqrt(t.parameters["kp"]) / PD_HALF)
        )
        if t.model == SECOND_ORDER
        else t
        for t in segment.tasks
    )
    skipped = {
        **segment.skipped,
        "second-order": "the acceleration stack diverged on the imitator: its PD tasks ran "
        "as exponential ones of the same half time",
    }
    return replace(segment, family="strict-priority", tasks=tasks, skipped=skipped)


class LiveImitation:
    """Imitation segment by segment, as a stream decides them (``WS /v1/stream?imitate=``).

    Each :meth:`extend` runs one decided segment's stack from where the imitator stopped and
    returns its configurations; the targets are mapped from the teacher's first frame, given
    at construction. The imitator's configurations trail the teacher's by the decision delay.
    """

    def __init__(
        self,
        teacher: str | RobotModel,
        robot: str | RobotModel,
        teacher_q0: np.ndarray,
        dt: float,
        mapping: TargetMapping | None = None,
    ) -> None:
        teacher_robot = teacher if isinstance(teacher, RobotModel) else load_robot(teacher)
        imitator = robot if isinstance(robot, RobotModel) else load_robot(robot)
        self.teacher_library = load_candidates(teacher_robot)
        self.library = load_candidates(imitator)
        self.mapping = mapping or TargetMapping()
        self.body_map = BodyMap(
            measure_body(self.teacher_library, np.asarray(teacher_q0, dtype=float)),
            measure_body(self.library, imitator.stance),
            self.mapping,
        )
        self._runner = _Imitator(imitator, self.library, self.body_map)
        self.dt = dt
        self.q = imitator.stance.copy()  # at frame self.frames, the first not yet returned
        self.frames = 0
        self.last: ImitatedSegment | None = None  # the segment extend ran last

    def resume(self, q: np.ndarray, frames: int) -> None:
        """Go on from configuration ``q`` at frame ``frames`` (another process's state)."""
        q = np.asarray(q, dtype=float)
        if q.shape != self.q.shape or not np.all(np.isfinite(q)) or frames < 0:
            raise ImitationError("resume needs the imitator's finite configuration and a frame ≥ 0")
        self.q, self.frames = q.copy(), int(frames)

    def extend(self, stack: Stack | dict[str, Any], stop: int) -> np.ndarray:
        """Run ``stack`` (a segment decided on the teacher) from the first frame not yet
        imitated to frame ``stop`` (exclusive) of the teacher's clock: their configurations
        ``(stop − start, nq)``, the first one the imitator's stance on the first call.

        Raises:
            ImitationError: the stack is malformed, of another teacher, or needs a candidate
                the imitator lacks.
        """
        plan = plan_from(stack)
        if plan.robot != self.teacher_library.robot.name:
            raise ImitationError(
                f"the stack was recognised on {plan.robot!r}, the teacher is "
                f"{self.teacher_library.robot.name!r}"
            )
        _check_candidates(plan, self.teacher_library, self.library)
        start = self.frames
        if stop <= start:
            return np.zeros((0, self.q.shape[0]))
        segment = self._runner.segment(start, stop, plan.segments[0], self.dt, self.last)
        q, _, _ = self._runner.simulate([segment], self.q, self.dt, stop)
        self.q, self.frames = q[-1], stop  # frame stop: where the next segment starts
        self.last = segment
        return q[:-1]


MODES = ("auto", "stack", "segments")


def recognise(
    motion: Motion, mode: str = "auto", candidates: CandidateLibrary | None = None
) -> Stack | Segmentation:
    """What to imitate of ``motion``: its stack (``stack``, :func:`identify_stack` on the span
    that moves), its segments (``segments``, :func:`segment_motion`), or (``auto``) the
    segments when there are several, else the stack."""
    if mode not in MODES:
        raise ImitationError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "stack":
        return identify_stack(motion, candidates)
    context = prepare_identification(motion, candidates)  # one sweep for both answers
    try:
        segmentation = segment_motion(motion, candidates, context=context)
    except MotionError:  # shorter than one segment
        if mode == "segments":
            raise
        segmentation = None
    if segmentation is not None and (mode == "segments" or len(segmentation.segments) > 1):
        return segmentation
    start, stop = moving_span(context.velocity, context.settings)  # as identify_stack does
    return identify_window(context, start, stop, contacts=motion.contacts)


def imitate(
    source: Stack | Segmentation | dict[str, Any],
    teacher: Motion,
    robot: str | RobotModel,
    mapping: TargetMapping | None = None,
    candidates: CandidateLibrary | None = None,
    teacher_candidates: CandidateLibrary | None = None,
) -> Imitation:
    """Run the stack or segments recognised on ``teacher`` on ``robot`` (see the module doc).

    Args:
        source: the recognised Stack or Segmentation, or its JSON document.
        teacher: the teacher's motion (its clock, and its start for the target mapping).
        robot: the imitator (a registry name or a loaded model).
        mapping: how targets are carried between bodies (:class:`TargetMapping` defaults).
        candidates: the imitator's candidate library (its default if None).
        teacher_candidates: the teacher's (its default if None).

    Raises:
        ImitationError: the document is malformed or of another robot than ``teacher``, or
            the imitator lacks a candidate the stack needs.
    """
    plan = plan_from(source)
    if plan.robot != teacher.robot:
        raise ImitationError(
            f"the stack was recognised on {plan.robot!r} but the teacher's motion is of "
            f"{teacher.robot!r}"
        )
    imitator = robot if isinstance(robot, RobotModel) else load_robot(robot)
    teacher_robot = load_robot(teacher.robot)
    teacher_library = teacher_candidates or load_candidates(teacher_robot)
    library = candidates or load_candidates(imitator)
    _check_candidates(plan, teacher_library, library)
    mapping = mapping or TargetMapping()
    body_map = BodyMap(
        measure_body(teacher_library, teacher.q[0]),
        measure_body(library, imitator.stance),
        mapping,
    )
    runner = _Imitator(imitator, library, body_map)
    segments: list[ImitatedSegment] = []
    for start, stop, planned in _schedule(plan, teacher.n_frames, teacher.dt):
        previous = segments[-1] if segments else None
        segments.append(runner.segment(start, stop, planned, teacher.dt, previous))
    q, limited, truth, segments = runner.run(segments, teacher.n_frames, teacher.dt)
    contacts = tuple(c for c in teacher.contacts if c in library)
    motion = make_motion(
        imitator,
        q,
        dt=teacher.dt,
        contacts=contacts,
        truth={
            "controller": "imitation",
            "teacher": teacher.robot,
            "mapping": {"frame": mapping.frame, "scale": mapping.scale},
            "segments": truth,
        },
    )
    logger.info("imitated %d segments of %s on %s", len(segments), teacher.robot, imitator.name)
    return Imitation(
        motion=motion,
        teacher=teacher,
        segments=tuple(segments),
        mapping=mapping,
        position_limited=limited,
        body_map=body_map,
    )
