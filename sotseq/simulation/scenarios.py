"""Seeded scenario generators: motions of Talos from known stacks of tasks, with ground truth.

Scenarios (paper §III-B, §IV-B, §V-B):

``reach-no-task``
    Right-hand reach far enough that the chest moves and drags the left hand along; both feet
    and the centre of mass held. Truth: the right hand only.
``reach-task``
    The same reach (same seed: same target and gain) plus a left-hand task whose target is where
    the left hand ended in ``reach-no-task``. The two motions look alike;
    ``truth["left_hand_max_distance"]`` [m] says how much.
``scale``
    Left foot as support contact; CoM shifted over it (horizontal CoM task), the right foot
    moved relative to it (``feet_distance``), right hand, left hand, gaze: five tasks.
``boxing``
    A sequence of stack instances (guard, jabs, uppercuts, hook) drawn from the Markov chain
    :data:`BOXING_TRANSITIONS`, with random targets around nominal ones and random durations.

Motions from other controllers (:mod:`sotseq.simulation.generators`; issue 6), one segment of 3 s
each, whose truth records carry ``"model"`` and that model's parameters:

``pd-reach``
    Second-order stack: feet and CoM held (critically damped, ω = 20 1/s), right hand then left
    hand, each with k_p ∈ [16, 49] 1/s² and ζ ∈ [0.7, 1.3] (k_d = 2ζ√k_p).
``qp-right-hand``, ``qp-both-hands``, ``qp-hands-gaze-com``
    Weighted IK: feet as hard contacts; the hands, gaze and horizontal CoM (``com_xy``, moved
    2–4 cm forward, ±2 cm sideways) soft with weights in [1, 10] and gains in [2, 4] 1/s; the
    ``posture`` regulariser (weight 1e-3…1e-2, gain 1–2 1/s) toward the reference posture, from
    a start whose torso yaw and arms are offset by up to ±0.3 rad.
``minjerk-reach``
    The right-hand reach of ``reach-no-task`` on a minimum-jerk profile (t₀ ∈ [0.2, 0.5] s,
    D ∈ [1.0, 1.8] s, tracked with feed-forward), feet and CoM held.

Motions from a controller this project did not write, pink's weighted-QP differential IK
(:mod:`sotseq.simulation.pink_controller`; issue 13, needs the optional ``pin-pink`` and
``daqp``), on Talos or G1 (``robot="g1"``, standing with bent knees), one QP every 5 ms, soles as
pink's hard equality constraints, pink's default configuration and velocity limits, the
``posture`` regulariser (``PostureTask``, cost 10^U(−1.5, −1), i.e. weight 1e-3…1e-2, gain
1–2 1/s) toward the stance, from a start whose torso and arms are offset by up to ±0.3 rad; soft
tasks with cost² (weight) uniform in [1, 10] and gain λ (pink's α = λ·dt) in [1.5, 3] 1/s for
the hands, [1, 2] 1/s for the gaze and the CoM. Truth records carry ``"model": "weighted-qp"``
and pink's costs, weights and gains:

``pink-right-hand``, ``pink-both-hands``
    Position-only ``FrameTask`` (orientation cost 0) reaches forward at the hands' height
    (those of the ``qp-`` scenarios); the weighted QP leans the whole body over the ankles.
``pink-hands-gaze-com``
    Both hands reaching half as far, the gaze (a pink ``Task`` turning the head's axis towards
    a point 2 m ahead, ±0.4 m sideways, 0–0.3 m lower) and the 3-D centre of mass
    (``ComTask``: 2–4 cm forward, ±2 cm sideways, 0–3 cm down).
``pink-sequence``
    6–8 s of stacks in turn (1.5–2.5 s each, drawn from :data:`PINK_SEQUENCE_STACKS`, never the
    same twice running), each with new targets; labels name the stack's tasks.

Every draw is rejected and redrawn when a joint limit became active (the exponential model
would not hold), so generated motions respect joint limits (the weighted IK's velocity limits
too). Noise, when asked for, is Gaussian on the joint coordinates (not on the free-flyer root,
which a base estimator provides) and is added after the simulation; the truth is that of the
noiseless motion.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sotseq.errors import ScenarioError, UnknownScenarioError
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import RobotModel, load_robot
from sotseq.simulation.controller import Simulation, StackEntry, StackOfTasksController, StackPhase
from sotseq.simulation.generators import (
    HELD_FREQUENCY,
    AccelerationStackController,
    GeneratedSimulation,
    MinimumJerkController,
    MinimumJerkEntry,
    Phase,
    SecondOrderEntry,
    WeightedEntry,
    WeightedIKController,
    posture_regulariser,
)
from sotseq.simulation.pink_controller import PinkController, PinkEntry
from sotseq.tasks import KinematicState, PostureTask

logger = logging.getLogger(__name__)

DT = 0.005  # [s] 200 Hz, the rate of the paper's robot logs
CONTACT_GAIN = 50.0  # [1/s] gain of held constraints (contacts, held CoM)
DEFAULT_NOISE = 1e-3  # [rad] σ of "noisy" motions
MAX_ATTEMPTS = 25

BOXING_LABELS = (
    "guard",
    "left_jab",
    "right_jab",
    "left_uppercut",
    "right_uppercut",
    "hook",
)
BOXING_TRANSITIONS = np.array(
    [
        [0.00, 0.30, 0.30, 0.15, 0.15, 0.10],
        [0.40, 0.00, 0.30, 0.10, 0.10, 0.10],
        [0.40, 0.30, 0.00, 0.10, 0.10, 0.10],
        [0.50, 0.10, 0.20, 0.00, 0.10, 0.10],
        [0.50, 0.20, 0.10, 0.10, 0.00, 0.10],
        [0.60, 0.20, 0.10, 0.05, 0.05, 0.00],
    ]
)
BOXING_START = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])

# Boxing stance: elbows bent, arms slightly abducted (joint values [rad]; right side mirrored).
_STANCE = {"arm_{}_1_joint": -0.2, "arm_{}_2_joint": 0.3, "arm_{}_4_joint": -2.1}
# Nominal left-hand targets [m] of each punch (the right hand's are mirrored in y); the hook is
# thrown by the right hand across the body.
_JAB = np.array([0.58, 0.12, 1.20])
_UPPERCUT = np.array([0.45, 0.12, 1.32])
_HOOK_RIGHT = np.array([0.42, -0.05, 1.22])
_TARGET_JITTER = 0.025  # [m] uniform half-width around nominal targets


def _mirror(point: np.ndarray) -> np.ndarray:
    return np.array([point[0], -point[1], point[2]])


def add_joint_noise(motion: Motion, sigma: float, rng: np.random.Generator) -> Motion:
    """Gaussian noise σ [rad] on the joint coordinates (the root is left as it is)."""
    if not np.isfinite(sigma) or sigma < 0:
        raise ScenarioError(f"noise σ must be a finite number ≥ 0, got {sigma}")
    if sigma == 0:
        return motion
    robot = load_robot(motion.robot)
    q = motion.q.copy()
    q[:, robot.root_nq :] += rng.normal(0.0, sigma, size=q[:, robot.root_nq :].shape)
    truth = dict(motion.truth or {})
    truth["noise"] = sigma
    return replace(motion, q=q, truth=truth)


class _Bench:
    """Robot, candidates and controller shared by the generators."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.library: CandidateLibrary = load_candidates(robot)
        self.controller = StackOfTasksController(robot)
        self.second_order = AccelerationStackController(robot)
        self.weighted = WeightedIKController(robot)
        self.minimum_jerk = MinimumJerkController(robot)
        self.state = KinematicState(robot)
        self._pink: PinkController | None = None

    @property
    def pink(self) -> PinkController:
        """The pink controller, made (and pink imported) on first use."""
        if self._pink is None:
            self._pink = PinkController(self.robot)
        return self._pink

    def feature(self, name: str, q: np.ndarray) -> np.ndarray:
        return self.library[name].feature(self.state.update(q))

    def held(self, *names: str, q: np.ndarray) -> tuple[StackEntry, ...]:
        return tuple(
            StackEntry(self.library[n], CONTACT_GAIN, self.feature(n, q), held=True) for n in names
        )

    def task(self, name: str, gain: float, target: np.ndarray) -> StackEntry:
        return StackEntry(self.library[name], gain, np.asarray(target, dtype=float))

    def run(
        self,
        phases: list[StackPhase],
        duration: float,
        q0: np.ndarray,
        contacts: tuple[str, ...],
    ) -> Simulation | None:
        simulation = self.controller.simulate(phases, duration, DT, q0=q0, contacts=contacts)
        if simulation.saturated.any():
            logger.debug("draw rejected: a joint limit became active")
            return None
        return simulation


