"""Batch runs: one job per motion file — identify, segment or actions — on an :class:`Engine`.

**Inputs** (:func:`discover_inputs`): a directory (the files directly in it whose format the
job reads, sorted; not its subdirectories), a glob (``**`` recurses), or one file. Formats:
:data:`~sotseq.io.motion_files.FORMATS` for every job, and ``.bvh`` recordings for
``actions`` (retargeted onto the human model, as ``sotseq actions`` does by default). Files
inside the output directory are never inputs.

**Results**, one per input, written by the job itself (on the worker) atomically as
``OUTPUT/<name>.<do>.json``: the document the single command writes (``sotseq/stack/v1``,
``sotseq/segments/v1``, ``sotseq/actions/v1``) with one more key, ``batch``, recording the
input (absolute path, size [bytes], modification time [ns]), the job, the sequence model
(name and SHA-256 of its JSON) for ``segment``, the compute time [s], the host and when it
finished. ``<name>`` is the input's stem; inputs of one run that share a stem (``a/walk.npz``,
``b/walk.npz``, ``walk.csv``) are named ``<stem>-<8 hex digits of the SHA-1 of the absolute
path>`` instead. A job that fails writes ``OUTPUT/<name>.<do>.error.json`` (the same record
and the one-line error) and no result; the other jobs go on.

**Reruns** skip every input whose result records the same input path, size and modification
time, job and model (:meth:`Job.is_done`): a run interrupted anywhere — the whole process
killed, a worker lost — is finished by running it again, which computes only what has no
result. Touching or rewriting an input reruns it; a different content with the same size and
modification time (a copy made with ``cp -p`` over an equal-size file) is not noticed. Failed
inputs are always retried: their error record never counts as done.

**The table** ``OUTPUT/batch.<do>.csv`` (and ``.parquet`` with pyarrow, on request) has one
row per input × window — identify: one window, the whole motion; segment: one per segment;
actions: one per movement and per walking interval; an input with none gets one row — with
the columns :data:`TABLE_COLUMNS`. It is rebuilt from the per-input documents at the end of
every run (:func:`table_rows`), so a rerun also rebuilds the table an interrupted run did not
write. ``OUTPUT/batch.<do>.report.json`` holds the run's counts and throughput.

The library calls are the single commands' own (:func:`sotseq.identify_stack`,
:meth:`SequenceModel.segment`, :func:`~sotseq.human.actions.recognise_actions`); results are
JSON, never pickles.
"""

from __future__ import annotations

import contextlib
import csv
import glob
import hashlib
import json
import logging
import math
import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sotseq.engine import Engine, SerialEngine
from sotseq.errors import SotseqError
from sotseq.io.atomic import atomic_write
from sotseq.io.motion_files import FORMATS as MOTION_FORMATS

logger = logging.getLogger(__name__)

DOS = ("identify", "segment", "actions")
RECORD_SCHEMA = "sotseq/batch-record/v1"
ERROR_SCHEMA = "sotseq/batch-error/v1"
REPORT_SCHEMA = "sotseq/batch-report/v1"
TABLE_COLUMNS = (
    "file",  # the input's absolute path
    "window",  # "start–end" [s]
    "t_start",  # [s]
    "t_end",  # [s]
    "label",  # identify: the verdict; segment: the model's label; actions: the movement's
    "probability",  # segment: the label's posterior probability
    "tasks",  # identify, segment: the recognised tasks; actions: the effector
    "parameters",  # compact: each task's target and gain (or law), a movement's fit
    "confidence",  # identify, segment: the stack's confidence; actions: the fit's R²
    "seconds",  # the input's compute time [s]
    "status",  # done, failed, or missing (no record: the run did not reach it)
    "error",  # the one-line error of a failed input
)
LONG_VECTOR = 6  # targets with more entries show as "(n values)" in the table


class BatchInputError(SotseqError):
    """A batch that cannot start: no input matches, an unknown job, an unusable output."""


def input_formats(do: str) -> tuple[str, ...]:
    """The file suffixes a job reads (lower case)."""
    _check_do(do)
    return (*MOTION_FORMATS, ".bvh") if do == "actions" else MOTION_FORMATS


def _check_do(do: str) -> None:
    if do not in DOS:
        raise BatchInputError(f"unknown job {do!r}; known: {', '.join(DOS)}")


