"""Sequence models over stack instances: an HMM (hmmlearn) learned from demonstrations.

Each segment of a motion (:mod:`sotseq.sequences.segmentation`) is an observation: its feature
vector (where the effectors are sent, in the body frame). States are stack instances (guard, jab…);
emissions are full-covariance Gaussians (the coordinates of a target are correlated — a
punch that reaches further also turns the torso — and diagonal emissions make EM merge the
right-hand instances); the transition matrix and start probabilities are what the
paper's §V-B asks to learn. Training is

- supervised, from labelled demonstrations: each detected segment takes the label of the truth
  segment it overlaps most; means, covariances, transitions and start probabilities are counted
  (rows without data become uniform; no pseudo-counts bias the learned probabilities);
- unsupervised, by EM (``GaussianHMM.fit``) with several seeded restarts, the best likelihood
  kept; states are named ``s0…``. Known hmmlearn traps are handled: EM starts from a dense
  transition matrix (zeros would stay zero forever), a variance floor keeps states from
  collapsing onto one segment, and states no segment visits are reported.

Decoding is Viterbi offline (with forward–backward posteriors per segment) and forward
filtering online (:meth:`SequenceModel.filter`). Models are JSON (``sotseq/sequence-model/v1``),
written atomically and validated on load; never pickles.
"""

from __future__ import annotations

import functools
import itertools
import json
import logging
import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.special import logsumexp

from sotseq.data import DATA_DIR
from sotseq.engine import Engine, SerialEngine
from sotseq.errors import MotionError, SotseqError
from sotseq.identification import IdentificationContext
from sotseq.io.atomic import atomic_write
from sotseq.io.files import read_json
from sotseq.motion import Motion
from sotseq.sequences.segmentation import (
    DEFAULT_EFFECTORS,
    Segmentation,
    SegmentationSettings,
    segment_motion,
)

logger = logging.getLogger(__name__)

SEQUENCE_MODEL_SCHEMA = "sotseq/sequence-model/v1"
VARIANCE_FLOOR = 1e-5  # [m²] added to every covariance's diagonal: no state narrower than 3 mm


class ModelFileError(SotseqError):
    """A sequence model file is missing, corrupt, of another version, or inconsistent."""


class UnknownModelError(ModelFileError):
    """A valid model name that no folder of the search path holds."""


class ModelMismatchError(SotseqError):
    """A model was used on a motion it was not trained for (another robot, other effectors)."""


class TrainingInputError(SotseqError):
    """Demonstrations, labels or settings that a training could not finish with."""


