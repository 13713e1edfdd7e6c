"""One window of a prepared motion, as identification sees it: its frames and its fits.

:class:`_Window` cuts a window ``[start, stop)`` out of an
:class:`~sotseq.identification.context.IdentificationContext`: the velocity, noise draws and
Jacobians on the (decimated) frames the projections run on, the features on every frame the
fits use. It holds the parameter fit of each candidate — the task model fitted to the
candidate's *observed* feature trajectory, which for an achieved task of a strict-priority
stack is exponential whatever its rank, s(t) = s* + (s(0) − s*) e^{−λt} (paper eqs. 7–9 and
least squares, :mod:`sotseq.identification.task_models`) — and the statistics that judge a fit
against the noise (:meth:`_Window.chi`). It also detects the features the window holds
(:meth:`_Window.held`, :func:`_held_constraints`) and turns a selected candidate's fit into a
:class:`~sotseq.identification.stack.RecognisedTask` (:func:`_recognised`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sotseq.identification.context import IdentificationContext
from sotseq.identification.plausibility import POINT_KINDS, implausible
from sotseq.identification.projector import _gram
from sotseq.identification.stack import HeldConstraint, RecognisedTask
from sotseq.identification.task_models import (
    TASK_MODELS,
    FrameLogExponentialModel,
    GazeExponentialModel,
    TaskFit,
    TaskModel,
    information_criterion,
    target_rotation,
)
from sotseq.tasks import FramePositionTask, FrameTask, GazeTask, RelativePositionTask, Task
from sotseq.tasks.frame_position_task import body_log_jacobian
from sotseq.tasks.gaze_task import batched_gaze_jacobian


def _gaze_chart(values: np.ndarray) -> np.ndarray:
    """Tan-angles (d·e₁, d·e₂)/(d·e₀) of unit directions ``(T, 3)`` about the final one."""
    e0 = values[-1] / np.linalg.norm(values[-1])
    helper = np.array([0.0, 0.0, 1.0]) if abs(e0[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, e0)
    e1 /= np.linalg.norm(e1)
    local = values @ np.vstack([e0, e1, np.cross(e0, e1)]).T
    return local[:, 1:] / local[:, :1]


class _Window:
    """One window ``[start, stop)`` of a context: its arrays and its candidates' fits.

    Projections run on every k-th frame (k = filter window / 5 with ``settings.decimate``, the
    filtered velocity has nothing faster), fits on every frame. Both leave out the frames
    whose smoothing reaches across an edge of the window inside the motion: half a filter
    window after a start > 0 and before a stop short of the motion's end (unless
    ``stack_continues``: the same stack goes on after it). Cut out of a longer
    motion at a stack switch, the smoothed trajectory there blends the two stacks (a
    strict-priority stack's velocity jumps at the switch and the filter rounds the corner):
    fitted over them, the exponential misfit what is exact on the other frames (``boxing``:
    residuals of 5e-4 m instead of 1e-6 m, and the second-order model, whose start velocity
    absorbs the corner, was taken for most segments), and a still segment showed the next
    one's start as motion it could not explain.

    Attributes:
        frames: the window's frames but the blended ones (see above); ``coarse``: every
            k-th of them.
        t_start, t_end: [s] the whole window's first and last frames.
        dt: [s] between coarse frames.
        qdot: ``(T', nv)`` estimated velocity; ``noise``: ``(draws, T', nv)`` filtered
            synthetic velocity noise [rad/s], on the coarse frames.
        times: ``(T,)`` [s] of ``frames``; ``coarse_times``: ``(T',)`` [s].
        model: the task model the fits use (gaze always uses its image-plane model).
    """

    def __init__(
        self,
        context: IdentificationContext,
        start: int,
        stop: int,
        model: str,
        stack_continues: bool = False,
    ) -> None:
        self.context = context
        blend = context.velocity.window // 2  # frames a smoothed sample reaches either side
        inner = (
            start + (blend if start > 0 else 0),
            stop - (blend if stop < context.motion.n_frames and not stack_continues else 0),
        )
        self.frames = slice(*inner)
        stride = max(1, context.velocity.window // 5) if context.settings.decimate else 1
        self.coarse = slice(*inner, stride)
        first = context.sweep.first
        self.t_start = float(context.sweep.times[start - first])
        self.t_end = float(context.sweep.times[stop - 1 - first])
        self.rows = context.sweep.rows(self.frames)  # the same frames in the sweep's arrays
        self.coarse_rows = context.sweep.rows(self.coarse)
        self.dt = context.dt * stride
        self.qdot = context.velocity.qdot[self.coarse]
        self.noise = context.noise[:, self.coarse]
        self.times = context.sweep.times[self.rows]
        self.coarse_times = context.sweep.times[self.coarse_rows]
        self.settings = context.settings
        self.model: TaskModel = TASK_MODELS[model]
        self._fits: dict[tuple[str, int], TaskFit] = {}
        self._grams: dict[str, np.ndarray] = {}

    def jacobian(self, name: str) -> np.ndarray:
        """The feature Jacobian on the (decimated) frames the projections run on."""
        return self.context.sweep.jacobians[name][self.coarse_rows]

    def feature(self, name: str) -> np.ndarray:
        """The feature trajectory ``(T, f)`` on every frame of the window."""
        return self.context.sweep.features[name][self.rows]

    def fit(self, name: str, directions: np.ndarray | None = None) -> TaskFit:
        """The task model fitted to the candidate's observed trajectory.

        With ``directions`` ``(f, k)``, only the trajectory's components s(t)·u along them are
        fitted: the part of the candidate not yet explained by the selected tasks (not cached).
        Gaze has no partial form: its fit is the image-plane exponential
        (:class:`~sotseq.identification.task_models.GazeExponentialModel`), started from the
        gain of an exponential fitted to the tan-angles of the gaze direction about its final
        value (:func:`_gaze_chart`). Full fits are cached per window.
        """
        task = self.context.library[name]
        partial = directions is not None and directions.shape[1] < task.feature_dim
        key = (name, directions.shape[1] if partial and directions is not None else -1)
        if partial and directions is not None:
            if isinstance(task, GazeTask):
                key = (name, -1)  # the image-plane model has no partial form
            else:
                return self.model.fit(self.times, self.feature(name) @ directions)
        if key not in self._fits:
            values = self.feature(name)
            if isinstance(task, GazeTask):
                first = TASK_MODELS["exponential"].fit(self.times, _gaze_chart(values))
                extras = self.context.sweep.extras[name]
                fit = GazeExponentialModel().fit(
                    self.times,
                    extras["origin"][self.rows],
                    extras["rotation"][self.rows],
                    first.gain,
                )
            else:
                fit = self.model.fit(self.times, values)
                if isinstance(task, FramePositionTask) and "body-log" in task.conventions:
                    fit = self._convention(name, fit)
            self._fits[key] = fit
        return self._fits[key]

    def _convention(self, name: str, world: TaskFit) -> TaskFit:
        """The better of the world-aligned fit and the ``body-log`` one of a frame position
        (:class:`~sotseq.identification.task_models.FrameLogExponentialModel`), by
        :func:`~sotseq.identification.task_models.information_criterion` on one sample per
        filter window: the body-frame error must earn its three more parameters (R*). Tried
        only when the world fit leaves more than the noise and the model tolerance explain
        (χ > 1): an adequate world fit needs no other convention, and costs one fit.
        Velocity-resolved stacks only (the exponential model): pink's and mink's tasks are."""
        if self.model.name != "exponential" or world.amplitude_rms == 0:
            return world
        if self.chi(world, self.feature_noise(name)) <= 1.0:  # within noise and tolerance
            return world
        extras = self.context.sweep.extras[name]
        model = FrameLogExponentialModel()
        body = model.fit(self.times, self.feature(name), extras["rotation"][self.rows], world)
        samples = round(3 * len(self.times) / max(self.context.velocity.window, 1))
        world_score = information_criterion(world, self.model.parameter_count(3), samples)
        body_score = information_criterion(body, model.parameter_count(3), samples)
        return body if body_score < world_score else world

    def keep(self, name: str, fit: TaskFit) -> None:
        """Report ``fit`` for ``name`` (a fit made elsewhere, e.g. the posture regulariser's)."""
        self._fits[(name, -1)] = fit

    def forget(self, name: str) -> None:
        """Drop the full fit of ``name`` kept or cached (a regulariser's, before a new
        selection fits it again)."""
        self._fits.pop((name, -1), None)

    def control_jacobian(self, name: str) -> np.ndarray:
        """The Jacobian projected out once ``name`` is selected: its error's at the fitted
        target (differs from the feature's for gaze and for a frame position fitted under
        the ``body-log`` convention, whose errors depend on the target)."""
        task = self.context.library[name]
        if not isinstance(task, (GazeTask, FramePositionTask)):
            return self.jacobian(name)
        fit, extras = self.fit(name), self.context.sweep.extras.get(name, {})
        if isinstance(task, FramePositionTask):
            if fit.convention != "body-log":
                return self.jacobian(name)
            return body_log_jacobian(
                fit.target,
                target_rotation(fit),
                self.context.sweep.features[name][self.coarse_rows],
                extras["rotation"][self.coarse_rows],
                extras["local_jacobian"][self.coarse_rows],
            )
        return batched_gaze_jacobian(
            fit.target,
            extras["origin"][self.coarse_rows],
            extras["rotation"][self.coarse_rows],
            extras["local_jacobian"][self.coarse_rows],
        )

    def feature_noise(self, name: str, directions: np.ndarray | None = None) -> float:
        """RMS noise [feature units] the smoothed joint noise leaves on a feature coordinate.

            σ_s = σ_q √(tr G / f),    G = (1/T') Σₜ JₜJₜᵀ  (or UᵀGU along directions U (f, k)),

        σ_q the noise left on the smoothed joint coordinates (``position_noise_std``).
        """
        if name not in self._grams:
            jacobian = self.jacobian(name)
            self._grams[name] = _gram(jacobian) / len(jacobian)
        gram = self._grams[name]
        if directions is not None and not isinstance(self.context.library[name], GazeTask):
            gram = directions.T @ gram @ directions
        sigma = self.context.velocity.position_noise_std
        return float(sigma * np.sqrt(np.trace(gram) / len(gram)))

    def chi(self, fit: TaskFit, noise: float) -> float:
        """Fit residual over the residual expected from noise and the model tolerance,

            χ = r / √(σ_s² + (τ a)²),

        r the fit's RMS residual, σ_s the feature noise ``noise``, a the RMS amplitude of the
        fitted trajectory and τ ``settings.model_tolerance`` (∞ when the denominator is 0).
        """
        expected = np.hypot(noise, self.settings.model_tolerance * fit.amplitude_rms)
        return float(fit.residual_rms / expected) if expected > 0 else float("inf")

    def held(self, name: str) -> tuple[bool, float]:
        """Whether the feature is held: still although the joints that move it move.

        Still: its displacement is within the noise (``noise_factor`` times the noise it
        would show), or below ``held_ratio`` of Σⱼ |Jᵢⱼ| |Δqⱼ| — the displacement its joints
        would give it if their effects did not cancel — which must itself stand out of the
        noise. On the coarse frames, with Δq(t) the smoothed joint displacement since the first,

            reach = RMSₜ ‖Σⱼ |Jᵢⱼ(t)| |Δqⱼ(t)|‖,   shown = RMSₜ ‖s(t) − s(0)‖,
            floor = noise_factor · σ_s · √f,

        the feature is held when reach > 3 floor and (shown ≤ floor or shown / reach <
        ``held_ratio``). Returns (held, shown / reach), the ratio nan when reach ≤ 3 floor.
        """
        jacobian = self.jacobian(name)
        feature = self.context.sweep.features[name][self.coarse_rows]
        displacement = self.context.velocity.displacement[self.coarse]
        attainable = np.einsum(
            "tfv,tv->tf", np.abs(jacobian), np.abs(displacement - displacement[0])
        )
        observed = feature - feature[0]
        reach = float(np.sqrt(np.mean(np.sum(attainable * attainable, axis=-1))))
        shown = float(np.sqrt(np.mean(np.sum(observed * observed, axis=-1))))
        floor = self.settings.noise_factor * self.feature_noise(name) * np.sqrt(feature.shape[1])
        if reach <= 0 or reach <= 3.0 * floor:
            return False, float("nan")
        ratio = shown / reach
        return shown <= floor or ratio < self.settings.held_ratio, ratio

    def travel(self, name: str) -> float:
        """[m] the path length of a point candidate's position over the window (its first
        three coordinates: a frame's or the CoM's position, a pose's translation, on every
        frame); nan for candidates without a position (orientations, gaze, posture)."""
        task = self.context.library[name]
        if task.kind not in POINT_KINDS:
            return float("nan")
        position = self.feature(name)[:, :3]
        return float(np.sum(np.linalg.norm(np.diff(position, axis=0), axis=1)))

    def balanced(self, name: str) -> tuple[bool, float]:
        """Whether a horizontal-CoM candidate keeps balance: with ``settings.balance_margin``
        = m [m] and c(t) its horizontal position on every frame of the window,

            excursion = maxₜ ‖c(t) − c(t₀)‖ ≤ m.

        Standing on its feet, a body whose CoM moves less than m (half a foot's width in the
        motion-capture preset) keeps it over the same support: that is balance, held, not a
        task with a target. Returns (balanced, excursion / m); (False, nan) without a margin
        or for any other candidate.
        """
        margin = self.settings.balance_margin
        task = self.context.library[name]
        if margin is None or task.kind != "com" or not getattr(task, "horizontal", False):
            return False, float("nan")
        values = self.feature(name)[:, :2]
        excursion = float(np.max(np.linalg.norm(values - values[0], axis=1)))
        return excursion <= margin, excursion / margin


def _held_constraints(
    window: _Window, contacts: Sequence[str], constraints: Sequence[str]
) -> list[HeldConstraint]:
    """The contacts, the given constraints and the features the window holds
    (:meth:`_Window.held`), in that order: what the projector holds from the start. With
    contacts (the support) and ``settings.balance_margin``, a horizontal CoM that keeps balance
    (:meth:`_Window.balanced`) is held too, with reason ``balance``."""
    library = window.context.library
    fixed = list(dict.fromkeys([*contacts, *constraints]))
    held: list[HeldConstraint] = [
        HeldConstraint(
            name,
            library[name].kind,
            "contact" if name in contacts else "given",
            window.feature(name).mean(axis=0),
            float("nan"),
        )
        for name in fixed
    ]
    for task in library:
        if task.name not in fixed:
            is_held, ratio = window.held(task.name)
            reason = "held"
            if not is_held and contacts:
                is_held, ratio = window.balanced(task.name)
                reason = "balance"
            if is_held:
                value = window.feature(task.name).mean(axis=0)
                held.append(HeldConstraint(task.name, task.kind, reason, value, ratio))
    return held


def _recognised(
    window: _Window,
    name: str,
    priority: int,
    explained: float,
    alternatives: tuple[str, ...],
) -> RecognisedTask:
    """A selected candidate as a recognised task: its full fit (all feature directions, the
    regulariser's where one was kept) and a confidence from the fit's quality,

        confidence = clip(1.5 − χ/2, 0, 1) · clip(R², 0, 1),

    χ the fit's residual over the expected residual (:meth:`_Window.chi`; a velocity-domain
    fit carries its own). For gaze, ``target_direction`` is the unit vector from the head's
    origin at the window's last frame to the fitted point. Parameters outside their plausible
    range are listed in ``unidentifiable`` (:mod:`sotseq.identification.plausibility`).
    """
    task = window.context.library[name]
    fit = window.fit(name)
    if "velocity_chi" in fit.details:  # fitted on velocities: its chi is already relative
        chi = fit.details["velocity_chi"]
    else:
        chi = window.chi(fit, window.feature_noise(name))
    direction, unidentifiable = checked_target(window, task, fit.target, fit.gain, fit.details)
    frame, other_frame = task_frames(task)
    return RecognisedTask(
        name=name,
        kind=task.kind,
        frame=frame,
        other_frame=other_frame,
        priority=priority,
        target=np.array(fit.target),
        gain=fit.gain,
        model=fit.model,
        residual_rms=fit.residual_rms,
        r2=fit.r2,
        explained=explained,
        confidence=float(np.clip(1.5 - 0.5 * chi, 0.0, 1.0) * np.clip(fit.r2, 0.0, 1.0)),
        alternatives=alternatives,
        target_direction=direction,
        parameters=dict(fit.details),
        unidentifiable=unidentifiable,
        convention=fit.convention,
        fit=fit,
    )


def checked_target(
    window: _Window, task: Task, target: np.ndarray, gain: float, details: dict[str, float]
) -> tuple[np.ndarray | None, dict[str, str]]:
    """A recognised task's gaze direction — the unit vector from the head's origin at the
    window's last frame to ``target`` (None for other kinds) — and its parameters outside
    their plausible range, reach measured from the root's mean position over the window
    (:func:`~sotseq.identification.plausibility.implausible`)."""
    context = window.context
    origin = direction = None
    if isinstance(task, GazeTask):
        origin = context.sweep.extras[task.name]["origin"][window.rows.stop - 1]
        direction = (target - origin) / np.linalg.norm(target - origin)
    root = (
        context.velocity.q[window.frames, :3].mean(axis=0) if context.robot.root_nq else np.zeros(3)
    )
    unknown = implausible(
        context.robot, task, np.asarray(target), gain, details, context.dt, root, origin
    )
    return direction, unknown


def task_frames(task: Task) -> tuple[str | None, str | None]:
    """A candidate's frame and other frame, as a recognised task names them (None where the
    kind has none)."""
    frame = task.frame if isinstance(task, FrameTask) else None
    other = task.other_frame if isinstance(task, RelativePositionTask) else None
    return frame, other
