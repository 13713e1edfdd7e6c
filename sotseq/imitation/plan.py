"""What to imitate: a recognised stack or segmentation, read as the segments to execute.

Imitation runs from the documents identification and segmentation write (``sotseq/stack/v1``,
``sotseq/segments/v1``), so a stack recognised earlier, by the service or on another machine,
is imitated exactly as one recognised in the same process. :func:`plan_from` takes either the
library objects or their JSON.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sotseq.errors import ImitationError, MotionError
from sotseq.identification.stack import STACK_SCHEMA, Stack, stack_to_json
from sotseq.motion import Motion
from sotseq.sequences.segmentation import SEGMENTS_SCHEMA, Segmentation, segmentation_to_json

CONTACT_REASONS = ("contact", "given")  # held where they are when the motion starts
HOLD_REASONS = (*CONTACT_REASONS, "held", "balance")  # the others: where the segment starts
SECOND_ORDER = "second-order"
MINIMUM_JERK = ("minimum-jerk", "minimum-jerk-path")
# a weighted QP's tasks (model ``weighted-qp``, listed by decreasing weight) are run as a
# strict-priority stack in that order: the imitator has no weighted controller of its own yet
MODELS = ("exponential", "posture-regulariser", "weighted-qp", SECOND_ORDER, *MINIMUM_JERK)


@dataclass(frozen=True)
class PlannedTask:
    """One recognised task: its model and fitted parameters (None where unidentifiable)."""

    name: str
    model: str
    target: np.ndarray | None
    gain: float | None
    parameters: dict[str, float | None] = field(default_factory=dict)


@dataclass(frozen=True)
class PlannedSegment:
    """A stack to run from ``t_start`` to ``t_end`` [s] of the teacher's motion.

    Attributes:
        constraints: candidates held (contacts, held features).
        contacts: those of them that are contacts or given constraints, held where they are
            at the motion's start; the others are held where they are at the segment's.
        tasks: the recognised tasks in priority order.
        explained: False for a stack the recogniser called "not explained" (nothing is run:
            the imitator holds its posture).
    """

    t_start: float
    t_end: float
    label: str | None
    constraints: tuple[str, ...]
    tasks: tuple[PlannedTask, ...]
    explained: bool = True
    contacts: tuple[str, ...] = ()

    @property
    def family(self) -> str:
        """The controller family that runs it: ``second-order`` when a task follows that model,
        ``minimum-jerk`` when one follows a minimum-jerk profile, else ``strict-priority``."""
        models = {t.model for t in self.tasks}
        if SECOND_ORDER in models:
            return SECOND_ORDER
        if models & set(MINIMUM_JERK):
            return "minimum-jerk"
        return "strict-priority"


@dataclass(frozen=True)
class Plan:
    """The teacher's robot and the segments recognised on its motion, in time order."""

    robot: str
    segments: tuple[PlannedSegment, ...]


def _floats(value: Any, what: str) -> np.ndarray | None:
    if value is None or any(v is None for v in value):
        return None
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ImitationError(f"{what} must be a list of numbers") from None
    if array.ndim != 1 or not np.all(np.isfinite(array)):
        raise ImitationError(f"{what} must be a list of finite numbers")
    return array


def _number(value: Any, what: str) -> float | None:
    """A finite number, or None for null (and for NaN: a Stack's document writes a model
    without that parameter, a minimum jerk's gain, as NaN)."""
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise ImitationError(f"{what} must be a finite number or null, got {value!r}")
    return float(value)


def _task(document: Any, where: str) -> PlannedTask:
    if not isinstance(document, dict):
        raise ImitationError(f"{where}: a task must be an object")
    name, model = document.get("name"), document.get("model")
    if not isinstance(name, str) or not isinstance(model, str):
        raise ImitationError(f"{where}: a task needs a string 'name' and 'model'")
    if model not in MODELS:
        raise ImitationError(
            f"{where}: task {name!r} follows an unknown model {model!r} "
            f"(known: {', '.join(MODELS)})"
        )
    parameters = document.get("parameters") or {}
    if not isinstance(parameters, dict):
        raise ImitationError(f"{where}: task {name!r}: 'parameters' must be an object")
    return PlannedTask(
        name=name,
        model=model,
        target=_floats(document.get("target"), f"{where}: task {name!r} target"),
        gain=_number(document.get("gain"), f"{where}: task {name!r} gain"),
        parameters={
            str(k): _number(v, f"{where}: task {name!r} parameter {k!r}")
            for k, v in parameters.items()
        },
    )