def discover_inputs(
    source: str | os.PathLike[str], do: str, exclude: str | os.PathLike[str] | None = None
) -> list[Path]:
    """The input files of ``source`` (module doc) that ``do`` reads, absolute and sorted.

    ``exclude``: a directory whose files are never inputs (the output directory).

    Raises:
        BatchInputError: nothing matches (the message says which formats were looked for).
    """
    formats = input_formats(do)
    text = os.fspath(source)
    path = Path(text)
    if path.is_dir():
        candidates = list(path.iterdir())
    elif path.is_file():
        candidates = [path]
    else:
        candidates = [Path(p) for p in glob.glob(text, recursive=True)]
    excluded = Path(exclude).resolve() if exclude is not None else None
    found = sorted(
        {
            candidate.resolve()
            for candidate in candidates
            if candidate.suffix.lower() in formats
            and not candidate.name.startswith(".")
            and candidate.is_file()
        }
    )
    if excluded is not None:
        found = [p for p in found if excluded not in p.parents]
    if not found:
        raise BatchInputError(
            f"no input file in {text!r}: {do} reads {', '.join(formats)} files "
            "(a directory, a glob or a file)"
        )
    return found


@dataclass(frozen=True)
class Job:
    """One input's job: what to compute and where it goes; picklable (a task's argument).

    Attributes:
        input: the input file, absolute.
        do: ``identify``, ``segment`` or ``actions``.
        result, error: the result and error documents' paths, absolute.
        size: [bytes], mtime_ns: [ns] of the input when the batch was planned.
        model: the sequence model's JSON document (``segment``), shipped with the job so that
            workers on other machines need no copy of its file.
        model_name, model_sha256: its identity, recorded in the result.
    """

    input: str
    do: str
    result: str
    error: str
    size: int
    mtime_ns: int
    model: dict[str, Any] | None = field(default=None, repr=False)
    model_name: str | None = None
    model_sha256: str | None = None

    @property
    def key(self) -> dict[str, Any]:
        """What a result must record to count as this job's (module doc, Reruns)."""
        model = None
        if self.model_sha256 is not None:
            model = {"name": self.model_name, "sha256": self.model_sha256}
        return {
            "do": self.do,
            "input": self.input,
            "size": self.size,
            "mtime_ns": self.mtime_ns,
            "model": model,
        }

    def _matches(self, document: Any) -> bool:
        record = document.get("batch") if isinstance(document, dict) else None
        return isinstance(record, dict) and all(
            record.get(name) == value for name, value in self.key.items()
        )

    def is_done(self) -> bool:
        """Whether a result of this job exists (its record matches :attr:`key`)."""
        return self._matches(_read_document(self.result))


def _read_document(path: str | os.PathLike[str]) -> Any:
    """The JSON document at ``path`` (a result or an error record), or None if it is missing
    or unreadable (then the job runs again)."""
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except (OSError, ValueError):
        return None


def _output_names(inputs: Sequence[Path]) -> list[str]:
    """Each input's result name: its stem, or stem-<hash> for stems several inputs share."""
    stems = [p.stem.lower() for p in inputs]
    names = []
    for path, stem in zip(inputs, stems, strict=True):
        if stems.count(stem) > 1:
            digest = hashlib.sha1(str(path).encode(), usedforsecurity=False).hexdigest()
            names.append(f"{path.stem}-{digest[:8]}")
        else:
            names.append(path.stem)
    return names


@dataclass(frozen=True)
class BatchPlan:
    """A batch before it runs: every input's job, and which of them have a result already."""

    do: str
    output: Path
    jobs: tuple[Job, ...]
    todo: tuple[Job, ...]
    skipped: tuple[Job, ...]
    source: str = ""

    @property
    def table(self) -> Path:
        return self.output / f"batch.{self.do}.csv"

    @property
    def report(self) -> Path:
        return self.output / f"batch.{self.do}.report.json"


def plan_batch(
    source: str | os.PathLike[str],
    do: str,
    output: str | os.PathLike[str],
    model: str | os.PathLike[str] | None = None,
) -> BatchPlan:
    """Discover the inputs, load the sequence model (``segment``: ``model``, a name or a file,
    default the shipped one) and decide which inputs a result already covers. Reads only.

    Raises:
        BatchInputError: an unknown ``do``, no input, ``model`` given for another job, or an
            ``output`` that is not a directory.
        ModelFileError: the model cannot be found or read.
    """
    _check_do(do)
    folder = Path(output).absolute()
    if folder.exists() and not folder.is_dir():
        raise BatchInputError(f"the output {folder} is not a directory")
    if model is not None and do != "segment":
        raise BatchInputError(f"a sequence model is for segment jobs, not {do}")
    inputs = discover_inputs(source, do, exclude=folder)
    shipped: dict[str, Any] = {}
    if do == "segment":
        shipped = _model_fields(model)
    jobs = []
    for path, name in zip(inputs, _output_names(inputs), strict=True):
        status = path.stat()
        jobs.append(
            Job(
                input=str(path),
                do=do,
                result=str(folder / f"{name}.{do}.json"),
                error=str(folder / f"{name}.{do}.error.json"),
                size=status.st_size,
                mtime_ns=status.st_mtime_ns,
                **shipped,
            )
        )
    done = [job.is_done() for job in jobs]
    return BatchPlan(
        do=do,
        output=folder,
        jobs=tuple(jobs),
        todo=tuple(j for j, d in zip(jobs, done, strict=True) if not d),
        skipped=tuple(j for j, d in zip(jobs, done, strict=True) if d),
        source=os.fspath(source),
    )