@dataclass(frozen=True)
class SequenceModel:
    """A trained HMM over stack instances.

    Attributes:
        robot: the robot it was trained for.
        effectors: the candidates whose targets make the features.
        labels: state names, ``(N,)``.
        startprob: ``(N,)``; transmat: ``(N, N)`` row-stochastic.
        means: ``(N, d)`` [m]; covariances: ``(N, d, d)`` [m²] Gaussian emissions.
        supervised: whether states come from labels.
        segmentation: the segmentation settings it was trained with (min_duration, window).
        metadata: free-form provenance (demonstrations, seeds, command).
    """

    robot: str
    effectors: tuple[str, ...]
    labels: tuple[str, ...]
    startprob: np.ndarray
    transmat: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    supervised: bool
    segmentation: dict[str, float] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def n_states(self) -> int:
        return len(self.labels)

    def _hmm(self) -> GaussianHMM:
        hmm = GaussianHMM(
            n_components=self.n_states, covariance_type="full", init_params="", params=""
        )
        hmm.startprob_ = self.startprob
        hmm.transmat_ = self.transmat
        hmm.means_ = self.means
        hmm.covars_ = self.covariances
        return hmm

    def check(self, segmentation: Segmentation) -> None:
        """Raise :class:`ModelMismatchError` unless the segmentation is this model's kind."""
        if segmentation.robot != self.robot:
            raise ModelMismatchError(
                f"model trained for robot {self.robot!r}, motion is of {segmentation.robot!r}"
            )
        if segmentation.effectors != self.effectors:
            raise ModelMismatchError(
                f"model uses effectors {list(self.effectors)}, segmentation "
                f"{list(segmentation.effectors)}"
            )

    def check_effectors(self, library: Any) -> None:
        """Raise UnknownTaskError unless every effector is a candidate of ``library``."""
        library.check(list(self.effectors))

    def log_emissions(self, features: np.ndarray) -> np.ndarray:
        """log N(x | μ_s, Σ_s): ``(n, N)`` for features ``(n, d)``."""
        chol = np.linalg.cholesky(self.covariances)  # (N, d, d)
        diff = features[:, None, :] - self.means[None]  # (n, N, d)
        solved = np.linalg.solve(chol[None], diff[..., None])[..., 0]
        log_det = 2 * np.sum(np.log(np.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)
        d = self.means.shape[1]
        return -0.5 * (np.sum(solved * solved, axis=-1) + log_det + d * np.log(2 * np.pi))

    def decode(self, segmentation: Segmentation) -> Segmentation:
        """Viterbi labels and posterior probabilities for every segment (offline)."""
        self.check(segmentation)
        if not segmentation.segments:
            return replace(segmentation, model=self.name, labels=self.labels)
        features = np.array([s.features for s in segmentation.segments])
        hmm = self._hmm()
        _, states = hmm.decode(features, algorithm="viterbi")
        posteriors = hmm.predict_proba(features)
        segments = tuple(
            replace(s, label=self.labels[k], probability=float(posteriors[i, k]))
            for i, (s, k) in enumerate(zip(segmentation.segments, states, strict=True))
        )
        return replace(
            segmentation,
            segments=segments,
            model=self.name,
            transitions=self.transmat,
            labels=self.labels,
        )

    def segment(self, motion: Motion, context: IdentificationContext | None = None) -> Segmentation:
        """Segment ``motion`` on this model's effectors and decode it (Viterbi, offline).

        ``context``: the motion's prepared identification, if the caller has it.

        Raises:
            ModelMismatchError: the motion is of another robot.
        """
        if motion.robot != self.robot:
            raise ModelMismatchError(
                f"model {self.name!r} was trained for robot {self.robot!r}, the motion is of "
                f"{motion.robot!r}"
            )
        return self.decode(segment_motion(motion, effectors=self.effectors, context=context))

    def filter(self, features: np.ndarray) -> np.ndarray:
        """Forward-filtered posteriors ``(n, N)``: row i uses segments 0…i only (online)."""
        log_b = self.log_emissions(np.atleast_2d(features))
        log_a = np.log(np.where(self.transmat > 0, self.transmat, 1e-300))
        alpha = np.log(np.where(self.startprob > 0, self.startprob, 1e-300)) + log_b[0]
        out = [alpha - logsumexp(alpha)]
        for row in log_b[1:]:
            alpha = logsumexp(out[-1][:, None] + log_a, axis=0) + row
            out.append(alpha - logsumexp(alpha))
        return np.exp(np.array(out))

    @property
    def name(self) -> str:
        return str(self.metadata.get("name", "unnamed"))

    def to_json(self) -> dict[str, Any]:
        return {
            "schema": SEQUENCE_MODEL_SCHEMA,
            "robot": self.robot,
            "effectors": list(self.effectors),
            "labels": list(self.labels),
            "startprob": self.startprob.tolist(),
            "transmat": self.transmat.tolist(),
            "means": self.means.tolist(),
            "covariances": self.covariances.tolist(),
            "supervised": self.supervised,
            "segmentation": self.segmentation,
            "metadata": self.metadata,
        }

    @classmethod
    def from_json(cls, document: Any, source: str = "") -> SequenceModel:
        where = f" ({source})" if source else ""
        if not isinstance(document, dict):
            raise ModelFileError(f"a sequence model must be a JSON object{where}")
        schema = document.get("schema")
        if schema != SEQUENCE_MODEL_SCHEMA:
            raise ModelFileError(
                f"unsupported sequence model schema {schema!r}{where}; "
                f"expected {SEQUENCE_MODEL_SCHEMA!r}"
            )
        try:
            return cls(
                robot=str(document["robot"]),
                effectors=tuple(str(e) for e in document["effectors"]),
                labels=tuple(str(x) for x in document["labels"]),
                startprob=np.asarray(document["startprob"], dtype=float),
                transmat=np.asarray(document["transmat"], dtype=float),
                means=np.asarray(document["means"], dtype=float),
                covariances=np.asarray(document["covariances"], dtype=float),
                supervised=bool(document["supervised"]),
                segmentation=dict(document.get("segmentation", {})),
                metadata=dict(document.get("metadata", {})),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"malformed sequence model{where}: {exc!r}") from exc

    def save(self, path: str | os.PathLike[str], overwrite: bool = True) -> Path:
        """Write the model as JSON, atomically (a reader never sees half a file).

        ``overwrite=False``: an existing file is kept and :class:`ModelFileError` raised — also
        when another writer creates it meanwhile (no second training silently wins).
        """
        path = Path(path)
        try:
            with atomic_write(path, "w", exclusive=not overwrite) as handle:
                json.dump(self.to_json(), handle, indent=1)
        except FileExistsError:
            raise ModelFileError(f"model file {path.name} exists; delete it first") from None
        return path


def _validate(model: SequenceModel) -> None:
    n = len(model.labels)
    if n == 0:
        raise ModelFileError("a sequence model needs at least one state")
    if len(set(model.labels)) != n:
        raise ModelFileError(f"state labels must be distinct: {list(model.labels)}")
    d = 3 * len(model.effectors)
    shapes = {
        "startprob": (model.startprob, (n,)),
        "transmat": (model.transmat, (n, n)),
        "means": (model.means, (n, d)),
        "covariances": (model.covariances, (n, d, d)),
    }
    for name, (array, shape) in shapes.items():
        if array.shape != shape:
            raise ModelFileError(f"{name} has shape {array.shape}, expected {shape}")
        if not np.all(np.isfinite(array)):
            raise ModelFileError(f"{name} contains NaN or infinite values")
    if np.any(model.startprob < 0) or abs(model.startprob.sum() - 1) > 1e-6:
        raise ModelFileError("startprob must be non-negative and sum to 1")
    if np.any(model.transmat < 0) or np.any(np.abs(model.transmat.sum(axis=1) - 1) > 1e-6):
        raise ModelFileError("every transmat row must be non-negative and sum to 1")
    symmetric = np.allclose(model.covariances, np.swapaxes(model.covariances, -1, -2))
    if not symmetric or np.any(np.linalg.eigvalsh(model.covariances) <= 0):
        raise ModelFileError("covariances must be symmetric positive definite")


def load_model(path: str | os.PathLike[str], source: str | None = None) -> SequenceModel:
    """Read and validate a sequence model file; :class:`ModelFileError` says what is wrong.

    ``source``: how errors name the file (default: its path). A service passes the model's
    name, so that no message shows where its files are.
    """
    try:
        document = read_json(path, "model file", ModelFileError)
    except ModelFileError as exc:
        if source is None:
            raise
        raise ModelFileError(str(exc).replace(str(path), source)) from None
    return SequenceModel.from_json(document, source=str(path) if source is None else source)


def truth_labels(segmentation: Segmentation, truth: dict[str, Any]) -> list[str]:
    """For each detected segment, the label of the truth segment it overlaps most."""
    spans = [(s["t_start"], s["t_end"], s["label"]) for s in truth["segments"]]
    labels = []
    for segment in segmentation.segments:
        overlaps = [
            max(0.0, min(segment.t_end, end) - max(segment.t_start, start))
            for start, end, _ in spans
        ]
        labels.append(spans[int(np.argmax(overlaps))][2])
    return labels


def _normalise_rows(counts: np.ndarray) -> np.ndarray:
    totals = counts.sum(axis=-1, keepdims=True)
    uniform = np.full_like(counts, 1.0 / counts.shape[-1])
    return np.where(totals > 0, counts / np.where(totals > 0, totals, 1.0), uniform)


def train_supervised(
    segmentations: Sequence[Segmentation],
    labels: Sequence[Sequence[str]],
    state_labels: Sequence[str] | None = None,
    metadata: dict[str, Any] | None = None,
) -> SequenceModel:
    """An HMM counted from labelled segments (one label sequence per segmentation)."""
    first = _consistent(segmentations)
    names = list(state_labels) if state_labels else sorted({x for seq in labels for x in seq})
    index = {name: i for i, name in enumerate(names)}
    n = len(names)
    start, counts = np.zeros(n), np.zeros((n, n))
    buckets: list[list[np.ndarray]] = [[] for _ in range(n)]
    for segmentation, sequence in zip(segmentations, labels, strict=True):
        if len(sequence) != len(segmentation.segments):
            raise SotseqError("one label per segment is needed to train a supervised model")
        states = [index[x] for x in sequence]
        if states:
            start[states[0]] += 1
        for a, b in itertools.pairwise(states):
            counts[a, b] += 1
        for segment, state in zip(segmentation.segments, states, strict=True):
            buckets[state].append(segment.features)
    d = 3 * len(first.effectors)
    means, covariances = np.zeros((n, d)), np.tile(np.eye(d), (n, 1, 1))
    for state, bucket in enumerate(buckets):
        if bucket:
            data = np.array(bucket)
            means[state] = data.mean(axis=0)
            spread = np.cov(data.T, bias=True) if len(data) > 1 else np.zeros((d, d))
            covariances[state] = np.atleast_2d(spread) + VARIANCE_FLOOR * np.eye(d)
        else:
            logger.warning("state %s has no segment", names[state])
    return SequenceModel(
        robot=first.robot,
        effectors=first.effectors,
        labels=tuple(names),
        startprob=_normalise_rows(start),
        transmat=_normalise_rows(counts),
        means=means,
        covariances=covariances,
        supervised=True,
        metadata=dict(metadata or {}),
    )


def train_unsupervised(
    segmentations: Sequence[Segmentation],
    n_states: int,
    seed: int = 0,
    restarts: int = 5,
    metadata: dict[str, Any] | None = None,
) -> SequenceModel:
    """An HMM learned by EM from unlabelled segments (best of ``restarts`` seeded runs)."""
    first = _consistent(segmentations)
    features = [np.array([s.features for s in g.segments]) for g in segmentations]
    features = [f for f in features if len(f)]
    data = np.vstack(features)
    if n_states < 1 or len(data) < n_states:
        raise SotseqError(f"{len(data)} segments cannot train {n_states} states")
    lengths = [len(f) for f in features]
    best: GaussianHMM | None = None
    best_score = -np.inf
    for restart in range(restarts):
        hmm = GaussianHMM(
            n_components=n_states,
            covariance_type="full",
            n_iter=200,
            tol=1e-4,
            min_covar=VARIANCE_FLOOR,
            random_state=seed + restart,
            init_params="mc",
        )
        hmm.startprob_ = np.full(n_states, 1.0 / n_states)
        hmm.transmat_ = np.full((n_states, n_states), 1.0 / n_states)  # dense: EM keeps zeros
        hmm.fit(data, lengths)
        score = hmm.score(data, lengths)
        if score > best_score:
            best, best_score = hmm, score
    assert best is not None
    visited = set(best.predict(data, lengths).tolist())
    if len(visited) < n_states:
        logger.warning("%d of %d states explain no segment", n_states - len(visited), n_states)
    return SequenceModel(
        robot=first.robot,
        effectors=first.effectors,
        labels=tuple(f"s{i}" for i in range(n_states)),
        startprob=_normalise_rows(np.maximum(best.startprob_, 0.0)),
        transmat=_normalise_rows(np.maximum(best.transmat_, 0.0)),
        means=np.array(best.means_),
        covariances=np.array(best.covars_) + VARIANCE_FLOOR * np.eye(best.means_.shape[1]),
        supervised=False,
        metadata={**(metadata or {}), "log_likelihood": float(best_score)},
    )


def _consistent(segmentations: Sequence[Segmentation]) -> Segmentation:
    if not segmentations:
        raise SotseqError("training needs at least one demonstration")
    first = segmentations[0]
    for other in segmentations[1:]:
        if other.robot != first.robot or other.effectors != first.effectors:
            raise ModelMismatchError("demonstrations mix robots or effectors")
    return first


MODELS_DIR = DATA_DIR / "models"
DEFAULT_MODEL = "boxing-talos"


def model_search_path() -> list[Path]:
    """Where model names are looked up: $SOTSEQ_MODELS (folders), $SOTSEQ_MODEL_DIR (where the
    service keeps the models it trains), ./models, the models shipped inside."""
    folders = [Path(p) for p in os.environ.get("SOTSEQ_MODELS", "").split(os.pathsep) if p]
    service = os.environ.get("SOTSEQ_MODEL_DIR")
    return [*folders, *([Path(service)] if service else []), Path("models"), MODELS_DIR]


MODEL_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
"""Names the model store holds: file stems of 1–64 letters, digits, '.', '_', '-', starting with
a letter or a digit (never hidden, never a path), and not ending in ``.json``."""


def valid_model_name(name: object) -> bool:
    """Whether ``name`` follows :data:`MODEL_NAME_PATTERN` (and does not end in ``.json``)."""
    return (
        isinstance(name, str)
        and re.fullmatch(MODEL_NAME_PATTERN, name) is not None
        and not name.lower().endswith(".json")
    )


def check_model_name(name: object) -> str:
    """``name``, if the store can hold it (:func:`valid_model_name`); else ModelFileError."""
    if not valid_model_name(name):
        shown = repr(name)[:80]
        raise ModelFileError(
            f"invalid model name {shown}: a model name is 1 to 64 letters, digits, '.', '_' or "
            "'-', starts with a letter or a digit and does not end in '.json'"
        )
    assert isinstance(name, str)
    return name


def model_path(name: str, folder: Path) -> Path:
    """The file of the model ``name`` in ``folder`` (it need not exist); checks the name."""
    return folder / f"{check_model_name(name)}.json"


def find_model(name: str, folders: Sequence[Path] | None = None) -> Path:
    """The file of the model called ``name`` in ``folders`` (default :func:`model_search_path`).

    Only names are accepted, never paths: what the service passes on from its users.

    Raises:
        ModelFileError: the name is invalid.
        UnknownModelError: no folder holds it (the error lists the known ones).
    """
    folders = model_search_path() if folders is None else list(folders)
    check_model_name(name)
    for folder in folders:
        candidate = model_path(name, folder)
        if candidate.is_file():
            return candidate
    known = ", ".join(known_models(folders)) or "none"
    raise UnknownModelError(f"unknown model {name!r}; known: {known}")


def known_models(folders: Sequence[Path] | None = None) -> list[str]:
    """Names of the model files in ``folders`` (default :func:`model_search_path`).

    Only files whose stem is a valid name (:func:`valid_model_name`): not the temporaries of
    writes in progress or interrupted, nor hidden files.
    """
    folders = model_search_path() if folders is None else list(folders)
    return sorted(
        {
            p.stem
            for f in folders
            if f.is_dir()
            for p in f.glob("*.json")
            if valid_model_name(p.stem) and p.is_file()
        }
    )


def delete_model(name: str, folder: Path) -> None:
    """Delete the model ``name`` from ``folder``, whatever its content (corrupt or not).

    Raises:
        ModelFileError: the name is invalid.
        UnknownModelError: ``folder`` holds no such model.
    """
    try:
        model_path(name, folder).unlink()
    except FileNotFoundError:
        raise UnknownModelError(f"unknown model {name!r}") from None


def resolve_model(name_or_path: str | os.PathLike[str]) -> Path:
    """The file of a model given by path (``*.json``) or by name on :func:`model_search_path`."""
    text = str(name_or_path)
    if text.endswith(".json") or os.sep in text:
        return Path(text)
    return find_model(text)


MAX_DEMONSTRATIONS = 256
MAX_EFFECTORS = 8
MAX_STATES = 64  # states of an unlabelled model; distinct labels of a labelled one
MAX_TRUTH_SEGMENTS = 10_000  # per demonstration
MAX_LABEL_LENGTH = 64
POINT_KINDS = ("frame_position", "frame_pose", "com")
"""Candidate kinds an effector may be: its feature starts with a point in space [m]."""


def _is_time(value: object) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and abs(value) < 1e9
    )


