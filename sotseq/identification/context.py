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
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

from sotseq.errors import SotseqError
from sotseq.identification.task_models import TASK_MODELS
from sotseq.identification.velocity import POLYORDER, VelocityEstimate, estimate_velocity
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.kinematics import KinematicsSweep, sweep_kinematics
from sotseq.robots.model import RobotModel, load_robot
from sotseq.threads import single_blas_thread

AUTO_MODEL = "auto"  # settings.model choosing a task model per window
# settings.family: "auto" compares the strict-priority stack with a weighted QP where the
# stack may be a soft controller's (:mod:`sotseq.identification.family`)
FAMILIES = ("auto", "strict-priority", "weighted-qp")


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
        model: the task model: ``auto`` chooses one per window among the exponential,
            second-order and minimum-jerk models (see
            :func:`sotseq.identification.identify.identify_window`), or one of
            :data:`TASK_MODELS` by name (``minimum-jerk-path`` only this way).
        family: the controller family: ``auto`` fits a weighted QP as well where the stack
            may be a soft controller's and keeps the better (by BIC;
            :mod:`sotseq.identification.family`), ``strict-priority`` never does,
            ``weighted-qp`` always reports the weighted QP.
        seed: seed of the noise-floor draws.
        tasks: the candidates that may be selected as tasks (None: all). The others can
            still be contacts, held or balance constraints, and the posture is still the
            regulariser below the tasks; names the library lacks are ignored.
        min_task_travel: [m] a point candidate (a frame's or the CoM's position) is not
            selected as a task unless it travels at least this far along its path in the
            window (0: no such test).
        balance_margin: [m] with the feet as contacts, a horizontal-CoM candidate is held
            (reason ``balance``) when it stays within this distance of its position at the
            window's start (None: no such test; see :meth:`_Window.balanced`).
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
    family: str = "auto"
    seed: int = 0
    tasks: tuple[str, ...] | None = None
    min_task_travel: float = 0.0
    balance_margin: float | None = None

    @classmethod
    def for_motion_capture(cls, **overrides: Any) -> IdentificationSettings:
        """Settings for human motion retargeted from motion capture (``identify --mocap``).

        A human does not run an exponentially converging stack: the hand makes one smooth
        rest-to-rest stroke, the feet stand, the CoM keeps balance over them, and the trunk,
        head and other arm follow. So:

        - ``model="minimum-jerk-path"``: minimum jerk along the observed path, the timing
          law of curved reaches (the paper's Fig. 9 fits a human reach with minimum jerk);
          the posture below the tasks is fitted by the same law (it follows the stroke);
        - ``tasks`` = :data:`MOTION_CAPTURE_TASKS`, the effectors (hands, feet): in human
          motor control the end-effector is what a point-to-point movement controls, the
          trunk and head carry it (their motion is the posture's), and the CoM is balance;
        - ``min_task_travel`` = :data:`MOTION_CAPTURE_TRAVEL`, ``balance_margin`` =
          :data:`MOTION_CAPTURE_BALANCE`, ``model_tolerance`` =
          :data:`MOTION_CAPTURE_TOLERANCE` (each with its physical reason).

        ``overrides`` replace any field.
        """
        preset: dict[str, Any] = {
            "model": "minimum-jerk-path",
            "model_tolerance": MOTION_CAPTURE_TOLERANCE,
            "tasks": MOTION_CAPTURE_TASKS,
            "min_task_travel": MOTION_CAPTURE_TRAVEL,
            "balance_margin": MOTION_CAPTURE_BALANCE,
        }
        return cls(**{**preset, **overrides})


# The motion-capture preset (IdentificationSettings.for_motion_capture), for the human model's
# candidate library (sotseq/data/candidates/human.json). The effectors whose motion the
# recording shows: every skeleton map (sotseq/data/skeletons) fits joint positions, the wrists
# and ankles the last of the limbs, so the hands' and feet's positions are observed; the
# hands' orientation and the gaze (beyond the wrists and the neck) are not, whatever the
# retargeting leaves them at.
MOTION_CAPTURE_TASKS = ("right_hand", "left_hand", "right_foot", "left_foot")
# A hand moved less than a hand's width (~10 cm) has not gone anywhere: the other hand carried
# by the trunk's lean moves a few cm (ActionSettings.min_path, the same reason).
MOTION_CAPTURE_TRAVEL = 0.10  # [m]
# Half a human foot's width (a foot is ~10 cm wide): a CoM that moves less stays over the
# same double support. Shifting the weight onto one foot moves it half the stance width
# (≥ 10 cm), a task; quiet stance and the postural adjustments of an arm movement move it
# 1–3 cm, balance.
MOTION_CAPTURE_BALANCE = 0.05  # [m]
# The hands' retargeting error (1.2–1.5 cm at the wrists on the reach clip, import-bvh's
# table) relative to the shortest reach (0.25 m, ActionSettings.reach_distance): ~5 %.
MOTION_CAPTURE_TOLERANCE = 0.05


