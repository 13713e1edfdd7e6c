"""Segmentation of long motions into stack instances (paper §V-B).

A long motion is a sequence of stack-of-tasks instances. Within an instance every task decays
exponentially toward its target, so the joint speed ‖q̇‖ can only fall; when a task's target or
the stack changes, the reference ė* = −λe jumps and the speed rises sharply. Boundaries are the
peaks of d‖q̇‖/dt (computed on the filtered velocity of the one kinematics sweep) that stand out
of the noise floor (synthetic noise of the estimated σ through the same filter) and of the
motion's own scale, at least ``min_duration`` apart.

A joint that comes to rest at a position limit also makes the speed jump, with no change of
stack: the controller solves its tasks with the other joints, which can lurch far more than a
switch moves them (G1's ankle rolls meeting their limits as its CoM shifts). Such a rise
neither sets the motion's scale nor, within ``min_duration`` of a switch, wins over it; alone,
it stays a boundary (the switch may be what drove the joint there).

Each segment between boundaries is then identified (:func:`identify_window` on the same
context), giving its stack with fitted targets and gains, and summarised by a feature vector for
the sequence model: where each *effector* candidate (e.g. both hands) is sent — its fitted
target when it is a recognised task, its final value otherwise — expressed in the root frame at
the segment's start, so that the same jab thrown from elsewhere reads the same.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import find_peaks, savgol_filter

from sotseq.errors import MotionError
from sotseq.identification import (
    IdentificationContext,
    IdentificationSettings,
    Stack,
    identify_window,
    prepare_identification,
    stack_to_json,
)
from sotseq.identification.limits import position_limit_onsets, widened
from sotseq.identification.velocity import POLYORDER
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary

logger = logging.getLogger(__name__)

SEGMENTS_SCHEMA = "sotseq/segments/v1"
DEFAULT_EFFECTORS = ("right_hand", "left_hand")


@dataclass(frozen=True)
class SegmentationSettings:
    """Boundary detection settings.

    Attributes:
        min_duration: [s] shortest segment; closer boundaries keep the stronger one.
        noise_factor: a boundary's speed rise must exceed this many times the noise floor
            (the largest rise synthetic noise reaches over the whole motion)…
        relative_height: … and this fraction of the strongest rise of the motion.
        identification: settings of the per-segment identification.
    """

    min_duration: float = 0.3
    noise_factor: float = 5.0
    relative_height: float = 0.1
    identification: IdentificationSettings = field(default_factory=IdentificationSettings)


@dataclass(frozen=True)
class Segment:
    """One stack instance: its time span, recognised stack and symbol features.

    ``label`` and ``probability`` are set by a sequence model (None before decoding).
    """

    start: int
    stop: int
    t_start: float
    t_end: float
    stack: Stack
    features: np.ndarray
    label: str | None = None
    probability: float | None = None


@dataclass(frozen=True)
class Segmentation:
    """The segments of a motion, and the sequence model's view of them if one was used."""

    robot: str
    dt: float
    n_frames: int
    effectors: tuple[str, ...]
    segments: tuple[Segment, ...]
    model: str | None = None
    transitions: np.ndarray | None = None
    labels: tuple[str, ...] | None = None

    @property
    def boundaries(self) -> np.ndarray:
        """Times [s] where a segment starts, the first excepted."""
        return np.array([s.t_start for s in self.segments[1:]])

    def frame_labels(self) -> list[str | None]:
        """The label of every frame (``n_frames``)."""
        labels: list[str | None] = [None] * self.n_frames
        for segment in self.segments:
            labels[segment.start : segment.stop] = [segment.label] * (segment.stop - segment.start)
        return labels


def _speed_rise(context: IdentificationContext, edge: int = 0) -> tuple[np.ndarray, float]:
    """d‖q̇‖/dt over the motion (joints only) and the largest value noise alone reaches away
    from the ``edge`` first and last frames (where the filter extrapolates)."""
    robot, velocity, dt = context.robot, context.velocity, context.dt
    joints = slice(robot.root_nv, None)
    window = velocity.window if velocity.window else 5
    window = min(window, len(velocity.qdot) - (1 - len(velocity.qdot) % 2))

    def rise(qdot: np.ndarray) -> np.ndarray:
        speed = np.linalg.norm(qdot[..., joints], axis=-1)
        if window <= POLYORDER + 1:
            return np.gradient(speed, dt, axis=-1)
        return savgol_filter(speed, window, POLYORDER, deriv=1, delta=dt, axis=-1)

    floor = 0.0
    if context.noise.size:
        noise = rise(context.noise)[:, edge : len(velocity.qdot) - edge]
        floor = float(np.max(np.abs(noise))) if noise.size else 0.0
    return rise(velocity.qdot), floor