def _model_fields(model: str | os.PathLike[str] | None) -> dict[str, Any]:
    """The Job fields of a sequence model: its document, name and SHA-256."""
    from sotseq.sequences.sequence_model import DEFAULT_MODEL, load_model, resolve_model

    document = load_model(resolve_model(model or DEFAULT_MODEL)).to_json()
    digest = hashlib.sha256(json.dumps(document, sort_keys=True).encode()).hexdigest()
    return {
        "model": document,
        "model_name": str(document["metadata"].get("name", "unnamed")),
        "model_sha256": digest,
    }


@dataclass(frozen=True)
class JobOutcome:
    """What a job reports back: ``done`` or ``failed`` (with the one-line error), and the
    compute time [s]. The result itself is in the job's file."""

    input: str
    status: str
    seconds: float
    error: str | None = None


def _one_line(error: BaseException) -> str:
    """An error as the CLI shows it: the message of ours (SotseqError, OSError), the type
    and message of anything else."""
    message = " ".join(str(error).split())
    if isinstance(error, SotseqError | OSError):
        return message or type(error).__name__
    return f"{type(error).__name__}: {message}" if message else type(error).__name__


def run_job(job: Job) -> JobOutcome:
    """Compute ``job`` and write its result (or its error record) atomically; never raises
    for what goes wrong with the input, so one bad file stops no other."""
    start = time.perf_counter()
    try:
        document = compute_document(job)
        seconds = time.perf_counter() - start
        document["batch"] = _record(job, seconds)
        _write_json(job.result, document)
    except Exception as exc:
        seconds = time.perf_counter() - start
        message = _one_line(exc)
        logger.info("%s failed: %s", job.input, message)
        record_failure(job, message, seconds)
        return JobOutcome(job.input, "failed", seconds, message)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(job.error)  # an earlier run's failure, now fixed
    return JobOutcome(job.input, "done", seconds)


def _record(job: Job, seconds: float | None) -> dict[str, Any]:
    from sotseq import __version__

    return {
        "schema": RECORD_SCHEMA,
        **job.key,
        "seconds": seconds,
        "host": socket.gethostname(),
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
        "sotseq": __version__,
    }


def _write_json(path: str, document: Any) -> None:
    with atomic_write(path, "w") as handle:
        json.dump(document, handle)


def record_failure(job: Job, message: str, seconds: float | None = None) -> None:
    """Write ``job``'s error record (and remove a stale result); a record that cannot be
    written is logged, not raised (the run's report still has the error)."""
    document = {"schema": ERROR_SCHEMA, "error": message, "batch": _record(job, seconds)}
    try:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(job.result)  # of an earlier version of the input
        _write_json(job.error, document)
    except OSError as exc:
        logger.warning("cannot write %s: %s", job.error, exc)


def compute_document(job: Job) -> dict[str, Any]:
    """The document of ``job``'s input, as the single command writes it."""
    if job.do == "identify":
        return _identify(job)
    if job.do == "segment":
        return _segment(job)
    if job.do == "actions":
        return _actions(job)
    raise BatchInputError(f"unknown job {job.do!r}; known: {', '.join(DOS)}")


def _identify(job: Job) -> dict[str, Any]:
    from sotseq.identification import identify_stack, stack_to_json
    from sotseq.io.motion_files import read_motion

    return stack_to_json(identify_stack(read_motion(job.input)))


_MODELS: dict[str, Any] = {}  # SHA-256 → SequenceModel, per worker process


def _segment(job: Job) -> dict[str, Any]:
    from sotseq.io.motion_files import read_motion
    from sotseq.sequences.segmentation import segmentation_to_json
    from sotseq.sequences.sequence_model import SequenceModel

    assert job.model is not None and job.model_sha256 is not None  # plan_batch sets them
    if job.model_sha256 not in _MODELS:
        _MODELS[job.model_sha256] = SequenceModel.from_json(job.model, source=job.model_name or "")
    model = _MODELS[job.model_sha256]
    return segmentation_to_json(model.segment(read_motion(job.input)))