def _check_truth(i: int, motion: Motion) -> set[str]:
    """The labels of demonstration ``i``'s truth; TrainingInputError if it cannot label it."""
    truth = motion.truth
    segments = truth.get("segments") if isinstance(truth, dict) else None
    if not isinstance(segments, list) or not segments:
        raise TrainingInputError(f"demonstration {i} has no labelled segments (truth)")
    if len(segments) > MAX_TRUTH_SEGMENTS:
        raise TrainingInputError(
            f"demonstration {i} has {len(segments)} truth segments; at most "
            f"{MAX_TRUTH_SEGMENTS} are accepted"
        )
    labels = set()
    for j, segment in enumerate(segments):
        where = f"demonstration {i}, truth segment {j}"
        if not isinstance(segment, dict):
            raise TrainingInputError(f"{where} is not an object")
        for key in ("t_start", "t_end"):
            if key not in segment:
                raise TrainingInputError(f"{where} has no {key!r} [s]")
            if not _is_time(segment[key]):
                raise TrainingInputError(f"{where}: {key!r} must be a finite time [s]")
        start, end = segment["t_start"], segment["t_end"]
        if end < start:
            raise TrainingInputError(f"{where} ends ({end} s) before it starts ({start} s)")
        if start > motion.duration or end < 0:
            raise TrainingInputError(
                f"{where} ({start} s to {end} s) lies outside the motion (0 to "
                f"{motion.duration:.6g} s)"
            )
        label = segment.get("label")
        if not isinstance(label, str) or not 1 <= len(label) <= MAX_LABEL_LENGTH:
            raise TrainingInputError(
                f"{where}: 'label' must be a text of 1 to {MAX_LABEL_LENGTH} characters"
            )
        tasks = segment.get("tasks", [])
        if not isinstance(tasks, list) or not all(
            isinstance(t, dict) and isinstance(t.get("name"), str) for t in tasks
        ):
            raise TrainingInputError(f"{where}: 'tasks' must be a list of tasks with a 'name'")
        labels.add(label)
    return labels