def detect_boundaries(
    context: IdentificationContext,
    settings: SegmentationSettings | None = None,
    causal: bool = False,
) -> np.ndarray:
    """Frame indices where a new stack instance starts (the speed-rise peaks; module doc).

    ``causal``: judge each peak against the largest rise seen *so far* instead of the whole
    motion's (what an online tracker can know), and keep peaks in time order; a peak at a
    joint's limit onset is then decided as any other (the switch that could follow it is
    not known yet).
    """
    settings = settings or SegmentationSettings()
    edge = max(1, round(settings.min_duration / context.dt))
    rise, floor = _speed_rise(context, edge)
    if rise.size == 0 or np.max(rise) <= 0:
        return np.zeros(0, dtype=int)
    noise = settings.noise_factor * floor
    if not causal:
        onsets = _near_limit_onsets(context)
        # the motion's scale, away from joints stopping at a limit: one can shake the others
        # far more than a stack switch does, and must not hide the switches
        scale = float(np.max(rise[~onsets] if not onsets.all() else rise))
        peaks, _ = find_peaks(rise, height=max(noise, settings.relative_height * scale))
        peaks = _kept_apart(rise, peaks, onsets[peaks], edge)
        return peaks[(peaks >= edge) & (peaks <= len(rise) - edge)]
    candidates, _ = find_peaks(rise, height=noise)
    running = np.maximum.accumulate(rise)
    kept: list[int] = []
    for peak in candidates:
        if peak < edge or rise[peak] < settings.relative_height * running[peak]:
            continue
        if kept and peak - kept[-1] < edge:
            continue  # already decided: an online tracker cannot take a boundary back
        kept.append(int(peak))
    return np.array(kept, dtype=int)