STILL_MARGIN = 4  # stillness kept on either side of a movement, in movement lengths


@dataclass
class IdentificationContext:
    """The per-motion arrays identification works on (one sweep, reused by every window).

    ``sweep.features[name]`` ``(T', f)``, ``sweep.jacobians[name]`` ``(T', f, nv)`` of the
    smoothed motion on the frames ``span`` (all of them, or the moving span), row 0 being
    frame ``sweep.first``;
    ``velocity`` the estimate; ``noise`` ``(draws, T, nv)`` filtered synthetic velocity noise,
    both over the whole motion.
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

    @property
    def span(self) -> tuple[int, int]:
        """The frames ``[start, stop)`` the sweep covers (windows must lie within them)."""
        return self.sweep.first, self.sweep.first + len(self.sweep.times)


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


@single_blas_thread
def moving_span(velocity: VelocityEstimate, settings: IdentificationSettings) -> tuple[int, int]:
    """The frames ``[start, stop)`` of the motion's movement, with up to :data:`STILL_MARGIN`
    times its length of stillness on either side: the fits need the settled values around it
    (with one length, the median target error of ``pd-reach`` grew from 5.5e-5 to 7.4e-5 m),
    and the statistics stand a few lengths of stillness (``scale``'s stack was the same after
    15 s of stillness, 7 lengths, not after 75 s).

    The movement runs from the first frame whose smoothed configuration x(t) is away from the
    initial one to the last frame away from the final one, *away* meaning by more than
    max(``noise_factor`` · σ_x · √nv, ``relative_threshold`` · the largest such distance),
    σ_x the smoothed coordinates' noise. The whole motion when nothing moves.
    """
    x = velocity.displacement
    n_frames = len(x)
    noise = settings.noise_factor * velocity.position_noise_std * np.sqrt(x.shape[1])
    from_start = np.linalg.norm(x - x[0], axis=1)
    from_end = np.linalg.norm(x - x[-1], axis=1)
    largest = max(float(from_start.max()), float(from_end.max()))
    threshold = max(noise, settings.relative_threshold * largest)
    away_start = np.flatnonzero(from_start > threshold)
    away_end = np.flatnonzero(from_end > threshold)
    if largest <= 0 or away_start.size == 0 or away_end.size == 0:
        return 0, n_frames
    first, last = int(away_start[0]), int(away_end[-1])
    if last < first:
        return 0, n_frames
    length = last - first + 1
    margin = STILL_MARGIN * length
    return max(0, first - margin), min(n_frames, last + 1 + margin)


def prepare_identification(
    motion: Motion,
    candidates: CandidateLibrary | None = None,
    settings: IdentificationSettings | None = None,
    moving_only: bool = False,
) -> IdentificationContext:
    """Velocity estimate and kinematics sweep of a motion, done once for any number of windows.

    ``moving_only``: sweep only the span where the robot moves (:func:`moving_span`), the
    frames :func:`~sotseq.identification.identify.identify_stack` identifies (100 k frames of
    a converged motion then cost their velocity estimate, not a sweep of them all).
    """
    settings = settings or IdentificationSettings()
    if settings.model not in TASK_MODELS and settings.model != AUTO_MODEL:
        known = sorted([*TASK_MODELS, AUTO_MODEL])
        raise SotseqError(f"unknown task model {settings.model!r}; known: {known}")
    if settings.family not in FAMILIES:
        raise SotseqError(f"unknown controller family {settings.family!r}; known: {FAMILIES}")
    robot = load_robot(motion.robot)
    library = candidates if candidates is not None else load_candidates(robot)
    velocity = estimate_velocity(robot, motion, settings.window, settings.noise_std)
    shoulders = [pair[0] for hand in library.arms if (pair := library.arm_joints(hand))]
    start, stop = moving_span(velocity, settings) if moving_only else (0, motion.n_frames)
    sweep = sweep_kinematics(
        robot, motion, library, q=velocity.q[start:stop], joints=shoulders, first=start
    )
    noise = _noise_velocities(robot, velocity, motion.n_frames, settings) / motion.dt
    return IdentificationContext(robot, library, motion, velocity, sweep, noise, settings)
