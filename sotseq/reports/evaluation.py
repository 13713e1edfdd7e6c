"""Evaluation on seeded scenario sets: the figures of DESIGN §5 for task identification.

Per motion, the recognised set is compared with the truth's non-held tasks: exact-set accuracy,
precision/recall/F1 (micro-averaged over the set), target errors (position-like tasks [m],
gaze direction [rad], orientations [rad]), relative gain errors and the replay's feature RMS.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sotseq.engine import Engine, SerialEngine
from sotseq.errors import SotseqError
from sotseq.identification import IdentificationSettings, Stack, identify_stack
from sotseq.identification.family import STRICT_FAMILY, WEIGHTED_FAMILY
from sotseq.identification.replay import REPLAYABLE, replay_stack
from sotseq.identification.stack import RecognisedTask
from sotseq.simulation.scenarios import generate

logger = logging.getLogger(__name__)

POSITION_KINDS = ("frame_position", "com", "relative_position")
# the task model a recogniser should report for a generator's task (truth "model")
EXPECTED_MODEL = {"second-order": "second-order", "minimum-jerk": "minimum-jerk"}
WEIGHTED_TRUTH = ("weighted", WEIGHTED_FAMILY)  # the truth's model of a weighted IK's tasks


@dataclass(frozen=True)
class MotionResult:
    """The comparison of one recognised stack with its truth."""

    seed: int
    truth: tuple[str, ...]
    recognised: tuple[str, ...]
    position_errors: tuple[float, ...]  # [m]
    angle_errors: tuple[float, ...]  # [rad] gaze direction and orientations
    gain_errors: tuple[float, ...]  # relative (λ; for PD stacks kp and kd)
    models_correct: tuple[bool, ...]  # per recognised true task: the generating model chosen
    replay_feature_rms: float  # [feature units] worst task
    replay_joint_rms: float  # [rad]
    confidence: float
    identify_seconds: float
    explained: bool = True  # the stack's verdict (Stack.explained)
    unidentifiable: tuple[str, ...] = ()  # "task.parameter" the stack reports unidentifiable
    # relative, of a weighted QP's tasks whose weight the stack reports (truth's over its
    # posture regulariser's)
    weight_errors: tuple[float, ...] = ()
    family: str = STRICT_FAMILY

    @property
    def exact(self) -> bool:
        return set(self.truth) == set(self.recognised)


@dataclass(frozen=True)
class EvaluationReport:
    """Aggregated figures over a scenario set."""

    scenario: str
    noise: float
    results: tuple[MotionResult, ...] = field(repr=False)

    def _all(self, name: str) -> np.ndarray:
        return np.array([x for r in self.results for x in getattr(r, name)], dtype=float)

    @property
    def exact_accuracy(self) -> float:
        return float(np.mean([r.exact for r in self.results]))

    @property
    def precision_recall_f1(self) -> tuple[float, float, float]:
        true_positive = sum(len(set(r.truth) & set(r.recognised)) for r in self.results)
        recognised = sum(len(r.recognised) for r in self.results)
        relevant = sum(len(r.truth) for r in self.results)
        precision = true_positive / recognised if recognised else 1.0
        recall = true_positive / relevant if relevant else 1.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        return precision, recall, f1

    @property
    def median_position_error(self) -> float:
        values = self._all("position_errors")
        return float(np.median(values)) if values.size else float("nan")

    @property
    def median_angle_error(self) -> float:
        values = self._all("angle_errors")
        return float(np.median(values)) if values.size else float("nan")

    @property
    def median_gain_error(self) -> float:
        values = self._all("gain_errors")
        return float(np.median(values)) if values.size else float("nan")

    @property
    def median_weight_error(self) -> float:
        values = self._all("weight_errors")
        return float(np.median(values)) if values.size else float("nan")

    @property
    def model_choice_accuracy(self) -> float:
        values = self._all("models_correct")
        return float(np.mean(values)) if values.size else float("nan")

    @property
    def median_replay_feature_rms(self) -> float:
        return float(np.median([r.replay_feature_rms for r in self.results]))

    @property
    def median_replay_joint_rms(self) -> float:
        return float(np.median([r.replay_joint_rms for r in self.results]))

    def summary(self) -> dict[str, float]:
        precision, recall, f1 = self.precision_recall_f1
        return {
            "motions": len(self.results),
            "exact_set_accuracy": self.exact_accuracy,
            "precision": precision,
            "recall": recall,
            "f1": f1,
            "median_target_error_m": self.median_position_error,
            "median_angle_error_rad": self.median_angle_error,
            "median_relative_gain_error": self.median_gain_error,
            "max_relative_gain_error": float(np.max(self._all("gain_errors")))
            if self._all("gain_errors").size
            else float("nan"),
            "model_choice_accuracy": self.model_choice_accuracy,
            "weighted_qp_share": float(
                np.mean([r.family == WEIGHTED_FAMILY for r in self.results])
            ),
            "median_relative_weight_error": self.median_weight_error,
            "weights_reported": int(self._all("weight_errors").size),
            "median_replay_feature_rms": self.median_replay_feature_rms,
            "median_replay_joint_rms_rad": self.median_replay_joint_rms,
            "mean_identify_seconds": float(np.mean([r.identify_seconds for r in self.results])),
            "not_explained_share": float(np.mean([not r.explained for r in self.results])),
            "unidentifiable_parameters": sum(len(r.unidentifiable) for r in self.results),
        }


def compare(
    stack: Stack,
    truth: dict,
    seed: int,
    replay_feature_rms: float,
    replay_joint_rms: float,
    seconds: float,
) -> MotionResult:
    """Compare a recognised stack with the truth of a single-segment scenario."""
    tasks = {t["name"]: t for t in truth["segments"][0]["tasks"] if not t["held"]}
    positions, angles, gains, models, weights = [], [], [], [], []
    for recognised in stack.tasks:
        if recognised.name not in tasks:
            continue
        expected = tasks[recognised.name]
        target = np.array(expected["target"] or [], dtype=float)
        if expected["kind"] == "posture":
            pass  # a regulariser's reference shows only in the joint directions left free
        elif recognised.kind == "gaze" and recognised.target_direction is not None:
            origin = (
                stack.sweep.extras[recognised.name]["origin"][-1] if stack.sweep else np.zeros(3)
            )
            direction = (target - origin) / np.linalg.norm(target - origin)
            cosine = float(np.clip(direction @ recognised.target_direction, -1.0, 1.0))
            angles.append(float(np.arccos(cosine)))
        elif recognised.kind in POSITION_KINDS:
            positions.append(float(np.linalg.norm(recognised.target - target)))
        else:
            angles.append(float(np.linalg.norm(recognised.target - target)))
        model = EXPECTED_MODEL.get(expected.get("model", "exponential"), "exponential")
        if expected["kind"] == "posture":
            model = "posture-regulariser"
        if recognised.model == WEIGHTED_FAMILY and expected.get("model") in WEIGHTED_TRUTH:
            model = WEIGHTED_FAMILY  # the weighted QP recognised as one, the regulariser too
        models.append(recognised.model == model)
        if model == "second-order" and recognised.model == model:
            for key in ("kp", "kd"):
                gains.append(abs(recognised.parameters[key] / expected[key] - 1.0))
        elif expected.get("model") == "regulariser" and "kd" in recognised.parameters:
            # a second-order stack's damping (k_p = 0): its k_d is the gain to recover
            gains.append(abs(recognised.parameters["kd"] / expected["kd"] - 1.0))
        elif recognised.model == model and expected["gain"] > 0:
            gains.append(abs(recognised.gain / expected["gain"] - 1.0))
        weight = _weight_error(recognised, expected, tasks)
        if weight is not None:
            weights.append(weight)
    return MotionResult(
        seed=seed,
        truth=tuple(sorted(tasks)),
        recognised=tuple(stack.names),
        position_errors=tuple(positions),
        angle_errors=tuple(angles),
        gain_errors=tuple(gains),
        models_correct=tuple(models),
        replay_feature_rms=replay_feature_rms,
        replay_joint_rms=replay_joint_rms,
        confidence=stack.confidence,
        identify_seconds=seconds,
        explained=stack.explained,
        unidentifiable=tuple(
            f"{t.name}.{parameter}" for t in stack.tasks for parameter in t.unidentifiable
        ),
        weight_errors=tuple(weights),
        family=stack.family,
    )


def _weight_error(recognised: RecognisedTask, expected: dict, tasks: dict) -> float | None:
    """|w / w_true − 1| of a weighted QP's task whose weight is reported, the true weight
    relative to the truth's posture regulariser's (None otherwise: the regulariser itself,
    an undetermined weight, a truth without weights)."""
    reference = tasks.get("posture", {}).get("weight")
    true = expected.get("weight")
    if recognised.weight is None or "weight" in recognised.unidentifiable:
        return None
    if recognised.name == "posture" or not reference or not true:
        return None
    return abs(recognised.weight / (true / reference) - 1.0)


def evaluate_identification(
    scenario: str,
    count: int = 20,
    noise: float = 1e-3,
    first_seed: int = 0,
    settings: IdentificationSettings | None = None,
    replay: bool = True,
    progress: Callable[[int], None] | None = None,
    engine: Engine | None = None,
) -> EvaluationReport:
    """Generate ``count`` seeded motions of ``scenario``, identify each, compare with truth.

    ``progress`` is called with the number of motions evaluated so far; ``engine`` runs them
    (default: here, one after another; :mod:`sotseq.engine`), with the same figures.
    """
    evaluate = functools.partial(
        evaluate_seed, scenario=scenario, noise=noise, settings=settings, replay=replay
    )
    seeds = list(range(first_seed, first_seed + count))
    results = (engine or SerialEngine()).map(evaluate, seeds, progress=progress)
    return EvaluationReport(scenario=scenario, noise=noise, results=tuple(results))


def evaluate_seed(
    seed: int,
    scenario: str,
    noise: float = 1e-3,
    settings: IdentificationSettings | None = None,
    replay: bool = True,
) -> MotionResult:
    """Generate the motion ``seed`` of ``scenario``, identify it and compare with its truth."""
    motion = generate(scenario, seed=seed, noise=noise).motion
    start = time.perf_counter()
    stack = identify_stack(motion, settings=settings)
    seconds = time.perf_counter() - start
    feature_rms = joint_rms = float("nan")
    if replay and stack.tasks and all(t.model in REPLAYABLE for t in stack.tasks):
        replayed = replay_stack(stack, motion)
        feature_rms = max(replayed.feature_rms.values())
        joint_rms = replayed.joint_rms
    assert motion.truth is not None
    logger.info("%s seed %d: %s", scenario, seed, stack.names)
    return compare(stack, motion.truth, seed, feature_rms, joint_rms, seconds)


def truth_frame_labels(
    segments: Sequence[dict[str, Any]], n_frames: int, dt: float
) -> list[str | None]:
    """The label of every frame from truth segments ``[{t_start, t_end, label}]``."""
    labels: list[str | None] = [None] * n_frames
    for segment in segments:
        start, stop = round(segment["t_start"] / dt), round(segment["t_end"] / dt) + 1
        labels[start:stop] = [segment["label"]] * (stop - start)
    return labels


def frame_accuracy(predicted: Sequence[str | None], expected: Sequence[str | None]) -> float:
    """Share of frames whose label is right."""
    return float(np.mean([a == b for a, b in zip(predicted, expected, strict=True)]))


def edit_score(predicted: Sequence[str], expected: Sequence[str]) -> float:
    """Segmental edit score, 100 (1 − Levenshtein / max length), on segment label sequences."""
    a, b = list(predicted), list(expected)
    if not a and not b:
        return 100.0
    distance = np.arange(len(b) + 1, dtype=float)
    for i in range(1, len(a) + 1):
        previous, distance[0] = distance.copy(), i
        for j in range(1, len(b) + 1):
            distance[j] = min(
                previous[j] + 1, distance[j - 1] + 1, previous[j - 1] + (a[i - 1] != b[j - 1])
            )
    return float(100.0 * (1.0 - distance[-1] / max(len(a), len(b))))


def boundary_f1(
    predicted: Sequence[float], expected: Sequence[float], tolerance: float = 0.1
) -> float:
    """F1 of boundary times matched one-to-one within ``tolerance`` [s]."""
    from scipy.optimize import linear_sum_assignment

    if not len(predicted) and not len(expected):
        return 1.0
    if not len(predicted) or not len(expected):
        return 0.0
    cost = np.abs(np.subtract.outer(np.asarray(predicted), np.asarray(expected)))
    rows, cols = linear_sum_assignment(cost)
    hits = int(np.sum(cost[rows, cols] <= tolerance))
    precision, recall = hits / len(predicted), hits / len(expected)
    return 2 * precision * recall / (precision + recall) if hits else 0.0


def f1_at_iou(
    predicted: Sequence[tuple[float, float, str]],
    expected: Sequence[tuple[float, float, str]],
    threshold: float = 0.5,
) -> float:
    """Segment F1: a predicted segment hits an unmatched true one of its label with IoU ≥ 0.5."""
    used = set()
    hits = 0
    for start, end, label in predicted:
        for j, (s, e, lab) in enumerate(expected):
            if j in used or lab != label:
                continue
            union = max(end, e) - min(start, s)
            iou = max(0.0, min(end, e) - max(start, s)) / union if union > 0 else 0.0
            if iou >= threshold:
                used.add(j)
                hits += 1
                break
    if not predicted or not expected:
        return float(not predicted and not expected)
    precision, recall = hits / len(predicted), hits / len(expected)
    return 2 * precision * recall / (precision + recall) if hits else 0.0


def match_states(
    decoded: Sequence[str], truth: Sequence[str], states: Sequence[str], true_states: Sequence[str]
) -> dict[str, str]:
    """Learned state → true label, by the Hungarian matching that maximises the number of
    segments on which the decoded states and the truth agree."""
    from scipy.optimize import linear_sum_assignment

    counts = np.zeros((len(states), len(true_states)))
    row, col = {s: i for i, s in enumerate(states)}, {s: i for i, s in enumerate(true_states)}
    for a, b in zip(decoded, truth, strict=True):
        counts[row[a], col[b]] += 1
    rows, cols = linear_sum_assignment(-counts)
    return {states[r]: true_states[c] for r, c in zip(rows, cols, strict=True)}


def matched_transition_error(
    learned: np.ndarray,
    true: np.ndarray,
    learned_states: Sequence[str],
    true_states: Sequence[str],
    assignment: dict[str, str] | None = None,
) -> float:
    """max |P_learned − P_true| with learned states renamed by ``assignment`` (learned → true;
    by default states are matched by name, as in a supervised model)."""
    assignment = assignment or {name: name for name in learned_states}
    position = {assignment[name]: i for i, name in enumerate(learned_states)}
    if set(position) != set(true_states):
        raise SotseqError(f"states {sorted(position)} do not match {sorted(true_states)}")
    order = [position[name] for name in true_states]
    return float(np.max(np.abs(learned[np.ix_(order, order)] - true)))


def online_figures(
    decisions: Sequence[Any], truth: Sequence[dict[str, Any]], n_frames: int, dt: float
) -> tuple[list[float], float]:
    """Latencies [s] of the online decision at each true boundary (inf if none within 0.1 s
    of it), and the frame accuracy of the online labels (each decided segment's label on its
    frames)."""
    latencies = []
    for segment in truth[1:]:
        near = [d for d in decisions if abs(d.t_start - segment["t_start"]) <= 0.1]
        latencies.append(near[0].decided_at - segment["t_start"] if near else float("inf"))
    predicted: list[str | None] = [None] * n_frames
    for i, decision in enumerate(decisions):
        start = round(decision.t_start / dt)
        stop = round(decisions[i + 1].t_start / dt) if i + 1 < len(decisions) else n_frames
        predicted[start:stop] = [decision.label] * (stop - start)
    return latencies, frame_accuracy(predicted, truth_frame_labels(truth, n_frames, dt))