def _check_effectors(effectors: object, robot: str) -> None:
    if isinstance(effectors, str) or not isinstance(effectors, Sequence):
        raise TrainingInputError("effectors must be a list of candidate names")
    if not 1 <= len(effectors) <= MAX_EFFECTORS:
        raise TrainingInputError(
            f"training needs 1 to {MAX_EFFECTORS} effectors (their targets are the features); "
            f"got {len(effectors)}"
        )
    if not all(isinstance(e, str) for e in effectors):
        raise TrainingInputError("effectors must be candidate names (texts)")
    if len(set(effectors)) != len(effectors):
        raise TrainingInputError(f"effectors must be distinct: {list(effectors)}")
    from sotseq.robots.candidates import load_candidates
    from sotseq.robots.model import load_robot

    library = load_candidates(load_robot(robot))
    library.check(list(effectors))
    for name in effectors:
        task = library[name]
        if task.kind not in POINT_KINDS or task.target_dim < 3:
            raise TrainingInputError(
                f"effector {name!r} is a {task.kind} task of dimension {task.target_dim}; "
                f"effectors are points in space (candidates of kind {', '.join(POINT_KINDS)})"
            )


def check_training_inputs(
    motions: Sequence[Motion],
    name: str,
    labelled: bool,
    states: int | None = None,
    effectors: Sequence[str] = DEFAULT_EFFECTORS,
) -> None:
    """Raise unless :func:`train_model` can finish on these inputs (before any heavy work).

    Checks the name (:func:`check_model_name`); 1 to :data:`MAX_DEMONSTRATIONS` demonstrations,
    all of one robot, each long enough for one segment; 1 to :data:`MAX_EFFECTORS` distinct
    effectors that the robot's candidate library holds, each a point (:data:`POINT_KINDS`);
    labelled: every demonstration's truth segments (``t_start``, ``t_end`` finite times [s]
    within the motion, ``label`` a text, ``tasks`` a list), at most :data:`MAX_STATES` distinct
    labels; unlabelled: 1 to :data:`MAX_STATES` states. What remains is what only the training
    can tell (enough segments for the states).

    Raises:
        ModelFileError: the name is invalid.
        TrainingInputError, UnknownTaskError: the first problem found, saying where.
    """
    check_model_name(name)
    if not isinstance(motions, Sequence) or not motions:
        raise TrainingInputError("training needs at least one demonstration")
    if len(motions) > MAX_DEMONSTRATIONS:
        raise TrainingInputError(
            f"{len(motions)} demonstrations; at most {MAX_DEMONSTRATIONS} are accepted"
        )
    robot = motions[0].robot
    for i, motion in enumerate(motions):
        if motion.robot != robot:
            raise TrainingInputError(
                f"demonstrations mix robots: 0 is of {robot!r}, {i} of {motion.robot!r}"
            )
    _check_effectors(effectors, robot)
    if labelled:
        labels = set().union(*(_check_truth(i, m) for i, m in enumerate(motions)))
        if len(labels) > MAX_STATES:
            raise TrainingInputError(
                f"the truth has {len(labels)} distinct labels; a model has at most "
                f"{MAX_STATES} states"
            )
    elif isinstance(states, bool) or not isinstance(states, int):
        raise TrainingInputError("unlabelled training needs 'states', a number of states")
    elif not 1 <= states <= MAX_STATES:
        raise TrainingInputError(
            f"unlabelled training needs 1 to {MAX_STATES} states, not {states}"
        )

    min_duration = SegmentationSettings().min_duration
    for i, motion in enumerate(motions):
        minimum = round(min_duration / motion.dt) + 1
        if motion.n_frames < minimum:
            raise MotionError(
                f"demonstration {i} has {motion.n_frames} frames ({motion.duration:.3g} s); "
                f"segmentation needs at least one segment of {min_duration} s ({minimum} frames)"
            )