def _actions(job: Job) -> dict[str, Any]:
    """``sotseq actions FILE``'s document, with the command's defaults (a BVH retargeted onto
    the human model, or a motion file's kinematics sweep)."""
    from sotseq.human.actions import actions_to_json, read_action_input, recognise_actions

    return actions_to_json(recognise_actions(read_action_input(job.input).trajectories))


@dataclass(frozen=True)
class BatchReport:
    """What a batch run did.

    Attributes:
        done: inputs computed by this run; skipped: inputs an earlier run had done.
        failed: ``(input, one-line error)`` of the inputs that failed in this run.
        seconds: [s] wall time of the computing (from the first job sent to the last back).
        workers: how many jobs ran at the same time.
    """

    do: str
    output: Path
    total: int
    done: int
    skipped: int
    failed: tuple[tuple[str, str], ...]
    seconds: float
    workers: int
    table: Path
    parquet: Path | None = None

    @property
    def files_per_second(self) -> float:
        """Throughput: inputs computed (done or failed) per second of wall time."""
        computed = self.done + len(self.failed)
        return computed / self.seconds if self.seconds > 0 else float("nan")

    def to_json(self) -> dict[str, Any]:
        return {
            "schema": REPORT_SCHEMA,
            "do": self.do,
            "total": self.total,
            "done": self.done,
            "skipped": self.skipped,
            "failed": [{"file": f, "error": e} for f, e in self.failed],
            "seconds": self.seconds,
            "workers": self.workers,
            "files_per_second": _finite(self.files_per_second),
            "table": str(self.table),
            "parquet": None if self.parquet is None else str(self.parquet),
        }


def run_batch(
    plan: BatchPlan,
    engine: Engine | None = None,
    progress: Callable[[int], None] | None = None,
    parquet: bool = False,
) -> BatchReport:
    """Run the jobs of ``plan`` that have no result on ``engine`` (default: here, one after
    another), then write the table (and ``parquet``, which needs pyarrow) and the report.

    ``progress`` is called with the number of jobs finished so far (of ``plan.todo``). A job
    the engine loses for good (a worker killed on it more often than Dask allows) fails like
    a bad input, and its error record is written here.

    Raises:
        BatchInputError: ``parquet`` without pyarrow (checked first).
        OSError: the output directory cannot be made or the table written.
    """
    if parquet:
        check_parquet_support()
    engine = engine or SerialEngine()
    plan.output.mkdir(parents=True, exist_ok=True)
    for job in plan.todo:  # what an interrupted write left of these jobs' documents
        for path in (Path(job.result), Path(job.error)):
            for temporary in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
                with contextlib.suppress(FileNotFoundError):
                    temporary.unlink()
    failures: dict[str, str] = {}
    done = 0
    start = time.perf_counter()
    with contextlib.closing(engine.completed(run_job, plan.todo)) as outcomes:
        for finished, outcome in enumerate(outcomes, start=1):
            job = plan.todo[outcome.index]
            if outcome.error is not None:  # lost by the engine, not failed by the input
                message = _one_line(outcome.error)
                record_failure(job, message)
                failures[job.input] = message
            elif outcome.value is not None and outcome.value.status == "done":
                done += 1
            else:
                failures[job.input] = (outcome.value.error if outcome.value else None) or "failed"
            if progress is not None:
                progress(finished)
    seconds = time.perf_counter() - start
    rows = table_rows(plan.jobs, failures)
    write_table(rows, plan.table)
    parquet_path = None
    if parquet:
        parquet_path = plan.table.with_suffix(".parquet")
        write_parquet(rows, parquet_path)
    report = BatchReport(
        do=plan.do,
        output=plan.output,
        total=len(plan.jobs),
        done=done,
        skipped=len(plan.skipped),
        failed=tuple((j.input, failures[j.input]) for j in plan.jobs if j.input in failures),
        seconds=seconds,
        workers=engine.workers,
        table=plan.table,
        parquet=parquet_path,
    )
    _write_json(str(plan.report), report.to_json())
    return report


def table_rows(jobs: Sequence[Job], failures: dict[str, str] | None = None) -> list[dict[str, Any]]:
    """The table's rows (:data:`TABLE_COLUMNS`), rebuilt from the jobs' documents on disk.

    ``failures``: input → error of this run's failures whose record could not be written.
    """
    failures = failures or {}
    rows: list[dict[str, Any]] = []
    for job in jobs:
        document = _read_document(job.result)
        if job._matches(document):
            rows += _result_rows(job, document)
            continue
        record = _read_document(job.error)
        if job._matches(record):
            seconds = record["batch"].get("seconds")
            rows.append(_row(job, status="failed", error=str(record.get("error")), seconds=seconds))
        elif job.input in failures:
            rows.append(_row(job, status="failed", error=failures[job.input]))
        else:
            rows.append(_row(job, status="missing"))
    return rows


