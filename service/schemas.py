"""Request and response bodies of the REST API (pydantic; they make the OpenAPI document).

Motions travel as the library's JSON motion document (``sotseq/motion/v1``); stacks and
segments as the library's documents (``sotseq/stack/v1``, ``sotseq/segments/v1``).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, PlainValidator, TypeAdapter
from pydantic.json_schema import WithJsonSchema

from sotseq.sequences.segmentation import DEFAULT_EFFECTORS
from sotseq.sequences.sequence_model import (
    DEFAULT_MODEL,
    MAX_DEMONSTRATIONS,
    MAX_EFFECTORS,
    MAX_STATES,
    MODEL_NAME_PATTERN,
    valid_model_name,
)

NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$"


_LISTS: dict[int, TypeAdapter[Any]] = {
    1: TypeAdapter(list[float]),
    2: TypeAdapter(list[list[float]]),
}


def _numbers(ndim: int) -> PlainValidator:
    """Validate a field of numbers, ``ndim`` levels of lists in JSON, into a float64 array.

    Request bodies come with theirs already arrays (:mod:`sotseq.io.json_stream`: a list of
    floats costs 4× the array); lists (a model built in Python) are validated as such.
    """
    what = "a list of numbers" if ndim == 1 else "a list of rows of numbers"

    def validate(value: Any) -> np.ndarray:
        if isinstance(value, np.ndarray):
            if value.ndim != ndim and value.size:
                raise ValueError(f"must be {what}")
            return value.reshape((0,) * ndim) if not value.size else value
        if isinstance(value, list):
            return np.asarray(_LISTS[ndim].validate_python(value), dtype=float)
        raise ValueError(f"must be {what}")

    return PlainValidator(validate)


Vector = Annotated[Any, _numbers(1), WithJsonSchema(_LISTS[1].json_schema())]
Matrix = Annotated[Any, _numbers(2), WithJsonSchema(_LISTS[2].json_schema())]


class MotionIn(BaseModel):
    """A joint trajectory: ``q`` (T × width) with ``dt`` or ``timestamps``."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    schema_: Literal["sotseq/motion/v1"] | None = Field(
        default=None, alias="schema", description="as motion files carry it"
    )
    robot: str = Field(default="talos", description="registry name (GET /v1/robots)")
    dt: float | None = Field(default=None, description="sampling period [s]")
    timestamps: Vector | None = Field(default=None, description="frame times [s]")
    q: Matrix = Field(description="joint values, one row per frame [rad, m]")
    joint_names: list[str] | None = Field(
        default=None, description="order of the non-root columns (default: the robot's)"
    )
    contacts: list[str] = Field(default_factory=list, description="candidates held in contact")
    truth: dict[str, Any] | None = Field(
        default=None, description="labelled segments, for training (as `sotseq simulate` writes)"
    )

    def document(self) -> dict[str, Any]:
        return self.model_dump(exclude_none=True, by_alias=True)


class IdentifyRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    motion: MotionIn
    library: dict[str, Any] | None = Field(
        default=None,
        description="a candidate library document (as GET /v1/robots/{name}/candidates gives); "
        "default: the robot's",
    )
    candidates: list[str] | None = Field(
        default=None, description="candidate names to consider (default: all of the library)"
    )
    window: float = Field(default=0.1, gt=0, le=2.0, description="velocity filter window [s]")
    noise_std: float | None = Field(default=None, ge=0, le=1.0, description="joint noise σ [rad]")
    family: Literal["auto", "strict-priority", "weighted-qp"] = Field(
        default="auto",
        description="controller family: auto compares strict priority with a weighted QP "
        "where the stack may be a soft controller's",
    )


class SegmentRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    motion: MotionIn
    model: str = Field(default=DEFAULT_MODEL, pattern=NAME_PATTERN)


class MappingIn(BaseModel):
    """How targets are carried from the teacher's body to the imitator's
    (:class:`~sotseq.imitation.TargetMapping`)."""

    model_config = ConfigDict(extra="forbid")

    frame: Literal["shoulder", "root"] = Field(
        default="shoulder", description="hand targets from the shoulder, or from the ground frame"
    )
    scale: Literal["limb", "stature", "none"] = Field(
        default="limb",
        description="hands by arm length and other points by stature, all by stature, or none",
    )