def segment_demonstration(motion: Motion, effectors: Sequence[str]) -> Segmentation:
    """:func:`segment_motion` for a training: without the velocity estimate and kinematics
    sweep the stacks refer to (tens of MB per motion, which a training does not read and a
    Dask worker would send back)."""
    segmentation = segment_motion(motion, effectors=effectors)
    light = tuple(
        replace(s, stack=replace(s.stack, velocity=None, sweep=None)) for s in segmentation.segments
    )
    return replace(segmentation, segments=light)


def train_model(
    motions: Sequence[Motion],
    name: str,
    labelled: bool,
    states: int | None = None,
    effectors: Sequence[str] = DEFAULT_EFFECTORS,
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
    engine: Engine | None = None,
) -> SequenceModel:
    """Segment demonstrations and train a sequence model on them (what ``sotseq train`` does).

    Args:
        motions: the demonstrations, all of one robot.
        name: the model's name (a file stem, :func:`valid_model_name`).
        labelled: supervised training from each motion's truth segments; otherwise EM with
            ``states`` states.
        effectors: candidate names whose targets make the segment features.
        progress: called with the number of motions segmented so far.
        engine: where the demonstrations are segmented (default: here, one after another;
            :mod:`sotseq.engine`); the model is the same.

    Raises:
        SotseqError: what :func:`check_training_inputs` finds (checked first), or fewer
            segments than states.
    """
    from sotseq import __version__

    check_training_inputs(motions, name, labelled, states, effectors)
    segment = functools.partial(segment_demonstration, effectors=tuple(effectors))
    segmentations = (engine or SerialEngine()).map(segment, list(motions), progress=progress)
    labels = []
    if labelled:
        for motion, segmentation in zip(motions, segmentations, strict=True):
            assert motion.truth is not None  # checked
            labels.append(truth_labels(segmentation, motion.truth))
    metadata = {
        "name": name,
        "demonstrations": len(motions),
        "segments": sum(len(g.segments) for g in segmentations),
        "trained_with": "sotseq " + __version__,
    }
    if labelled:
        model = train_supervised(segmentations, labels, metadata=metadata)
    else:
        assert states is not None
        model = train_unsupervised(segmentations, states, seed=seed, metadata=metadata)
    return replace(model, segmentation={"min_duration": SegmentationSettings().min_duration})