def _segment(document: Any, label: str | None, where: str) -> PlannedSegment:
    if not isinstance(document, dict) or document.get("schema") != STACK_SCHEMA:
        raise ImitationError(f"{where}: expected a {STACK_SCHEMA} document")
    t_start = _number(document.get("t_start"), f"{where}: t_start")
    t_end = _number(document.get("t_end"), f"{where}: t_end")
    if t_start is None or t_end is None or not 0 <= t_start <= t_end:
        raise ImitationError(f"{where}: needs 0 ≤ t_start ≤ t_end")
    constraints = document.get("constraints") or []
    tasks = document.get("tasks") or []
    if not isinstance(constraints, list) or not isinstance(tasks, list):
        raise ImitationError(f"{where}: 'constraints' and 'tasks' must be lists")
    held, contacts = [], []
    for constraint in constraints:
        if not isinstance(constraint, dict) or not isinstance(constraint.get("name"), str):
            raise ImitationError(f"{where}: a constraint needs a string 'name'")
        if constraint.get("reason") in HOLD_REASONS:
            held.append(constraint["name"])
        if constraint.get("reason") in CONTACT_REASONS:
            contacts.append(constraint["name"])
    return PlannedSegment(
        t_start=t_start,
        t_end=t_end,
        label=label if isinstance(label, str) else None,
        constraints=tuple(held),
        tasks=tuple(_task(t, where) for t in tasks),
        explained=document.get("verdict", "explained") == "explained",
        contacts=tuple(contacts),
    )


def plan_from(source: Stack | Segmentation | dict[str, Any]) -> Plan:
    """The plan of a Stack, a Segmentation, or one of their JSON documents.

    Raises:
        ImitationError: the document is neither, or is malformed.
    """
    if isinstance(source, Stack):
        source = stack_to_json(source)
    elif isinstance(source, Segmentation):
        source = segmentation_to_json(source)
    if not isinstance(source, dict):
        raise ImitationError("imitation takes a stack or a segments document (a JSON object)")
    schema, robot = source.get("schema"), source.get("robot")
    if not isinstance(robot, str):
        raise ImitationError("the document names no teacher 'robot'")
    if schema == STACK_SCHEMA:
        segments: tuple[PlannedSegment, ...] = (_segment(source, None, "stack"),)
    elif schema == SEGMENTS_SCHEMA:
        items = source.get("segments")
        if not isinstance(items, list) or not items:
            raise ImitationError("a segments document needs a non-empty 'segments' list")
        segments = tuple(
            _segment(
                item.get("stack") if isinstance(item, dict) else None,
                item.get("label") if isinstance(item, dict) else None,
                f"segment {i}",
            )
            for i, item in enumerate(items)
        )
        for previous, segment in itertools.pairwise(segments):
            if segment.t_start < previous.t_start:
                raise ImitationError("segments must be in time order")
    else:
        raise ImitationError(
            f"unknown document schema {schema!r}: imitation takes {STACK_SCHEMA} or "
            f"{SEGMENTS_SCHEMA}"
        )
    return Plan(robot=robot, segments=segments)


def truth_document(motion: Motion) -> dict[str, Any]:
    """A generated motion's ground truth (the stacks that made it) as a segments document:
    what a perfect recogniser would hand to imitation (held tasks as constraints, contacts
    for the feet; every other task exponential with its true target and gain).

    Raises:
        MotionError: the motion carries no generator's truth.
    """
    segments = (motion.truth or {}).get("segments")
    if not isinstance(segments, list) or not segments:
        raise MotionError("the motion carries no ground truth segments (not generated?)")
    documents = []
    for record in segments:
        constraints = [
            {"name": t["name"], "reason": "contact" if "foot" in t["name"] else "held"}
            for t in record["tasks"]
            if t.get("held")
        ]
        tasks = [
            {"name": t["name"], "model": "exponential", "target": t["target"], "gain": t["gain"]}
            for t in record["tasks"]
            if not t.get("held")
        ]
        stack = {
            "schema": STACK_SCHEMA,
            "robot": motion.robot,
            "t_start": record["t_start"],
            "t_end": record["t_end"],
            "constraints": constraints,
            "tasks": tasks,
        }
        documents.append({"label": record.get("label"), "stack": stack})
    return {"schema": SEGMENTS_SCHEMA, "robot": motion.robot, "segments": documents}
