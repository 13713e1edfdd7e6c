"""Evaluation on seeded scenario sets: the figures of DESIGN §5 for task identification.

Per motion, the recognised set is compared with the truth's non-held tasks: exact-set accuracy,
precision/recall/F1 (micro-averaged over the set), target errors (position-like tasks [m],
gaze direction [rad], orientations [rad]), relative gain errors and the replay's feature RMS.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sotseq.identification import IdentificationSettings, Stack, identify_stack
from sotseq.replay import replay_stack
from sotseq.scenarios import generate

logger = logging.getLogger(__name__)

POSITION_KINDS = ("frame_position", "com", "relative_position")


@dataclass(frozen=True)
class MotionResult:
    """The comparison of one recognised stack with its truth."""

    seed: int
    truth: tuple[str, ...]
    recognised: tuple[str, ...]
    position_errors: tuple[float, ...]  # [m]
    angle_errors: tuple[float, ...]  # [rad] gaze direction and orientations
    gain_errors: tuple[float, ...]  # relative
    replay_feature_rms: float  # [feature units] worst task
    replay_joint_rms: float  # [rad]
    confidence: float
    identify_seconds: float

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
            "median_replay_feature_rms": self.median_replay_feature_rms,
            "median_replay_joint_rms_rad": self.median_replay_joint_rms,
            "mean_identify_seconds": float(np.mean([r.identify_seconds for r in self.results])),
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
    positions, angles, gains = [], [], []
    for recognised in stack.tasks:
        if recognised.name not in tasks:
            continue
        expected = tasks[recognised.name]
        target = np.array(expected["target"], dtype=float)
        if recognised.kind == "gaze" and recognised.target_direction is not None:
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
        gains.append(abs(recognised.gain / expected["gain"] - 1.0))
    return MotionResult(
        seed=seed,
        truth=tuple(sorted(tasks)),
        recognised=tuple(stack.names),
        position_errors=tuple(positions),
        angle_errors=tuple(angles),
        gain_errors=tuple(gains),
        replay_feature_rms=replay_feature_rms,
        replay_joint_rms=replay_joint_rms,
        confidence=stack.confidence,
        identify_seconds=seconds,
    )


def evaluate_identification(
    scenario: str,
    count: int = 20,
    noise: float = 1e-3,
    first_seed: int = 0,
    settings: IdentificationSettings | None = None,
    replay: bool = True,
    progress: Callable[[int], None] | None = None,
) -> EvaluationReport:
    """Generate ``count`` seeded motions of ``scenario``, identify each, compare with truth."""
    results = []
    for i in range(count):
        seed = first_seed + i
        motion = generate(scenario, seed=seed, noise=noise).motion
        start = time.perf_counter()
        stack = identify_stack(motion, settings=settings)
        seconds = time.perf_counter() - start
        feature_rms = joint_rms = float("nan")
        if replay and stack.tasks:
            replayed = replay_stack(stack, motion)
            feature_rms = max(replayed.feature_rms.values())
            joint_rms = replayed.joint_rms
        assert motion.truth is not None
        results.append(compare(stack, motion.truth, seed, feature_rms, joint_rms, seconds))
        logger.info("%s seed %d: %s", scenario, seed, stack.names)
        if progress is not None:
            progress(i + 1)
    return EvaluationReport(scenario=scenario, noise=noise, results=tuple(results))
