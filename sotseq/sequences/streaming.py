"""Online segmentation of a stream of joint frames (what ``WS /v1/stream`` serves).

:class:`StreamSegmenter` takes frames ``(t, q)`` one at a time, at the robot's rate, and returns
the events it can decide with the frames seen so far:

``segment_started``
    a boundary: the joint-speed rise d‖q̇‖/dt peaked (the causal rule of
    :func:`~sotseq.sequences.segmentation.detect_boundaries`). Decided once the two Savitzky–Golay
    filters have the frames they need past the peak (one filter window, ~0.1 s).
``label``
    ``delay`` seconds into a segment: its first frames are identified (the fitted targets
    extrapolate the decays), summarised by :func:`~sotseq.sequences.segmentation.segment_features`,
    and labelled by the sequence model's forward filter over the segments so far — the decision
    :func:`~sotseq.sequences.segmentation.online_decisions` makes offline.
``segment_ended``
    at the next boundary (or :meth:`StreamSegmenter.close`): the whole segment identified, its
    stack with fitted targets and gains.

Per frame the work is one ``pinocchio.difference`` and two filter dot products; the
identifications run on the segment's own frames only (a short motion each), so the cost does
not grow with the length of the stream. The joint noise σ is estimated from the first second
and then held, as is the noise floor of the boundary test.

Deciding and identifying are separable, so that a live stream never waits for an
identification: :meth:`StreamSegmenter.push_pending` does the per-frame work only and returns
the events it decided as :class:`PendingEvent` s, whose frames are a snapshot (references to
the frames received, never copied or changed afterwards). :meth:`StreamSegmenter.identify`
identifies one of them — a pure function of the pending event and of the segmenter's fixed
configuration, safe to run on another thread while frames keep being pushed — and
:meth:`StreamSegmenter.complete` turns it, in decision order, into its :class:`StreamEvent`
(the label's forward filter runs there, over the segments completed so far).
:meth:`StreamSegmenter.push` is the three in line, and decides exactly the same events.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.signal import savgol_coeffs, savgol_filter

from sotseq.errors import MotionError
from sotseq.identification import (
    IdentificationSettings,
    Stack,
    identify_window,
    prepare_identification,
    stack_to_json,
)
from sotseq.identification.velocity import POLYORDER, _window_samples, estimate_noise
from sotseq.motion import DT_RANGE, make_motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import RobotModel
from sotseq.sequences.segmentation import SegmentationSettings, segment_features
from sotseq.sequences.sequence_model import SequenceModel

NOISE_ESTIMATION_TIME = 1.0  # [s] of frames the joint noise σ is estimated from
NOISE_FLOOR_TIME = 8.0  # [s] of synthetic noise the boundary test's floor is the maximum over
DEFAULT_MAX_SEGMENT = 20.0  # [s] kept of one segment; older frames of it are dropped


@dataclass(frozen=True)
class StreamEvent:
    """What the segmenter decided at stream time ``t`` [s] (see the module doc for types)."""

    type: str
    t: float
    t_start: float
    t_end: float | None = None
    label: str | None = None
    probability: float | None = None
    stack: Stack | None = None

    def to_json(self) -> dict[str, Any]:
        document: dict[str, Any] = {"type": self.type, "t": self.t, "t_start": self.t_start}
        if self.t_end is not None:
            document["t_end"] = self.t_end
        if self.label is not None:
            document["label"] = self.label
            document["probability"] = self.probability
        if self.stack is not None:
            document["stack"] = stack_to_json(self.stack)
        return document


@dataclass(frozen=True)
class PendingEvent:
    """An event decided by :meth:`StreamSegmenter.push_pending`, before its identification.

    Attributes:
        index: its place in the stream's events (0, 1, …): events complete in this order.
        type: ``segment_started``, ``label`` or ``segment_ended``.
        t: [s] stream time it was decided at.
        t_start: [s] start of its segment.
        t_end: [s] last frame of its segment (``segment_ended``).
        frames: ``(n, nq)`` configurations (one array per frame, shared with the segmenter,
            never changed) of the short motion to identify; ``None`` when there is nothing to
            identify (``segment_started``).
        start: first frame of the segment in ``frames``.
        stop: end (exclusive) of the segment in ``frames``.
        noise_std: [rad] joint noise σ the identification assumes.
        labelled: for ``segment_ended``, whether the segment had been labelled (its label
            event comes before it).
    """

    index: int
    type: str
    t: float
    t_start: float
    t_end: float | None = None
    frames: tuple[np.ndarray, ...] | None = None
    start: int = 0
    stop: int = 0
    noise_std: float = 0.0
    labelled: bool = False

    @property
    def needs_identification(self) -> bool:
        return self.frames is not None


@dataclass(frozen=True)
class IdentifiedSegment:
    """What :meth:`StreamSegmenter.identify` found on a pending event's frames.

    Attributes:
        stack: the stack recognised on the segment's frames (targets and gains fitted).
        features: the segment's feature vector for the sequence model
            (:func:`~sotseq.sequences.segmentation.segment_features`).
    """

    stack: Stack
    features: np.ndarray


@dataclass(frozen=True)
class SegmentIdentifier:
    """Identifies pending events' segments: the fixed configuration of a stream only, so it
    can run on any thread, or be rebuilt in another process.

    Args:
        robot: the robot of the stream.
        library: the candidate library.
        settings: identification settings (``noise_std`` comes with each pending event).
        contacts: candidate names held in contact.
        effectors: the sequence model's effectors (they make the segment features).
        dt: [s] frame period.
    """

    robot: RobotModel
    library: CandidateLibrary
    settings: IdentificationSettings
    contacts: tuple[str, ...]
    effectors: tuple[str, ...]
    dt: float

    def identify(self, pending: PendingEvent) -> IdentifiedSegment:
        """Identify ``pending``'s segment on its own frames (a short motion).

        Raises:
            ValueError: the event has nothing to identify.
        """
        if pending.frames is None:
            raise ValueError(f"a {pending.type} event has nothing to identify")
        motion = make_motion(self.robot, np.array(pending.frames), self.dt)
        settings = replace(self.settings, noise_std=pending.noise_std)
        context = prepare_identification(motion, self.library, settings)
        stack = identify_window(
            context,
            pending.start,
            pending.stop,
            contacts=self.contacts,
            stack_continues=pending.type == "label",  # a label's window is the segment's start
        )
        features = segment_features(context, stack, pending.start, pending.stop, self.effectors)
        return IdentifiedSegment(stack, features)


class StreamSegmenter:
    """Causal segmentation and labelling of frames pushed one at a time (module doc).

    Args:
        robot: the robot of the stream.
        model: the sequence model that labels segments (its effectors must be candidates).
        dt: the frame period [s]; frame times must follow it to within half a period.
        joint_names: the joint order of the frames' non-root columns (default: the robot's).
        contacts: candidate names held in contact.
        candidates: the candidate library (default: the robot's).
        settings: boundary detection and identification settings.
        delay: [s] into a segment at which it is labelled.
        max_segment: [s] of one segment kept in memory.

    Raises:
        MotionError: bad ``dt``.
        UnknownTaskError: a model effector or contact is not a candidate.
    """

    def __init__(
        self,
        robot: RobotModel,
        model: SequenceModel,
        dt: float,
        joint_names: Sequence[str] | None = None,
        contacts: Sequence[str] = (),
        candidates: CandidateLibrary | None = None,
        settings: SegmentationSettings | None = None,
        delay: float = 0.2,
        max_segment: float = DEFAULT_MAX_SEGMENT,
    ) -> None:
        low, high = DT_RANGE
        if not (np.isfinite(dt) and low <= dt <= high):
            raise MotionError(f"dt must be a sampling period in [{low:g}, {high:g}] s, got {dt}")
        self.robot, self.model, self.dt = robot, model, float(dt)
        self.settings = settings or SegmentationSettings()
        self.library = candidates if candidates is not None else load_candidates(robot)
        model.check_effectors(self.library)
        self.library.check(list(contacts))
        self.joint_names = list(joint_names) if joint_names is not None else None
        self.contacts = tuple(contacts)
        self.identifier = SegmentIdentifier(
            robot,
            self.library,
            self.settings.identification,
            self.contacts,
            tuple(model.effectors),
            self.dt,
        )
        width = len(self.joint_names) + robot.root_nq if self.joint_names else robot.nq
        self.width = width
        self.window = _window_samples(self.settings.identification.window, dt, 10**9)
        self.half = self.window // 2
        self.velocity_coeffs = savgol_coeffs(self.window, POLYORDER, deriv=1, delta=dt, use="dot")
        self.edge = max(1, round(self.settings.min_duration / dt))
        self.span = max(round(delay / dt), 2 * self.window)
        self.max_frames = max(round(max_segment / dt), 4 * self.span)
        self.noise_std: float | None = None
        self.noise_floor = 0.0
        self.running_max = -np.inf
        self.n = 0  # frames received
        self.t0 = 0.0
        self.last_t = 0.0
        self.rows: list[np.ndarray] = []  # raw frames from frame ``offset`` on
        self.offset = 0
        self.lifted: list[np.ndarray] = []  # joint coordinates summed along the stream
        self.lifted_offset = 0
        self.decided = 0  # the rise is known at frames < decided
        self.speed: dict[int, float] = {}
        self.rise: dict[int, float] = {}
        self.start = 0  # frame where the current segment starts
        self.labelled = False
        self.decided_events = 0  # pending events returned so far
        # completion state: touched by complete() only (in decision order)
        self.completed = 0  # pending events completed so far
        self.features: list[np.ndarray] = []
        self.current: tuple[str, float] | None = None
        self.closed = False

    # -- frames --------------------------------------------------------------------------------

    def _full_row(self, q: Any) -> np.ndarray:
        try:
            row = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise MotionError("q must be a list of numbers") from None
        if row.shape != (self.width,):
            raise MotionError(f"q must have {self.width} values, got shape {row.shape}")
        if not np.all(np.isfinite(row)):
            raise MotionError("q contains NaN or infinite values")
        return row

    def _time(self, t: Any) -> float:
        try:
            value = float(t)
        except (TypeError, ValueError):
            raise MotionError(f"t must be a number [s], got {t!r}") from None
        if not np.isfinite(value):
            raise MotionError("t must be finite")
        if self.n and abs(value - self.last_t - self.dt) > 0.5 * self.dt:
            raise MotionError(
                f"frame at t={value:.6g} s is {value - self.last_t:.3g} s after the previous one; "
                f"the stream's period is {self.dt:g} s"
            )
        return value

    def push(self, t: float, q: Any) -> list[StreamEvent]:
        """Add one frame; return the events it lets the segmenter decide, identified.

        :meth:`push_pending`, then :meth:`complete` of each event, in line.

        Raises:
            MotionError: the frame is malformed or off the stream's period; it is not added
                and the stream goes on.
        """
        return [self.complete(pending) for pending in self.push_pending(t, q)]

    def close(self) -> list[StreamEvent]:
        """End of stream: label the last segment if still pending and end it (identified)."""
        return [self.complete(pending) for pending in self.close_pending()]

    def push_pending(self, t: float, q: Any) -> list[PendingEvent]:
        """Add one frame; return the events it lets the segmenter decide, not yet identified.

        The per-frame work only (the same at every frame once the noise is calibrated, at
        the first second): no identification runs here. Pass each returned event, in order,
        to :meth:`complete` (after :meth:`identify`, on any thread, if it
        :attr:`~PendingEvent.needs_identification`).

        Raises:
            MotionError: the frame is malformed or off the stream's period; it is not added
                and the stream goes on.
        """
        if self.closed:
            raise MotionError("the stream is closed")
        time, row = self._time(t), self._full_row(q)
        configuration = make_motion(
            self.robot, np.vstack([row, row]), dt=self.dt, joint_names=self.joint_names
        ).q[0]
        if self.n == 0:
            self.t0 = time
            self.lifted.append(np.zeros(self.robot.nv - self.robot.root_nv))
        else:
            step = pin.difference(self.robot.model, self._configuration(self.n - 1), configuration)
            self.lifted.append(self.lifted[-1] + step[self.robot.root_nv :])
        self.rows.append(configuration)
        self.last_t = time
        self.n += 1
        events = self._advance()
        self._forget()
        return events

    def _configuration(self, frame: int) -> np.ndarray:
        return self.rows[frame - self.offset]

    def _forget(self) -> None:
        """Drop frames no pending decision needs."""
        keep_from = max(self.start - self.window, self.n - self.max_frames)
        if keep_from > self.offset + self.window:
            del self.rows[: keep_from - self.offset]
            self.offset = keep_from
        horizon = self.n - 4 * self.window
        for frames in (self.speed, self.rise):
            for k in [k for k in frames if k < horizon]:
                del frames[k]
        if len(self.lifted) > 4 * self.window and self.noise_std is not None:
            drop = len(self.lifted) - 4 * self.window
            self.lifted_offset += drop
            del self.lifted[:drop]

    def _lifted(self, start: int, stop: int) -> np.ndarray:
        return np.array(self.lifted[start - self.lifted_offset : stop - self.lifted_offset])

    # -- boundary test -------------------------------------------------------------------------

    def _calibrate(self) -> None:
        """σ from the first frames, the noise floor of the rise, the rises seen so far."""
        first = np.array(self.rows[: self.n])
        sigma = self.settings.identification.noise_std
        self.noise_std = estimate_noise(self.robot, first) if sigma is None else sigma
        joints = self.robot.nv - self.robot.root_nv
        lifted = self._lifted(0, self.n)

        def rise(x: np.ndarray) -> np.ndarray:
            qdot = savgol_filter(
                x, self.window, POLYORDER, deriv=1, delta=self.dt, axis=-2, mode="interp"
            )
            speed = np.linalg.norm(qdot, axis=-1)
            return np.asarray(
                savgol_filter(speed, self.window, POLYORDER, deriv=1, delta=self.dt, axis=-1)
            )

        draws = max(self.settings.identification.noise_draws, 1)
        rng = np.random.default_rng(self.settings.identification.seed)
        length = max(round(NOISE_FLOOR_TIME / self.dt), 3 * self.edge)
        white = rng.normal(0.0, self.noise_std, (draws, length, joints))
        floor = rise(white)[:, self.edge : length - self.edge]
        self.noise_floor = float(np.max(np.abs(floor))) if floor.size and self.noise_std else 0.0
        values = rise(lifted)
        qdot = savgol_filter(
            lifted, self.window, POLYORDER, deriv=1, delta=self.dt, axis=0, mode="interp"
        )
        for k in range(self.n - self.half):
            self.speed[k] = float(np.linalg.norm(qdot[k]))
        self.decided = self.n - 2 * self.half
        for k in range(self.decided):
            self.rise[k] = float(values[k])

    def _advance(self) -> list[PendingEvent]:
        calibration = max(round(NOISE_ESTIMATION_TIME / self.dt), 4 * self.window + 1)
        if self.noise_std is None:
            if self.n < calibration:
                return []
            self._calibrate()
            events = []
            for k in range(self.decided):
                events += self._judge(k)
            return events
        newest = self.n - 1
        centre = newest - self.half
        window = self._lifted(newest - 2 * self.half, newest + 1)
        self.speed[centre] = float(np.linalg.norm(self.velocity_coeffs @ window))
        k = centre - self.half
        speeds = np.array([self.speed[j] for j in range(k - self.half, k + self.half + 1)])
        self.rise[k] = float(self.velocity_coeffs @ speeds)
        self.decided = k + 1
        return self._judge(k)

    def _judge(self, k: int) -> list[PendingEvent]:
        """Events once the rise at frame ``k`` is known: a peak at k − 1, a label due."""
        self.running_max = max(self.running_max, self.rise[k])
        events: list[PendingEvent] = []
        peak = k - 1
        if (
            peak >= self.edge
            and peak - 1 in self.rise
            and self.rise[peak - 1] < self.rise[peak] > self.rise[k]
            and self.rise[peak] >= self.settings.noise_factor * self.noise_floor
            and self.rise[peak] >= self.settings.relative_height * self.running_max
            and peak - self.start >= self.edge
        ):
            events += self._boundary(peak)
        seen = min(k + 2 * self.half + 1, self.n)  # frames received when rise[k] was due
        if not self.labelled and seen >= self.start + self.span + self.half:
            events += self._label()
        return events

    # -- identification ------------------------------------------------------------------------

    def _time_of(self, frame: int) -> float:
        return self.t0 + frame * self.dt

    def _pending(self, kind: str, start: int, stop: int, **fields: Any) -> PendingEvent:
        """A pending event of the segment [start, stop), with the frames to identify it on: the
        segment plus a filter window before it and what the causal filter has seen after it."""
        first = max(start - self.window, self.offset)
        last = min(stop + self.half, self.n)
        pending = PendingEvent(
            index=self.decided_events,
            type=kind,
            t=self.last_t,
            t_start=self._time_of(start),
            frames=tuple(self.rows[first - self.offset : last - self.offset]),
            start=max(start, first) - first,
            stop=stop - first,
            noise_std=float(self.noise_std or 0.0),
            **fields,
        )
        self.decided_events += 1
        return pending

    def identify(self, pending: PendingEvent) -> IdentifiedSegment:
        """Identify a pending event's segment on its own frames (:attr:`identifier`).

        Reads only the segmenter's fixed configuration, never its frame or completion state:
        safe to call on a worker thread while frames are pushed, for several pending events
        at once.

        Raises:
            ValueError: the event has nothing to identify.
        """
        return self.identifier.identify(pending)

    def complete(
        self, pending: PendingEvent, identified: IdentifiedSegment | None = None
    ) -> StreamEvent:
        """The event of ``pending``, given its identification (run here if not given).

        Events must be completed in the order they were decided (a label's forward filter
        runs over the segments labelled before it; a segment's end carries its label).

        Raises:
            ValueError: ``pending`` is not the next event to complete.
        """
        self._check_next(pending, "completed")
        if pending.needs_identification and identified is None:
            identified = self.identify(pending)
        self.completed += 1
        if identified is None:
            return StreamEvent(pending.type, t=pending.t, t_start=pending.t_start)
        if pending.type == "label":
            self.features.append(identified.features)
            posterior = self.model.filter(np.array(self.features))[-1]
            k = int(np.argmax(posterior))
            self.current = (self.model.labels[k], float(posterior[k]))
        label: str | None = None
        probability: float | None = None
        if self.current is not None and (pending.type == "label" or pending.labelled):
            label, probability = self.current
        return StreamEvent(
            pending.type,
            t=pending.t,
            t_start=pending.t_start,
            t_end=pending.t_end,
            label=label,
            probability=probability,
            stack=identified.stack,
        )

    def skip(self, pending: PendingEvent) -> None:
        """Give up ``pending`` (its identification failed): the next event can complete.

        Raises:
            ValueError: ``pending`` is not the next event to complete.
        """
        self._check_next(pending, "skipped")
        self.completed += 1

    def _check_next(self, pending: PendingEvent, what: str) -> None:
        if pending.index != self.completed:
            raise ValueError(
                f"pending event {pending.index} {what} out of order: event {self.completed} is next"
            )

    def _label(self) -> list[PendingEvent]:
        self.labelled = True
        stop = min(self.start + self.span, self.n)
        return [self._pending("label", self.start, stop)]

    def _ended(self, stop: int) -> list[PendingEvent]:
        if stop - max(self.start, self.offset) < 2 * self.window:
            return []
        pending = self._pending(
            "segment_ended",
            self.start,
            stop,
            t_end=self._time_of(stop - 1),
            labelled=self.labelled,
        )
        return [pending]

    def _boundary(self, frame: int) -> list[PendingEvent]:
        events = self._ended(frame)
        self.start, self.labelled = frame, False
        started = PendingEvent(
            self.decided_events, "segment_started", t=self.last_t, t_start=self._time_of(frame)
        )
        self.decided_events += 1
        events.append(started)
        return events

    def close_pending(self) -> list[PendingEvent]:
        """End of stream: the last segment's label if still pending and its end, not yet
        identified (see :meth:`push_pending`)."""
        if self.closed:
            return []
        self.closed = True
        events: list[PendingEvent] = []
        if self.n and self.noise_std is None:
            if self.n < 4 * self.window + 1:
                return []
            self._calibrate()
        if not self.labelled and self.n - self.start >= 2 * self.window:
            events += self._label()
        return events + self._ended(self.n)