def _near_limit_onsets(context: IdentificationContext) -> np.ndarray:
    """``(T,)`` bool: the frames within half a filter window of a joint coming to rest at a
    position limit. The joint speed changes there whether or not the stack does
    (:func:`~sotseq.identification.limits.position_limit_onsets`)."""
    near = np.zeros(len(context.velocity.q), dtype=bool)
    near[position_limit_onsets(context.robot, context.velocity.q)] = True
    return widened(near, (context.velocity.window or 5) // 2 + 1)


def _kept_apart(
    rise: np.ndarray, peaks: np.ndarray, at_onset: np.ndarray, distance: int
) -> np.ndarray:
    """Of ``peaks``, those kept at least ``distance`` frames apart: of two closer peaks the
    weaker goes (as :func:`scipy.signal.find_peaks` does), except that a peak at a joint's
    limit onset (``at_onset``, :func:`_near_limit_onsets`) gives way to one that is not. A joint
    meeting its limit just before a stack switch must not hide the switch; a lone onset peak
    is kept (a switch that drives a joint at once to its limit shows as one)."""
    if peaks.size < 2:
        return peaks
    priority = rise[peaks].copy()
    if at_onset.any():
        priority[at_onset] -= float(np.max(priority) - np.min(priority)) + 1.0
    sparse = np.full(len(rise), float(np.min(priority)) - 1.0)
    sparse[peaks] = priority
    kept, _ = find_peaks(sparse, distance=distance)
    return kept


def _root_frame(context: IdentificationContext, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """(position, rotation) of the root at ``frame``: the body frame features are written in."""
    q = context.velocity.q[frame]
    if not context.robot.has_free_flyer:
        return np.zeros(3), np.eye(3)
    import pinocchio as pin

    rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    return np.array(q[:3]), np.array(rotation)


def segment_features(
    context: IdentificationContext, stack: Stack, start: int, stop: int, effectors: Sequence[str]
) -> np.ndarray:
    """Where each effector is sent in the segment, in the root frame at its start ``(3·n,)``."""
    origin, rotation = _root_frame(context, start)
    recognised = {t.name: t for t in stack.tasks}
    parts = []
    for name in effectors:
        if name in recognised:
            point = recognised[name].target
        else:
            point = context.sweep.features[name][stop - 1]
        parts.append(rotation.T @ (np.asarray(point)[:3] - origin))
    return np.concatenate(parts) if parts else np.zeros(0)


def segment_motion(
    motion: Motion,
    candidates: CandidateLibrary | None = None,
    effectors: Sequence[str] = DEFAULT_EFFECTORS,
    settings: SegmentationSettings | None = None,
    context: IdentificationContext | None = None,
) -> Segmentation:
    """Split ``motion`` into stack instances, each identified, with symbol features.

    Raises:
        MotionError: the motion is shorter than one segment (``min_duration``).
        UnknownTaskError: an effector is not in the candidate library.
    """
    settings = settings or SegmentationSettings()
    minimum = round(settings.min_duration / motion.dt) + 1
    if motion.n_frames < minimum:
        raise MotionError(
            f"motion has {motion.n_frames} frames ({motion.duration:.3g} s); segmentation needs "
            f"at least one segment of {settings.min_duration} s ({minimum} frames)"
        )
    context = context or prepare_identification(motion, candidates, settings.identification)
    context.library.check(list(effectors))
    cuts = [0, *detect_boundaries(context, settings).tolist(), motion.n_frames]
    segments = []
    for start, stop in itertools.pairwise(cuts):
        stack = identify_window(context, start, stop, contacts=motion.contacts)
        features = segment_features(context, stack, start, stop, effectors)
        segments.append(
            Segment(
                start=start,
                stop=stop,
                t_start=start * motion.dt,
                t_end=(stop - 1) * motion.dt,
                stack=stack,
                features=features,
            )
        )
    logger.info("%d segments", len(segments))
    return Segmentation(
        robot=motion.robot,
        dt=motion.dt,
        n_frames=motion.n_frames,
        effectors=tuple(effectors),
        segments=tuple(segments),
    )


def segmentation_to_json(segmentation: Segmentation) -> dict[str, Any]:
    """The Segments document (``schema: sotseq/segments/v1``)."""
    document: dict[str, Any] = {
        "schema": SEGMENTS_SCHEMA,
        "robot": segmentation.robot,
        "effectors": list(segmentation.effectors),
        "segments": [
            {
                "t_start": s.t_start,
                "t_end": s.t_end,
                "label": s.label,
                "probability": s.probability,
                "stack": stack_to_json(s.stack),
            }
            for s in segmentation.segments
        ],
    }
    if segmentation.model is not None:
        document["model"] = segmentation.model
    if segmentation.labels is not None:
        document["labels"] = list(segmentation.labels)
    if segmentation.transitions is not None:
        document["transitions"] = segmentation.transitions.tolist()
    return document


@dataclass(frozen=True)
class OnlineDecision:
    """A label decided online for a segment: from the frames up to ``decided_at`` [s] only."""

    t_start: float
    decided_at: float
    label: str
    probability: float


def online_decisions(
    model: Any,
    motion: Motion,
    delay: float = 0.2,
    settings: SegmentationSettings | None = None,
    context: IdentificationContext | None = None,
) -> list[OnlineDecision]:
    """Causal labelling: each segment is labelled ``delay`` [s] after its boundary.

    The segment's features come from identifying only its first ``delay`` seconds (the fitted
    targets extrapolate the decays), and the label from the sequence model's forward filter
    over the segments decided so far. The velocity filter looks half a window ahead, so a
    decision is made at boundary + delay + half a window; that is ``decided_at``.
    """
    settings = settings or SegmentationSettings()
    context = context or prepare_identification(motion, settings=settings.identification)
    model.check_effectors(context.library)
    half_window = (context.velocity.window // 2) * motion.dt
    span = max(round(delay / motion.dt), 2 * context.velocity.window)
    starts = [0, *detect_boundaries(context, settings, causal=True).tolist()]
    features = []
    decisions = []
    for i, start in enumerate(starts):
        stop = min(start + span, motion.n_frames)
        following = starts[i + 1] if i + 1 < len(starts) else motion.n_frames
        stop = min(stop, following)
        if stop - start < 2 * context.velocity.window:
            continue
        stack = identify_window(
            context, start, stop, contacts=motion.contacts, stack_continues=stop < following
        )
        features.append(segment_features(context, stack, start, stop, model.effectors))
        posterior = model.filter(np.array(features))[-1]
        k = int(np.argmax(posterior))
        decisions.append(
            OnlineDecision(
                t_start=start * motion.dt,
                decided_at=(stop - 1) * motion.dt + half_window,
                label=model.labels[k],
                probability=float(posterior[k]),
            )
        )
    return decisions
