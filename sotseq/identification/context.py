"""What identification works on: its settings, and the per-motion arrays computed once.

:func:`prepare_identification` does the two steps every window of a motion shares (DESIGN.md
§1, steps 1–2): the velocity estimate q̇(t) from the noisy q(t)
(:mod:`sotseq.identification.velocity`) and one kinematics sweep, every candidate's feature and
Jacobian at every frame (:mod:`sotseq.robots.kinematics`). It also draws the synthetic joint
noise the stop test compares the projected motion with (the noise floor). The result, an
:class:`IdentificationContext`, serves any number of windows
(:func:`sotseq.identification.identify.identify_window`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from sotseq.errors import SotseqError
from sotseq.identification.task_models import TASK_MODELS
from sotseq.identification.velocity import POLYORDER, VelocityEstimate, estimate_velocity
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.kinematics import KinematicsSweep, sweep_kinematics
from sotseq.robots.model import RobotModel, load_robot

AUTO_MODEL = "auto"  # settings.model choosing a task model per window


@dataclass(frozen=True)
class IdentificationSettings:
    """Thresholds of identification; all are relative (to the motion or to the noise floor).

    Attributes:
        window: velocity filter window [s].
        noise_std: joint noise σ [rad], or None to estimate it from the data.
        noise_factor: remaining motion must exceed this many times the noise floor.
        relative_threshold: ... and this fraction of the motion before any selection.
        held_ratio: a feature is held when its displacement is below this fraction of the
            displacement its joints would give it.
        model_tolerance: fit residual accepted beyond the noise, as a fraction of the
            feature's motion (a task model is a model).
        max_fit_chi: a candidate whose fit residual exceeds this many expected residuals
            (noise and model tolerance) is not selected: the motion it leaves stays
            unexplained.
        min_fit_snr: a candidate whose (free) motion is below this many times its noise
            cannot show whether the model fits, and is not selected on it.
        min_fit_r2: nor is one whose model explains less of its trajectory than this.
        noise_draws: synthetic noise sequences used to estimate the floor.
        decimate: run the projections on every k-th frame, k = filter window / 5 (the
            filtered velocity has nothing faster); fits always use every frame.
        rcond: relative singular-value cut-off of the batched pseudo-inverses.
        model: the task model: ``auto`` chooses one per window among :data:`TASK_MODELS`
            (exponential, second-order, minimum-jerk; see
            :func:`sotseq.identification.identify.identify_window`), or one of
            them by name.
        seed: seed of the noise-floor draws.
    """

    window: float = 0.1
    noise_std: float | None = None
    noise_factor: float = 3.0
    relative_threshold: float = 0.02
    held_ratio: float = 0.02
    model_tolerance: float = 0.01
    max_fit_chi: float = 5.0
    min_fit_snr: float = 10.0
    min_fit_r2: float = 0.9
    noise_draws: int = 4
    decimate: bool = True
    rcond: float = 1e-4
    model: str = "auto"
    seed: int = 0


@dataclass
class IdentificationContext:
    """The per-motion arrays identification works on (one sweep, reused by every window).

    ``sweep.features[name]`` ``(T, f)``, ``sweep.jacobians[name]`` ``(T, f, nv)`` of the
    smoothed motion;
    ``velocity`` the estimate; ``noise`` ``(draws, T, nv)`` filtered synthetic velocity noise.
    """

    robot: RobotModel
    library: CandidateLibrary
    motion: Motion
    velocity: VelocityEstimate
    sweep: KinematicsSweep
    noise: np.ndarray
    settings: IdentificationSettings

    @property
    def dt(self) -> float:
        return self.motion.dt


def _noise_velocities(
    robot: RobotModel, velocity: VelocityEstimate, n_frames: int, settings: IdentificationSettings
) -> np.ndarray:
    """Synthetic joint noise of the estimated σ through the same derivative filter.

    ``noise_draws`` sequences of white noise ε ~ N(0, σ²) on the joint coordinates (none on the
    free-flyer root) go through the velocity estimate's Savitzky–Golay derivative (or central
    differences when it has no window): ``(draws, T, nv)``, per sample, zero when σ = 0.
    """
    draws = max(settings.noise_draws, 1)
    noise = np.zeros((draws, n_frames, robot.nv))
    if velocity.noise_std <= 0:
        return noise
    rng = np.random.default_rng(settings.seed)
    white = rng.normal(0.0, velocity.noise_std, (draws, n_frames, robot.nv - robot.root_nv))
    if velocity.window:
        filtered = savgol_filter(
            white, velocity.window, POLYORDER, deriv=1, delta=1.0, axis=1, mode="interp"
        )
    else:
        filtered = np.gradient(white, axis=1)
    noise[:, :, robot.root_nv :] = filtered
    return noise  # per sample; divide by dt for [rad/s]


def prepare_identification(
    motion: Motion,
    candidates: CandidateLibrary | None = None,
    settings: IdentificationSettings | None = None,
) -> IdentificationContext:
    """Velocity estimate and kinematics sweep of a motion, done once for any number of windows."""
    settings = settings or IdentificationSettings()
    if settings.model not in TASK_MODELS and settings.model != AUTO_MODEL:
        known = sorted([*TASK_MODELS, AUTO_MODEL])
        raise SotseqError(f"unknown task model {settings.model!r}; known: {known}")
    robot = load_robot(motion.robot)
    library = candidates if candidates is not None else load_candidates(robot)
    velocity = estimate_velocity(robot, motion, settings.window, settings.noise_std)
    sweep = sweep_kinematics(robot, motion, library, q=velocity.q)
    noise = _noise_velocities(robot, velocity, motion.n_frames, settings) / motion.dt
    return IdentificationContext(robot, library, motion, velocity, sweep, noise, settings)