class ImitateRequest(BaseModel):
    """The teacher's motion and the robot to run it on; ``stack`` skips the recognition."""

    model_config = ConfigDict(extra="forbid")

    motion: MotionIn = Field(description="the teacher's motion")
    on: str = Field(max_length=64, description="the imitator: a registry robot (GET /v1/robots)")
    mode: Literal["auto", "stack", "segments"] | None = Field(
        default=None,
        description="what to recognise: one stack, segments, or (auto, the default) segments "
        "when there are several",
    )
    mapping: MappingIn = Field(default_factory=MappingIn)
    stack: dict[str, Any] | None = Field(
        default=None,
        description="a `sotseq/stack/v1` or `sotseq/segments/v1` document recognised on this "
        "motion (as /v1/identify, /v1/segment or an earlier /v1/imitate gives it), imitated "
        "instead of recognising again",
    )


class ImitateResponse(BaseModel):
    motion: dict[str, Any] = Field(
        description="the imitator's motion (`sotseq/motion/v1`), on the teacher's clock"
    )
    stack: dict[str, Any] | None = Field(
        description="the document recognised and imitated (`sotseq/stack/v1` or "
        "`sotseq/segments/v1`); null when the request carried it"
    )
    report: dict[str, Any] = Field(
        description="what the imitator reached, how fast, limits, balance "
        "(`sotseq/imitation-report/v1`)"
    )


class BvhIn(BaseModel):
    """A motion-capture recording: the BVH file's text, and how to read and map it."""

    model_config = ConfigDict(extra="forbid")

    bvh: str = Field(min_length=1, description="the BVH file's text")
    skeleton_map: str | dict[str, Any] | None = Field(
        default=None,
        description="a shipped skeleton map's name (bandai-namco, cmu, mixamo), or a "
        "`sotseq/skeleton-map/v1` document; default: the first shipped map that fits",
    )
    units: str | float = Field(
        default="auto", description="auto, m, cm, mm, inch, or metres per file unit"
    )
    up: Literal["y", "z"] = Field(default="y", description="the file's up axis")


class ActionsRequest(BaseModel):
    """Exactly one of ``motion`` and ``recording``."""

    model_config = ConfigDict(extra="forbid")

    motion: MotionIn | None = None
    recording: BvhIn | None = None
    cartesian: bool = Field(
        default=False, description="a recording's joints directly, without retargeting"
    )


def _storable_name(name: str) -> str:
    if not valid_model_name(name):
        raise ValueError("a model name must not end in '.json'")
    return name


class TrainRequest(BaseModel):
    """What :func:`~sotseq.sequences.sequence_model.check_training_inputs` checks further."""

    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, AfterValidator(_storable_name)] = Field(
        pattern=MODEL_NAME_PATTERN,
        description="the model's name: 1 to 64 letters, digits, '.', '_', '-', starting with a "
        "letter or a digit, not ending in '.json'",
    )
    demonstrations: list[MotionIn] = Field(min_length=1, max_length=MAX_DEMONSTRATIONS)
    labels: bool = Field(default=True, description="supervised, from each demo's truth")
    states: int | None = Field(
        default=None, ge=1, le=MAX_STATES, description="for unlabelled training"
    )
    effectors: list[str] = Field(
        default_factory=lambda: list(DEFAULT_EFFECTORS),
        min_length=1,
        max_length=MAX_EFFECTORS,
        description="candidates whose targets make the features (points: hands, feet, com)",
    )
    seed: int = Field(default=0, ge=0, le=2**31 - 1)


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    worker: int = Field(description="process id of the worker that answered")


class RobotInfo(BaseModel):
    name: str
    nq: int
    nv: int
    joint_names: list[str]
    contacts: list[str]


class ModelInfo(BaseModel):
    """A listed model; one whose file cannot be read has only ``name``, ``shipped``, ``error``."""

    name: str
    shipped: bool
    robot: str | None = None
    labels: list[str] = Field(default_factory=list)
    effectors: list[str] = Field(default_factory=list)
    supervised: bool | None = None
    metadata: dict[str, Any] = Field(default_factory=dict)
    error: str | None = Field(default=None, description="why the model file cannot be read")


class Job(BaseModel):
    id: str
    status: Literal["queued", "running", "done", "failed"]
    model: str
    progress: float = Field(description="fraction of demonstrations segmented")
    detail: str | None = None
    status_url: str


class Problem(BaseModel):
    detail: str