def _row(job: Job, **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(TABLE_COLUMNS)
    row.update(file=job.input, status="done")
    row.update(values)
    return row


def _finite(value: Any) -> float | None:
    if value is None or isinstance(value, bool):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def _window(t_start: Any, t_end: Any) -> dict[str, Any]:
    """window, t_start and t_end [s], to the microsecond."""
    start, end = _finite(t_start), _finite(t_end)
    start = None if start is None else round(start, 6)
    end = None if end is None else round(end, 6)
    text = f"{start:.3f}–{end:.3f}" if start is not None and end is not None else None
    return {"window": text, "t_start": start, "t_end": end}


def _result_rows(job: Job, document: dict[str, Any]) -> list[dict[str, Any]]:
    seconds = document["batch"].get("seconds")
    if job.do == "identify":
        return [
            _row(
                job,
                **_window(document.get("t_start"), document.get("t_end")),
                label=document.get("verdict"),
                **_stack_columns(document),
                seconds=seconds,
            )
        ]
    rows = []
    if job.do == "segment":
        for segment in document.get("segments", []):
            rows.append(
                _row(
                    job,
                    **_window(segment.get("t_start"), segment.get("t_end")),
                    label=segment.get("label"),
                    probability=_finite(segment.get("probability")),
                    **_stack_columns(segment.get("stack", {})),
                    seconds=seconds,
                )
            )
    else:
        for movement in document.get("movements", []):
            fit, path_fit = movement.get("fit", {}), movement.get("path_fit", {})
            parameters = (
                f"{fit.get('model')}; peak speed {_number(movement.get('peak_speed'))} m/s; "
                f"excursion {_vector(movement.get('excursion'))} m; "
                f"min-jerk along path R² {_number(path_fit.get('r2'))}"
            )
            rows.append(
                _row(
                    job,
                    **_window(movement.get("t_start"), movement.get("t_end")),
                    label=movement.get("label"),
                    tasks=movement.get("effector"),
                    parameters=parameters,
                    confidence=_finite(fit.get("r2")),
                    seconds=seconds,
                )
            )
        for span in document.get("locomotion", []):
            rows.append(_row(job, **_window(*span), label="walking", seconds=seconds))
        rows.sort(key=lambda row: (row["t_start"] is None, row["t_start"] or 0.0))
    return rows or [_row(job, seconds=seconds)]


def _stack_columns(stack: dict[str, Any]) -> dict[str, Any]:
    """tasks, parameters and confidence of a stack document."""
    tasks = stack.get("tasks", [])
    return {
        "tasks": ", ".join(str(t.get("name")) for t in tasks),
        "parameters": "; ".join(_task_parameters(t) for t in tasks),
        "confidence": _finite(stack.get("confidence")),
    }


def _task_parameters(task: dict[str, Any]) -> str:
    """``name: target=(…) gain=…`` (and the model's named parameters)."""
    parts = [f"target={_vector(task.get('target'))}", f"gain={_number(task.get('gain'))}"]
    parts += [f"{k}={_number(v)}" for k, v in (task.get("parameters") or {}).items()]
    return f"{task.get('name')}: " + " ".join(parts)


def _number(value: Any) -> str:
    number = _finite(value)
    return "?" if number is None else f"{number:.4g}"


def _vector(values: Any) -> str:
    if not isinstance(values, list):
        return "?"
    if len(values) > LONG_VECTOR:
        return f"({len(values)} values)"
    return "(" + ", ".join(_number(v) for v in values) + ")"


def write_table(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    """The rows as CSV (:data:`TABLE_COLUMNS`, empty cells for missing values), atomically."""
    with atomic_write(path, "w") as handle:
        writer = csv.DictWriter(handle, fieldnames=TABLE_COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def check_parquet_support() -> None:
    """Raise :class:`BatchInputError` unless pyarrow is installed (a Parquet table needs it)."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise BatchInputError(
            "a Parquet table needs pyarrow (pip install pyarrow); the CSV table needs nothing"
        ) from None


def write_parquet(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    """The rows as Parquet (needs pyarrow), atomically."""
    check_parquet_support()
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = {name: [row[name] for row in rows] for name in TABLE_COLUMNS}
    with atomic_write(path, "wb") as handle:
        pq.write_table(pa.table(columns), handle)
