"""Human to robot: a recording's actions run as hand tasks on a robot (issue 16, item 2).

A human does not switch between exponentially converging stacks: each hand makes rest-to-rest
movements on minimum-jerk profiles (:mod:`sotseq.human.actions`). So a human's motion is
imitated movement by movement:

- each hand movement labelled ``punch``, ``reach``, ``lower`` or ``gesture`` becomes strokes of
  the robot's hand task (:class:`~sotseq.simulation.generators.StrokesEntry`) through via
  points of its path every :data:`VIA_STEP`, superposed minimum-jerk strokes (Flash & Henis):
  the movement keeps its own timing, its bell-shaped speed and, for a punch, its out and back
  without a stop; before its first movement the hand goes to where the human's starts (the
  guard), and between movements it rests;
- each via point is the human hand's position relative to its shoulder, in the body's
  heading frame at that instant, scaled by the ratio of arm lengths and put at the robot's
  shoulder in the robot's ground frame (:mod:`sotseq.imitation.bodies`); one farther than
  :data:`ACTION_REACH` of the robot's arm is clipped to it and reported;
- the robot's feet and CoM are held (contacts, balance); below the hands, the trunk is kept
  upright (the arm reaches before the trunk leans) and the posture regulariser keeps the
  rest of the body at the robot's stance; the strict-priority velocity stack runs it;
- the robot's joints keep within their velocity limits: the whole joint velocity is scaled
  down where it would not, and where that happened the movement is run again slower, by the
  :data:`SPEED_PERCENTILE` th percentile of the ratios of asked-for speed to limit (at most
  :data:`MAX_SLOWDOWN`): a human punches
  faster than Talos's arm turns. The report says by how much (``time_scale``);
- walking (the feet alternating support) and the arm swing in it are reported, not imitated,
  as are movements of a hand the robot's library has no candidate for.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sotseq.errors import ImitationError
from sotseq.human.actions import ActionReport, Movement, PointTrajectories
from sotseq.imitation.bodies import FEET, Body, measure_body, rotation_z
from sotseq.motion import Motion, make_motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import RobotModel, load_robot
from sotseq.simulation.controller import StackEntry
from sotseq.simulation.generators import (
    GeneratedSimulation,
    MinimumJerkController,
    Phase,
    StrokesEntry,
)
from sotseq.tasks import KinematicState

IMITATED_LABELS = ("punch", "reach", "lower", "gesture")
ACTION_REACH = 0.95  # of the robot's arm: a punch straightens the elbow to 90 % or more
HELD = ("com",)  # held with the feet: balance
UPRIGHT = "torso"  # kept upright below the hands: the arm reaches before the trunk leans
POSTURE_GAIN = 2.0  # [1/s] the regulariser pulling the rest of the body to the stance
CONSTRAINT_GAIN = 50.0  # [1/s]
RETURN_RATIO = 0.5  # a movement that ends within this of its farthest excursion came back
APPROACH = 1.0  # [s] at most, from the robot's stance to where the human's hand starts
MAX_SLOWDOWN = 2.0  # a human's movement run at most this many times slower
SPEED_PERCENTILE = 95  # of the speeds asked for: not the spikes of a near-straight arm
VIA_STEP = 0.05  # [s] between via points: a punch's 0.3 s stroke has six
SINGULAR = 0.05  # [m/rad] singular values dropped: a straight arm does not amplify noise


@dataclass(frozen=True)
class Stroke:
    """One minimum-jerk stroke of a hand: [t0, t0 + duration] [s], to ``target`` [m, world]."""

    t0: float
    duration: float
    target: np.ndarray
    clipped: float = 0.0


@dataclass(frozen=True)
class ImitatedMovement:
    """A human movement as run on the robot."""

    movement: Movement
    strokes: tuple[Stroke, ...]


@dataclass(frozen=True)
class ActionImitation:
    """The robot's motion, the movements it ran, and what it did not imitate (and why);
    ``time_scale`` ≥ 1 how much slower than the human it ran (the human's times × it)."""

    motion: Motion
    movements: tuple[ImitatedMovement, ...]
    not_imitated: tuple[dict[str, Any], ...]
    locomotion: tuple[tuple[float, float], ...]
    position_limited: np.ndarray = field(repr=False)
    library: CandidateLibrary = field(repr=False)
    time_scale: float = 1.0


def _stroke_points(local: np.ndarray) -> list[int]:
    """Frame offsets of a movement's stroke ends: the end, or the farthest point and the end
    when the hand came back (ended within RETURN_RATIO of its farthest excursion)."""
    distance = np.linalg.norm(local - local[0], axis=1)
    far = int(np.argmax(distance))
    if 0 < far < len(local) - 1 and distance[-1] <= RETURN_RATIO * distance[far]:
        return [far, len(local) - 1]
    return [len(local) - 1]


class _HandMap:
    """The human hand's position at a frame, put at the robot's shoulder (module doc)."""

    def __init__(self, trajectories: PointTrajectories, body: Body, hand: str) -> None:
        self.trajectories, self.body, self.hand = trajectories, body, hand
        self.ratio = body.arm_lengths[hand] / trajectories.arms[hand].length
        self.reach = ACTION_REACH * body.arm_lengths[hand]

    def point(self, k: int) -> tuple[np.ndarray, float]:
        """(world target [m], how far it was clipped [m]) of frame ``k``."""
        arm = self.trajectories.arms[self.hand]
        relative = self.trajectories.points[self.hand][k] - arm.shoulder[k]
        offset = rotation_z(float(self.trajectories.heading[k])).T @ relative * self.ratio
        distance = float(np.linalg.norm(offset))
        clipped = max(distance - self.reach, 0.0)
        if clipped > 0:
            offset *= self.reach / distance
        return self.body.ground.world(self.body.shoulders[self.hand] + offset), clipped


def _hand_strokes(
    movements: list[Movement], hand_map: _HandMap, dt: float
) -> tuple[list[Stroke], list[tuple[Stroke, ...]]]:
    """The strokes of one hand: to where the human's hand starts (over its first rest, at
    most :data:`APPROACH` s), then, for each movement, superposed strokes through its path
    every :data:`VIA_STEP` s, each over twice that, so that the reference follows the human
    hand's own timing, smoothed over a via step. Returns (all strokes, those of each
    movement)."""
    first = movements[0].start if movements else len(hand_map.trajectories.times) - 1
    target, clipped = hand_map.point(0)
    strokes = [Stroke(0.0, max(min(first * dt, APPROACH), dt), target, clipped)]
    per_movement = []
    step = max(round(VIA_STEP / dt), 1)
    for movement in movements:
        frames = list(range(movement.start + step, movement.stop - 1, step))
        own = []
        for k in [*frames, movement.stop - 1]:
            target, clipped = hand_map.point(k)
            t0 = max((k - step) * dt, strokes[-1].t0)  # starts in time order
            own.append(Stroke(t0, 2 * step * dt, target, clipped))
            strokes.append(own[-1])
        per_movement.append(tuple(own))
    return strokes, per_movement


def _movements_by_hand(
    actions: ActionReport, trajectories: PointTrajectories, body: Body, robot: str
) -> tuple[dict[str, list[Movement]], list[dict[str, Any]]]:
    """The movements to imitate, per hand, and those reported instead (with why)."""
    by_hand: dict[str, list[Movement]] = {}
    skipped: list[dict[str, Any]] = []
    for movement in actions.movements:
        hand = movement.effector
        if movement.label not in IMITATED_LABELS:
            if movement.label not in ("arm swing", "step"):  # walking: reported once, below
                skipped.append({"movement": _describe(movement), "reason": "not a hand action"})
            continue
        if hand not in body.library or hand not in body.arm_lengths:
            skipped.append({"movement": _describe(movement), "reason": f"{robot} has no {hand}"})
            continue
        if hand not in trajectories.arms:
            raise ImitationError(f"the recording names no shoulder and elbow for {hand}")
        by_hand.setdefault(hand, []).append(movement)
    skipped.extend(
        {
            "movement": f"walking {start:.2f}–{stop:.2f} s",
            "reason": "walking is reported, not imitated: the robot's feet stay as contacts",
        }
        for start, stop in actions.locomotion
    )
    return by_hand, skipped


def _run_strokes(
    library: CandidateLibrary,
    hand_strokes: dict[str, list[Stroke]],
    n_frames: int,
    dt: float,
    scale: float,
) -> tuple[MinimumJerkController, GeneratedSimulation]:
    """The robot through the hands' strokes ``scale`` times slower, from its stance: feet and
    CoM held, the hands, then the trunk upright and the posture (module doc)."""
    robot = library.robot
    state = KinematicState(robot).update(robot.stance)
    held = [
        StackEntry(library[n], CONSTRAINT_GAIN, library[n].feature(state), held=True)
        for n in (*FEET, *HELD)
    ]
    hands = [
        StrokesEntry(
            library[hand],
            np.array([s.target for s in strokes]),
            scale * np.array([s.t0 for s in strokes]),
            scale * np.array([s.duration for s in strokes]),
        )
        for hand, strokes in hand_strokes.items()
    ]
    below = [
        StackEntry(library[n], POSTURE_GAIN, library[n].feature(state))
        for n in (UPRIGHT, "posture")
        if n in library
    ]
    controller = MinimumJerkController(robot, threshold=SINGULAR, velocity_limits=True)
    phase = Phase(0.0, (*held, *hands, *below), "actions")
    duration = round(scale * (n_frames - 1)) * dt
    return controller, controller.simulate([phase], duration, dt, q0=robot.stance)


def imitate_actions(
    trajectories: PointTrajectories,
    actions: ActionReport,
    robot: str | RobotModel,
    candidates: CandidateLibrary | None = None,
    time_scale: float | None = None,
) -> ActionImitation:
    """Run the hand movements of ``actions`` (recognised on ``trajectories``) on ``robot``,
    ``time_scale`` times slower than the human (None: as slow as the robot's joint velocity
    limits need, up to :data:`MAX_SLOWDOWN`; see the module doc).

    Raises:
        ImitationError: the trajectories name no arm geometry for a hand that moved, or the
            robot's library lacks the feet, the CoM or the posture the imitation holds.
    """
    imitator = robot if isinstance(robot, RobotModel) else load_robot(robot)
    library = candidates or load_candidates(imitator)
    needed = [n for n in (*FEET, *HELD, "posture") if n not in library]
    if needed:
        raise ImitationError(
            f"imitating actions on {imitator.name!r} needs the candidates {', '.join(needed)}"
        )
    body = measure_body(library, imitator.stance)
    dt, n_frames = trajectories.dt, len(trajectories.times)
    by_hand, skipped = _movements_by_hand(actions, trajectories, body, imitator.name)
    imitated: list[ImitatedMovement] = []
    hand_strokes: dict[str, list[Stroke]] = {}
    for hand, movements in by_hand.items():
        strokes, per_movement = _hand_strokes(movements, _HandMap(trajectories, body, hand), dt)
        hand_strokes[hand] = strokes
        imitated.extend(
            ImitatedMovement(m, s) for m, s in zip(movements, per_movement, strict=True)
        )
    imitated.sort(key=lambda m: (m.movement.t_start, m.movement.effector))
    scale = 1.0 if time_scale is None else max(time_scale, 1.0)
    controller, simulation = _run_strokes(library, hand_strokes, n_frames, dt, scale)
    if time_scale is None:  # slower where the robot's joints asked for more than their limits
        asked = float(np.percentile(controller.speeds, SPEED_PERCENTILE))
        if asked > 1.0:
            scale = min(asked, MAX_SLOWDOWN)
            controller, simulation = _run_strokes(library, hand_strokes, n_frames, dt, scale)
    motion = make_motion(
        imitator,
        simulation.motion.q,
        dt=dt,
        contacts=FEET,
        truth={
            **(simulation.motion.truth or {}),
            "imitation_of": trajectories.source,
            "time_scale": scale,
        },
    )
    return ActionImitation(
        motion=motion,
        movements=tuple(imitated),
        not_imitated=tuple(skipped),
        locomotion=actions.locomotion,
        position_limited=simulation.saturated,
        library=library,
        time_scale=scale,
    )


def _describe(movement: Movement) -> str:
    return f"{movement.effector} {movement.label} {movement.t_start:.2f}–{movement.t_end:.2f} s"