def _stance(robot: RobotModel) -> np.ndarray:
    q = robot.reference_posture.copy()
    model = robot.model
    for pattern, value in _STANCE.items():
        for side, sign in (("left", 1.0), ("right", -1.0)):
            joint = model.joints[model.getJointId(pattern.format(side))]
            q[joint.idx_q] = value if pattern.endswith("4_joint") else sign * value
    return q


_REACH = np.array([0.33, 0.0, 0.12])  # [m] nominal right-hand offset of a reach: forward, up
_REACH_JITTER = 0.04  # [m] uniform half-width around it


def _hand_target(
    bench: _Bench, hand: str, offset: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """A reach target [m]: the hand at the reference posture + ``offset`` ± _REACH_JITTER."""
    start = bench.feature(hand, bench.robot.reference_posture)
    return start + (offset + rng.uniform(-_REACH_JITTER, _REACH_JITTER, 3))


def _reach(bench: _Bench, rng: np.random.Generator) -> tuple[np.ndarray, float, float]:
    """Right-hand target [m], right-hand gain and left-hand gain [1/s] of a reach draw."""
    target = _hand_target(bench, "right_hand", _REACH, rng)
    return target, float(rng.uniform(2.0, 4.0)), float(rng.uniform(2.0, 4.0))


def _reach_phases(
    bench: _Bench, target: np.ndarray, gain: float, left: tuple[np.ndarray, float] | None
) -> list[StackPhase]:
    q0 = bench.robot.reference_posture
    entries = bench.held("left_foot", "right_foot", "com", q=q0)
    entries += (bench.task("right_hand", gain, target),)
    if left is not None:
        entries += (bench.task("left_hand", left[1], left[0]),)
    return [StackPhase(0.0, entries, "reach-task" if left else "reach-no-task")]


def _reach_pair(bench: _Bench, rng: np.random.Generator) -> tuple[Simulation, Simulation]:
    q0 = bench.robot.reference_posture
    contacts = ("left_foot", "right_foot")
    for _ in range(MAX_ATTEMPTS):
        target, gain, left_gain = _reach(bench, rng)
        no_task = bench.run(_reach_phases(bench, target, gain, None), 3.0, q0, contacts)
        if no_task is None:
            continue
        left_end = bench.feature("left_hand", no_task.motion.q[-1])
        task = bench.run(
            _reach_phases(bench, target, gain, (left_end, left_gain)), 3.0, q0, contacts
        )
        if task is None:
            continue
        state = KinematicState(bench.robot)
        left = bench.library["left_hand"]
        distance = max(
            float(np.linalg.norm(left.feature(state.update(a)) - left.feature(state.update(b))))
            for a, b in zip(no_task.motion.q, task.motion.q, strict=True)
        )
        for simulation in (no_task, task):
            assert simulation.motion.truth is not None
            simulation.motion.truth["left_hand_max_distance"] = distance
        return no_task, task
    raise ScenarioError(f"no reach draw within joint limits after {MAX_ATTEMPTS} attempts")


def reach_no_task(bench: _Bench, rng: np.random.Generator, duration: float | None) -> Simulation:
    return _reach_pair(bench, rng)[0]


def reach_task(bench: _Bench, rng: np.random.Generator, duration: float | None) -> Simulation:
    return _reach_pair(bench, rng)[1]


# scale test: (candidate, nominal offset of its target from the feature at half-sitting, uniform
# jitter half-width); the gaze target is a point [m] in the world instead.
_SCALE_TASKS = (
    ("com_xy", np.array([-0.006, 0.074]), 0.01),  # CoM over the left (support) foot
    ("feet_distance", np.array([0.05, -0.04, 0.05]), 0.015),  # right foot up and out
    ("right_hand", np.array([0.20, -0.03, 0.03]), 0.03),
    ("left_hand", np.array([0.03, 0.10, 0.12]), 0.03),
)
_SCALE_GAZE = (np.array([2.0, 0.0, 1.0]), np.array([0.0, 0.6, 0.3]))  # centre, half-widths


def scale(bench: _Bench, rng: np.random.Generator, duration: float | None) -> Simulation:
    q0 = bench.robot.reference_posture
    for _ in range(MAX_ATTEMPTS):
        tasks = [
            bench.task(
                name,
                rng.uniform(2.0, 4.0),
                bench.feature(name, q0) + offset + rng.uniform(-jitter, jitter, offset.shape),
            )
            for name, offset, jitter in _SCALE_TASKS
        ]
        centre, half = _SCALE_GAZE
        tasks.append(
            bench.task("gaze", rng.uniform(2.0, 4.0), centre + half * rng.uniform(-1, 1, 3))
        )
        entries = (*bench.held("left_foot", q=q0), *tasks)
        simulation = bench.run(
            [StackPhase(0.0, entries, "scale")], duration or 3.0, q0, ("left_foot",)
        )
        if simulation is not None:
            return simulation
    raise ScenarioError(f"no scale draw within joint limits after {MAX_ATTEMPTS} attempts")


def _boxing_targets(
    label: str, rng: np.random.Generator, guard: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """(right-hand, left-hand) targets [m] of one instance."""
    jitter = lambda: rng.uniform(-_TARGET_JITTER, _TARGET_JITTER, 3)  # noqa: E731
    right, left = guard
    if label == "left_jab":
        left = _JAB + jitter()
    elif label == "right_jab":
        right = _mirror(_JAB) + jitter()
    elif label == "left_uppercut":
        left = _UPPERCUT + jitter()
    elif label == "right_uppercut":
        right = _mirror(_UPPERCUT) + jitter()
    elif label == "hook":
        right = _HOOK_RIGHT + jitter()
    return right, left


def boxing(bench: _Bench, rng: np.random.Generator, duration: float | None) -> Simulation:
    duration = round((duration or float(rng.uniform(6.0, 10.0))) / DT) * DT
    q0 = _stance(bench.robot)
    guard = (bench.feature("right_hand", q0), bench.feature("left_hand", q0))
    held = bench.held("left_foot", "right_foot", "com", q=q0)
    # the label sequence and timing are drawn once, so that redrawing the targets of a draw
    # that hit a joint limit leaves the chain's statistics untouched
    labels, starts = [], []
    t, state = 0.0, int(rng.choice(len(BOXING_LABELS), p=BOXING_START))
    while t < duration - 0.3:
        labels.append(BOXING_LABELS[state])
        starts.append(round(t / DT) * DT)
        t += float(rng.uniform(0.6, 1.0))
        state = int(rng.choice(len(BOXING_LABELS), p=BOXING_TRANSITIONS[state]))
    for _ in range(MAX_ATTEMPTS):
        phases = []
        for label, start in zip(labels, starts, strict=True):
            right, left = _boxing_targets(label, rng, guard)
            gains = rng.uniform(5.0, 8.0, 2)
            entries = (
                *held,
                bench.task("right_hand", gains[0], right),
                bench.task("left_hand", gains[1], left),
            )
            phases.append(StackPhase(start, entries, label))
        simulation = bench.run(phases, duration, q0, ("left_foot", "right_foot"))
        if simulation is not None:
            assert simulation.motion.truth is not None
            simulation.motion.truth["labels"] = list(BOXING_LABELS)
            simulation.motion.truth["transitions"] = BOXING_TRANSITIONS.tolist()
            return simulation
    raise ScenarioError(f"no boxing draw within joint limits after {MAX_ATTEMPTS} attempts")


# --------------------------------------------------------------------------- other controllers
# Motions the recogniser's model (first-order strict priorities) does not describe exactly
# (issue 6): second-order stack, weighted IK, minimum-jerk tracking. Each is one segment.

# Reaching up pitches the torso back to its limit (torso_2 ≥ -0.26 rad) once both hands, or a
# second-order overshoot, are involved, so these scenarios reach forward at the hands' height.
_LEVEL_RIGHT_REACH = np.array([0.30, 0.0, -0.05])  # [m]
_LEVEL_LEFT_REACH = np.array([0.15, 0.05, -0.05])  # [m]
# joints the weighted-IK scenarios start away from the reference posture, so that the posture
# regulariser has something visible to do (not the torso pitch: the reaches need its range)
_PERTURBED_JOINTS = (
    "torso_1_joint",
    *(f"arm_{side}_{i}_joint" for side in ("left", "right") for i in (1, 2, 3, 4)),
)
_PERTURBATION = 0.3  # [rad] uniform half-width of the start offsets
_PERTURBATION_MARGIN = 0.05  # [rad] kept between a perturbed joint and its limits


def _accepted(simulation: GeneratedSimulation) -> GeneratedSimulation | None:
    """The simulation, or None (redraw) if a joint position or velocity limit became active."""
    if simulation.saturated.any() or simulation.velocity_saturated.any():
        logger.debug("draw rejected: a joint limit became active")
        return None
    return simulation


def _record_null_space_damping(simulation: GeneratedSimulation, damping: float) -> None:
    """The second-order stack's last level, q̈ = −k_v q̇ in what the tasks leave free (TSID's
    low-priority damping), is a joint-space regulariser: the truth lists it as the posture
    regulariser it is (k_p = 0, no reference), what a recogniser should report."""
    truth = simulation.motion.truth
    assert truth is not None
    tasks = truth["segments"][0]["tasks"]
    tasks.append(
        {
            "name": "posture",
            "kind": "posture",
            "frame": None,
            "target": None,
            "gain": 0.0,
            "priority": len(tasks),
            "held": False,
            "model": "regulariser",
            "kp": 0.0,
            "kd": float(damping),
        }
    )


def pd_reach(
    bench: _Bench, rng: np.random.Generator, duration: float | None
) -> GeneratedSimulation:
    """Second-order stack: feet and CoM held (ω = HELD_FREQUENCY), right then left hand.

    Each hand has k_p ∈ [16, 49] 1/s² (ω ∈ [4, 7] 1/s) and ζ ∈ [0.7, 1.3], k_d = 2ζ√k_p.
    """
    q0 = bench.robot.reference_posture
    held = tuple(
        SecondOrderEntry.critically_damped(bench.library[n], HELD_FREQUENCY, held=True)
        for n in ("left_foot", "right_foot", "com")
    )
    for _ in range(MAX_ATTEMPTS):
        hands = []
        for name, target in (
            ("right_hand", _hand_target(bench, "right_hand", _LEVEL_RIGHT_REACH, rng)),
            ("left_hand", _hand_target(bench, "left_hand", _LEVEL_LEFT_REACH, rng)),
        ):
            kp, zeta = float(rng.uniform(16.0, 49.0)), float(rng.uniform(0.7, 1.3))
            hands.append(SecondOrderEntry(bench.library[name], kp, 2 * zeta * np.sqrt(kp), target))
        phases = [Phase(0.0, (*held, *hands), "pd-reach")]
        simulation = _accepted(
            bench.second_order.simulate(
                phases, duration or 3.0, DT, q0=q0, contacts=("left_foot", "right_foot")
            )
        )
        if simulation is not None:
            _record_null_space_damping(simulation, bench.second_order.null_space_damping)
            return simulation
    raise ScenarioError(f"no pd-reach draw within joint limits after {MAX_ATTEMPTS} attempts")


def _perturbed_start(bench: _Bench, rng: np.random.Generator) -> np.ndarray:
    """The reference posture with _PERTURBED_JOINTS offset by up to ±_PERTURBATION [rad]."""
    q = bench.robot.reference_posture.copy()
    model = bench.robot.model
    for name in _PERTURBED_JOINTS:
        i = model.joints[model.getJointId(name)].idx_q
        low = model.lowerPositionLimit[i] + _PERTURBATION_MARGIN
        high = model.upperPositionLimit[i] - _PERTURBATION_MARGIN
        q[i] = np.clip(q[i] + rng.uniform(-_PERTURBATION, _PERTURBATION), low, high)
    return q


def _weighted_target(
    bench: _Bench, name: str, q0: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    if name == "right_hand":
        return _hand_target(bench, "right_hand", _LEVEL_RIGHT_REACH, rng)
    if name == "left_hand":
        return _hand_target(bench, "left_hand", _LEVEL_LEFT_REACH, rng)
    if name == "gaze":
        centre, half = _SCALE_GAZE
        return centre + half * rng.uniform(-1, 1, 3)
    if name == "com_xy":
        # 2–4 cm forward (the way the reaching hands lean the body; backward, the tasks fight
        # and the joints run into their limits), ±2 cm sideways; the height is not a task
        shift = np.array([rng.uniform(0.02, 0.04), rng.uniform(-0.02, 0.02)])
        return bench.feature("com_xy", q0) + shift
    raise ScenarioError(f"no weighted-IK target draw for {name!r}")


def _weighted(
    names: tuple[str, ...], label: str
) -> Callable[[_Bench, np.random.Generator, float | None], GeneratedSimulation]:
    """A weighted-IK scenario: feet as hard contacts, ``names`` soft, the posture regulariser.

    Soft tasks: weight w ∈ [1, 10], gain λ ∈ [2, 4] 1/s; posture: w_p log-uniform in
    [1e-3, 1e-2], λ_p ∈ [1, 2] 1/s toward the reference posture, from a start with the torso
    and arms perturbed (:func:`_perturbed_start`).
    """

    def scenario(
        bench: _Bench, rng: np.random.Generator, duration: float | None
    ) -> GeneratedSimulation:
        contacts = ("left_foot", "right_foot")
        held = tuple(WeightedEntry(bench.library[n], CONTACT_GAIN, held=True) for n in contacts)
        for _ in range(MAX_ATTEMPTS):
            q0 = _perturbed_start(bench, rng)
            tasks = tuple(
                WeightedEntry(
                    bench.library[name],
                    gain=float(rng.uniform(2.0, 4.0)),
                    weight=float(rng.uniform(1.0, 10.0)),
                    target=_weighted_target(bench, name, q0, rng),
                )
                for name in names
            )
            posture = posture_regulariser(
                bench.library["posture"],
                gain=float(rng.uniform(1.0, 2.0)),
                weight=float(10 ** rng.uniform(-3.0, -2.0)),
            )
            phases = [Phase(0.0, (*held, *tasks, posture), label)]
            simulation = _accepted(
                bench.weighted.simulate(phases, duration or 3.0, DT, q0=q0, contacts=contacts)
            )
            if simulation is not None:
                return simulation
        raise ScenarioError(f"no {label} draw within joint limits after {MAX_ATTEMPTS} attempts")

    scenario.__doc__ = f"{label}: weighted IK of {', '.join(names)} and the posture."
    return scenario


def minjerk_reach(
    bench: _Bench, rng: np.random.Generator, duration: float | None
) -> GeneratedSimulation:
    """Right hand on a minimum-jerk profile (t₀ ∈ [0.2, 0.5] s, D ∈ [1.0, 1.8] s), feet+CoM held."""
    q0 = bench.robot.reference_posture
    held = bench.held("left_foot", "right_foot", "com", q=q0)
    for _ in range(MAX_ATTEMPTS):
        target = _hand_target(bench, "right_hand", _REACH, rng)
        t0, length = float(rng.uniform(0.2, 0.5)), float(rng.uniform(1.0, 1.8))
        reach = MinimumJerkEntry(bench.library["right_hand"], target, t0, length)
        simulation = _accepted(
            bench.minimum_jerk.simulate(
                [Phase(0.0, (*held, reach), "minjerk-reach")],
                duration or 3.0,
                DT,
                q0=q0,
                contacts=("left_foot", "right_foot"),
            )
        )
        if simulation is not None:
            return simulation
    raise ScenarioError(f"no minjerk-reach draw within joint limits after {MAX_ATTEMPTS} attempts")


# --------------------------------------------------------------------------- pink (issue 13)
# A peer controller the project did not write: pink's weighted-QP IK. Geometry per robot, so
# that the same scenarios run on Talos and on G1.


@dataclass(frozen=True)
class _PinkGeometry:
    """Where a robot's pink scenarios start and reach.

    The start before its perturbation, and the posture regulariser's reference, is the robot's
    stance (:attr:`RobotModel.stance`).

    Attributes:
        right_reach, left_reach: [m] nominal hand offsets from the hands at the stance.
        jitter: [m] uniform half-width around them.
        perturbed: joints offset by up to ±_PERTURBATION at the start.
    """

    right_reach: np.ndarray
    left_reach: np.ndarray
    jitter: float
    perturbed: tuple[str, ...]


_G1_ARMS = tuple(
    f"{side}_{joint}_joint"
    for side in ("left", "right")
    for joint in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")
)
_PINK_GEOMETRY = {
    "talos": _PinkGeometry(_LEVEL_RIGHT_REACH, _LEVEL_LEFT_REACH, _REACH_JITTER, _PERTURBED_JOINTS),
    "g1": _PinkGeometry(
        np.array([0.12, 0.0, 0.05]),
        np.array([0.08, 0.03, 0.05]),
        0.03,
        ("waist_yaw_joint", *_G1_ARMS),
    ),
}
PINK_ROBOTS = tuple(_PINK_GEOMETRY)
# [m] the gaze target: distance along the head's axis at the start, offset centre, half-widths
_PINK_GAZE = (2.0, np.array([0.0, 0.0, -0.15]), np.array([0.0, 0.4, 0.15]))
# [1/s] uniform ranges of the soft tasks' λ: the head turns slower (Talos: 1 rad/s at most)
_PINK_GAINS = {
    "right_hand": (1.5, 3.0),
    "left_hand": (1.5, 3.0),
    "com": (1.0, 2.0),
    "gaze": (1.0, 2.0),
}
PINK_SEQUENCE_STACKS = (
    ("right_hand",),
    ("left_hand",),
    ("right_hand", "left_hand"),
    ("right_hand", "gaze"),
    ("left_hand", "gaze", "com"),
    ("right_hand", "left_hand", "gaze", "com"),
)


def _pink_stance(bench: _Bench) -> np.ndarray:
    return bench.robot.stance.copy()


def _pink_start(bench: _Bench, rng: np.random.Generator) -> np.ndarray:
    """The stance with the geometry's perturbed joints offset by up to ±_PERTURBATION [rad]."""
    q = _pink_stance(bench)
    model = bench.robot.model
    for name in _PINK_GEOMETRY[bench.robot.name].perturbed:
        i = model.joints[model.getJointId(name)].idx_q
        low = model.lowerPositionLimit[i] + _PERTURBATION_MARGIN
        high = model.upperPositionLimit[i] - _PERTURBATION_MARGIN
        q[i] = np.clip(q[i] + rng.uniform(-_PERTURBATION, _PERTURBATION), low, high)
    return q


def _pink_target(
    bench: _Bench, name: str, q0: np.ndarray, rng: np.random.Generator, balanced: bool
) -> np.ndarray:
    """A target of candidate ``name`` [m] for a pink scenario starting at ``q0``.

    Without a CoM task the weighted QP reaches by leaning the whole body over the ankles (the
    CoM goes ~25 cm forward on Talos); with one (``balanced``) the torso pitches back instead,
    so the hands reach half as far and the CoM goes 2–4 cm forward, 0–3 cm down.
    """
    geometry = _PINK_GEOMETRY[bench.robot.name]
    stance = _pink_stance(bench)
    if name in ("right_hand", "left_hand"):
        offset = geometry.right_reach if name == "right_hand" else geometry.left_reach
        jitter = rng.uniform(-geometry.jitter, geometry.jitter, 3)
        return bench.feature(name, stance) + (0.5 if balanced else 1.0) * offset + jitter
    if name == "gaze":
        # a point 2 m along the head's axis at the start, shifted: the start's torso yaw and
        # the target's offset add up to what the head has to turn
        placement = bench.state.update(q0).data.oMf[bench.robot.frame_id("gaze")]
        distance, centre, half = _PINK_GAZE
        return (
            placement.translation
            + distance * placement.rotation[:, 0]
            + centre
            + half * rng.uniform(-1, 1, 3)
        )
    if name == "com":
        shift = [rng.uniform(0.02, 0.04), rng.uniform(-0.02, 0.02), rng.uniform(-0.03, 0.0)]
        return bench.feature("com", q0) + np.array(shift)
    raise ScenarioError(f"no pink target draw for {name!r}")


def _pink_tasks(
    bench: _Bench, names: tuple[str, ...], q0: np.ndarray, rng: np.random.Generator
) -> tuple[PinkEntry, ...]:
    """Soft tasks: gain λ uniform in _PINK_GAINS, weight cost² uniform in [1, 10]."""
    return tuple(
        PinkEntry(
            bench.library[name],
            gain=float(rng.uniform(*_PINK_GAINS[name])),
            cost=float(np.sqrt(rng.uniform(1.0, 10.0))),
            target=_pink_target(bench, name, q0, rng, balanced="com" in names),
        )
        for name in names
    )


def _pink_fixed(bench: _Bench, rng: np.random.Generator) -> tuple[PinkEntry, ...]:
    """The soles (hard constraints, held) and the posture regulariser toward the stance."""
    soles = tuple(PinkEntry(bench.library[n], CONTACT_GAIN, held=True) for n in _PINK_CONTACTS)
    posture = bench.library["posture"]
    if not isinstance(posture, PostureTask):
        raise ScenarioError(f"the candidate 'posture' of {bench.robot.name} is not a posture task")
    regulariser = PinkEntry(
        posture,
        gain=float(rng.uniform(1.0, 2.0)),
        cost=float(10 ** rng.uniform(-1.5, -1.0)),
        target=_pink_stance(bench)[posture.idx_q],
    )
    return (*soles, regulariser)


_PINK_CONTACTS = ("left_foot", "right_foot")


def _pink_run(
    bench: _Bench, phases: list[Phase], duration: float, q0: np.ndarray
) -> GeneratedSimulation | None:
    return _accepted(bench.pink.simulate(phases, duration, DT, q0=q0, contacts=_PINK_CONTACTS))


def _pink(
    names: tuple[str, ...], label: str
) -> Callable[[_Bench, np.random.Generator, float | None], GeneratedSimulation]:
    """A pink scenario: soles as hard constraints, ``names`` soft, the posture regulariser."""

    def scenario(
        bench: _Bench, rng: np.random.Generator, duration: float | None
    ) -> GeneratedSimulation:
        for _ in range(MAX_ATTEMPTS):
            q0 = _pink_start(bench, rng)
            tasks = _pink_tasks(bench, names, q0, rng)
            soles_and_posture = _pink_fixed(bench, rng)
            entries: tuple[Any, ...] = (*soles_and_posture[:-1], *tasks, soles_and_posture[-1])
            simulation = _pink_run(bench, [Phase(0.0, entries, label)], duration or 3.0, q0)
            if simulation is not None:
                return simulation
        raise ScenarioError(f"no {label} draw within joint limits after {MAX_ATTEMPTS} attempts")

    scenario.__doc__ = f"{label}: pink's weighted QP of {', '.join(names)} and the posture."
    return scenario


def pink_sequence(
    bench: _Bench, rng: np.random.Generator, duration: float | None
) -> GeneratedSimulation:
    """Stacks of :data:`PINK_SEQUENCE_STACKS` in turn under pink, 1.5–2.5 s each, 6–8 s in all."""
    duration = round((duration or float(rng.uniform(6.0, 8.0))) / DT) * DT
    # the stacks and their timing are drawn once; a draw hitting a limit redraws the targets
    stacks: list[tuple[str, ...]] = []
    starts: list[float] = []
    t, previous = 0.0, -1
    while t < duration - 0.5:
        choice = int(rng.choice([i for i in range(len(PINK_SEQUENCE_STACKS)) if i != previous]))
        stacks.append(PINK_SEQUENCE_STACKS[choice])
        starts.append(round(t / DT) * DT)
        t += float(rng.uniform(1.5, 2.5))
        previous = choice
    for _ in range(MAX_ATTEMPTS):
        q0 = _pink_start(bench, rng)
        fixed = _pink_fixed(bench, rng)
        phases = []
        for names, start in zip(stacks, starts, strict=True):
            entries: tuple[Any, ...] = (*fixed[:-1], *_pink_tasks(bench, names, q0, rng), fixed[-1])
            phases.append(Phase(start, entries, "+".join(names)))
        simulation = _pink_run(bench, phases, duration, q0)
        if simulation is not None:
            return simulation
    raise ScenarioError(f"no pink-sequence draw within joint limits after {MAX_ATTEMPTS} attempts")


AnySimulation = Simulation | GeneratedSimulation
Generator = Callable[[_Bench, np.random.Generator, "float | None"], AnySimulation]

SCENARIOS: dict[str, Generator] = {
    "reach-no-task": reach_no_task,
    "reach-task": reach_task,
    "scale": scale,
    "boxing": boxing,
    "pd-reach": pd_reach,
    "qp-right-hand": _weighted(("right_hand",), "qp-right-hand"),
    "qp-both-hands": _weighted(("right_hand", "left_hand"), "qp-both-hands"),
    "qp-hands-gaze-com": _weighted(
        ("right_hand", "left_hand", "gaze", "com_xy"), "qp-hands-gaze-com"
    ),
    "minjerk-reach": minjerk_reach,
    "pink-right-hand": _pink(("right_hand",), "pink-right-hand"),
    "pink-both-hands": _pink(("right_hand", "left_hand"), "pink-both-hands"),
    "pink-hands-gaze-com": _pink(("right_hand", "left_hand", "gaze", "com"), "pink-hands-gaze-com"),
    "pink-sequence": pink_sequence,
}
# scenarios that run on other robots than Talos
SCENARIO_ROBOTS = {name: PINK_ROBOTS for name in SCENARIOS if name.startswith("pink-")}


def generate(
    scenario: str,
    seed: int = 0,
    noise: float = 0.0,
    robot: str = "talos",
    duration: float | None = None,
) -> AnySimulation:
    """One seeded instance of ``scenario``, with Gaussian joint noise σ = ``noise`` [rad].

    ``duration`` [s] overrides the scenario's (reach: fixed 3 s; boxing: uniform 6–10 s).
    ``robot`` is ``talos``, or for the pink scenarios also ``g1`` (:data:`SCENARIO_ROBOTS`).

    Raises:
        OptionalDependencyError: a pink scenario without pin-pink or its QP solver installed.
    """
    if scenario not in SCENARIOS:
        raise UnknownScenarioError(scenario, SCENARIOS)
    robots = SCENARIO_ROBOTS.get(scenario, ("talos",))
    if robot not in robots:
        where = "talos only" if robots == ("talos",) else " and ".join(robots)
        raise ScenarioError(f"scenario {scenario!r} is defined for {where}, got {robot!r}")
    if duration is not None and not duration > 0:
        raise ScenarioError(f"duration must be > 0 s, got {duration}")
    rng = np.random.default_rng(seed)
    simulation = SCENARIOS[scenario](_bench(robot), rng, duration)
    truth = simulation.motion.truth
    assert truth is not None
    truth.update({"scenario": scenario, "seed": seed})
    noisy_rng = np.random.default_rng([seed, 1])
    return replace(simulation, motion=add_joint_noise(simulation.motion, noise, noisy_rng))


_BENCHES: dict[str, _Bench] = {}


def _bench(robot: str) -> _Bench:
    if robot not in _BENCHES:
        _BENCHES[robot] = _Bench(load_robot(robot))
    return _BENCHES[robot]
