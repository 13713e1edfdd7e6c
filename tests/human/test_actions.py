"""Actions of human motions (``sotseq.human.actions``): movements, their fits and their labels.

References are independent of the code under test: trajectories are synthesised with the
closed-form minimum-jerk polynomial 10τ³ − 15τ⁴ + 6τ⁵ (not the code's four-stage profile),
quarter circles with a known arc length, speed signals whose rest minima are placed by
construction, and real motion-capture clips whose content is documented in their folder's
``README.md`` and ``labels.json`` (``$SOTSEQ_MOCAP``, or ``../shared/data/mocap`` beside the
checkout): 5 left punches, 5 right punches, a raised hand, walks, and hard negatives.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable

import numpy as np
import pytest
from conftest import MOCAP

from sotseq.errors import SotseqError
from sotseq.human.actions import (
    ACTIONS_SCHEMA,
    FEET,
    ActionReport,
    ActionSettings,
    Arm,
    PointTrajectories,
    actions_to_json,
    find_steps,
    fit_points,
    gait_intervals,
    movement_windows,
    recognise_actions,
    trajectories_from_context,
    trajectories_from_recording,
)
from sotseq.human.bvh import Recording, read_bvh
from sotseq.human.evaluation import read_labels, score_clip
from sotseq.human.retarget import Retargeting, choose_skeleton_map, retarget
from sotseq.identification import prepare_identification
from sotseq.identification.task_models import MinimumJerkModel, MinimumJerkPathModel
from sotseq.robots.model import load_robot

DT = 0.01  # [s] 100 Hz for the synthetic trajectories


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """The closed-form minimum-jerk progress 10τ³ − 15τ⁴ + 6τ⁵, at rest outside [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def out_and_back(t: np.ndarray, t0: float, duration: float) -> np.ndarray:
    """0 → 1 → 0 in ``duration`` [s] from ``t0``: two minimum-jerk halves, two speed bells."""
    half = duration / 2
    return np.where(
        t < t0 + half, minimum_jerk((t - t0) / half), 1.0 - minimum_jerk((t - t0 - half) / half)
    )


# --- minimum jerk along a curved path -------------------------------------------------------

RADIUS = 0.5  # [m]


def quarter_circle() -> tuple[np.ndarray, np.ndarray]:
    """0.2 s rest, a quarter circle in 0.8 s with polynomial minimum-jerk timing, 0.2 s rest.

    The circle lies in a plane tilted about x, so no coordinate is special.
    """
    t = np.arange(121) * DT
    angle = np.pi / 2 * minimum_jerk((t - 0.2) / 0.8)
    e1, e2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, np.cos(0.5), np.sin(0.5)])
    centre = np.array([0.1, -0.2, 1.0])
    positions = centre + RADIUS * (np.outer(np.cos(angle), e1) + np.outer(np.sin(angle), e2))
    return t, positions


def test_path_model_fits_a_curved_minimum_jerk_reach():
    t, positions = quarter_circle()
    model = MinimumJerkPathModel()
    fit = model.fit(t, positions)
    assert fit.r2 >= 0.999
    assert fit.details["path_length"] == pytest.approx(np.pi * RADIUS / 2, rel=0.01)
    # the polynomial is symmetric about the middle of its movement, 0.6 s
    middle = fit.details["t0"] + fit.details["t1"] + fit.details["t2"] / 2
    assert middle == pytest.approx(0.6, abs=0.01)
    predicted = model.predict_along(fit, t, positions)
    assert np.max(np.linalg.norm(predicted - positions, axis=1)) < 0.005
    straight = MinimumJerkModel().fit(t, positions)
    assert straight.r2 < fit.r2 - 0.01, (straight.r2, fit.r2)


def test_path_model_progress_r2_drops_for_an_out_and_back_stroke():
    t = np.arange(121) * DT
    direction = np.array([0.6, 0.0, 0.8])
    single = np.outer(0.3 * minimum_jerk((t - 0.2) / 0.8), direction)
    stroke = np.outer(0.3 * out_and_back(t, 0.2, 0.8), direction)
    model = MinimumJerkPathModel()
    reach_fit, stroke_fit = model.fit(t, single), model.fit(t, stroke)
    assert reach_fit.details["r2_progress"] > 0.999
    assert stroke_fit.details["path_length"] == pytest.approx(0.6, rel=0.01)
    assert stroke_fit.details["r2_progress"] < reach_fit.details["r2_progress"] - 0.01
    assert stroke_fit.details["r2_progress"] < 0.99


# --- movement windows -----------------------------------------------------------------------

SPEED_T = np.arange(201) * DT  # 2 s


def bump(centre: float, height: float = 1.0, width: float = 0.08) -> np.ndarray:
    return height * np.exp(-0.5 * ((SPEED_T - centre) / width) ** 2)


def rest_floor(minima: list[float]) -> np.ndarray:
    """A small rest speed with kinks (strict minima) at ``minima`` [s]: 0.2 m/s² away."""
    return 0.2 * np.min(np.abs(SPEED_T[:, None] - np.array(minima)), axis=1)


def test_two_bumps_give_two_rest_to_rest_windows():
    speed = rest_floor([0.2, 1.0, 1.8]) + bump(0.5) + bump(1.5)
    windows = movement_windows(speed, DT, ActionSettings())
    assert len(windows) == 2, windows
    (a0, b0), (a1, b1) = windows
    assert a0 <= 50 < b0 and a1 <= 150 < b1  # each covers its peak
    assert a0 == 20 and a1 == 100  # starts at the rest minimum
    assert abs((b0 - 1) - 100) <= 1 and abs((b1 - 1) - 180) <= 1  # ends near it


def test_isolated_window_ends_at_its_rest_minimum():
    speed = rest_floor([0.2, 0.8]) + bump(0.5)
    assert int(np.argmin(speed[:50])) == 20 and 50 + int(np.argmin(speed[50:100])) == 80
    assert movement_windows(speed, DT, ActionSettings()) == [(20, 81)]


def test_bump_below_the_speed_floor_is_no_movement():
    settings = ActionSettings()
    assert movement_windows(bump(1.0, height=0.8 * settings.speed_floor), DT, settings) == []
    assert movement_windows(np.zeros(50), DT, settings) == []
    assert movement_windows(np.zeros(0), DT, settings) == []


def test_too_short_blip_is_no_movement():
    settings = ActionSettings()
    blip = np.zeros(201)
    blip[100:104] = [0.5, 1.0, 1.0, 0.5]  # rest to rest in 0.06 s < min_duration
    assert movement_windows(blip, DT, settings) == []
    held = np.zeros(201)
    held[100:130] = 1.0  # the same speed held for 0.3 s is a movement
    assert len(movement_windows(held, DT, settings)) == 1


# --- synthetic bodies -----------------------------------------------------------------------

REST = {  # heading frame, relative to the root [m]: standing, arms down
    "right_hand": np.array([0.0, -0.25, -0.35]),
    "left_hand": np.array([0.0, 0.25, -0.35]),
    "right_foot": np.array([0.0, -0.1, -0.9]),
    "left_foot": np.array([0.0, 0.1, -0.9]),
}
SHOULDER = {"right_hand": np.array([0.0, -0.25, 0.25]), "left_hand": np.array([0.0, 0.25, 0.25])}
ARM = 0.6  # [m] the hands at REST hang straight below the shoulders
GUARD = SHOULDER["left_hand"] + [0.15, 0.0, -0.12]  # a boxer's guard: 0.19 m, the elbow bent
JAB = SHOULDER["left_hand"] + [0.57, 0.0, 0.0]  # the arm extended forward: 0.57 m
Local = Callable[[np.ndarray], np.ndarray]


def _world(local: np.ndarray, origin: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return origin + np.column_stack(
        [c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1], local[:, 2]]
    )


def body(
    moves: dict[str, Local],
    duration: float,
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
    heading: float | np.ndarray = 0.0,
    with_rest: bool = True,
    feet: dict[str, Local] | None = None,
    origin: Local | None = None,
    with_arms: bool = True,
) -> PointTrajectories:
    """A body at 100 Hz whose points follow ``moves`` (time → heading-frame positions), the
    others at rest; the root travels at ``velocity`` [m/s] (or follows ``origin``, time →
    world position) and faces ``heading`` [rad]; ``feet`` gives feet in the world instead."""
    t = np.arange(round(duration / DT) + 1) * DT
    root = origin(t) if origin else np.array([0.3, -0.4, 1.0]) + np.outer(t, velocity)
    yaw = np.broadcast_to(np.asarray(heading, dtype=float), t.shape).copy()
    points = {}
    for name, rest in REST.items():
        local = moves[name](t) if name in moves else np.tile(rest, (len(t), 1))
        points[name] = _world(local, root, yaw)
    points.update({name: foot(t) for name, foot in (feet or {}).items()})
    rest = {n: REST[n] for n in ("right_hand", "left_hand")} if with_rest else {}
    arms = (
        {h: Arm(_world(np.tile(p, (len(t), 1)), root, yaw), ARM) for h, p in SHOULDER.items()}
        if with_arms
        else {}
    )
    return PointTrajectories(
        times=t, points=points, origin=root, heading=yaw, rest=rest, source="synthetic", arms=arms
    )


RAISE = np.array([0.2, 0.0, 0.4])  # [m] up 0.4, forward 0.2


def raise_right_hand(t: np.ndarray) -> np.ndarray:
    """Rest → rest + RAISE in 0.6 s from 0.3 s (peak speed 1.875·0.447/0.6 ≈ 1.40 m/s)."""
    return REST["right_hand"] + np.outer(minimum_jerk((t - 0.3) / 0.6), RAISE)


def lower_right_hand(t: np.ndarray) -> np.ndarray:
    return REST["right_hand"] + np.outer(1.0 - minimum_jerk((t - 0.3) / 0.6), RAISE)


def left_jabs(t: np.ndarray) -> np.ndarray:
    """Three jabs from the guard, 0.44 m out and back in 0.5 s (peak 3.3 m/s), 0.5 s of rest
    in the guard between."""
    x = sum(out_and_back(t, 0.5 + k * 1.0, 0.5) for k in range(3))
    return GUARD + np.outer(x, JAB - GUARD)


@pytest.mark.parametrize("with_rest", [True, False], ids=["rest known", "no rest"])
def test_raising_the_right_hand_is_one_reach(with_rest):
    report = recognise_actions(body({"right_hand": raise_right_hand}, 1.2, with_rest=with_rest))
    assert report.counts() == {"reach": {"right_hand": 1}}
    (reach,) = report.movements
    assert reach.peak_speed > 1.0
    assert reach.path_fit.r2 >= 0.99 and reach.fit.r2 >= 0.99
    assert 0.2 <= reach.t_start <= 0.35 and 0.85 <= reach.t_end <= 1.0
    np.testing.assert_allclose(reach.excursion, RAISE, atol=1e-3)
    np.testing.assert_allclose(reach.displacement, RAISE, atol=1e-3)
    assert report.locomotion == () and report.steps == ()
    assert report.duration == pytest.approx(1.2)


@pytest.mark.parametrize(
    ("with_rest", "with_arms"),
    [(True, True), (False, True), (False, False)],
    ids=["rest known", "arm hanging", "neither"],
)
def test_bringing_the_hand_back_to_rest_is_a_lower(with_rest, with_arms):
    trajectories = body(
        {"right_hand": lower_right_hand}, 1.2, with_rest=with_rest, with_arms=with_arms
    )
    report = recognise_actions(trajectories)
    assert report.counts() == {"lower": {"right_hand": 1}}
    np.testing.assert_allclose(report.movements[0].displacement, -RAISE, atol=1e-3)


def test_lowering_forward_is_a_lower_when_the_hanging_arm_is_the_rest():
    """The straight arm comes down from the front (0.4 m back, 0.15 m down): mostly backward,
    so the no-rest rule (mostly downward) calls it a reach; the hanging arm knows it goes
    home."""
    ahead = np.array([0.4, 0.0, 0.15])

    def lower_from_front(t: np.ndarray) -> np.ndarray:
        return REST["right_hand"] + np.outer(1.0 - minimum_jerk((t - 0.3) / 0.6), ahead)

    hanging = body({"right_hand": lower_from_front}, 1.2, with_rest=False)
    assert [m.label for m in recognise_actions(hanging).movements] == ["lower"]
    blind = body({"right_hand": lower_from_front}, 1.2, with_rest=False, with_arms=False)
    assert [m.label for m in recognise_actions(blind).movements] == ["reach"]


def test_reach_hold_lower_in_order():
    def reach_then_lower(t: np.ndarray) -> np.ndarray:
        up = minimum_jerk((t - 0.3) / 0.6) - minimum_jerk((t - 1.4) / 0.6)
        return REST["right_hand"] + np.outer(up, RAISE)

    report = recognise_actions(body({"right_hand": reach_then_lower}, 2.3))
    assert [m.label for m in report.movements] == ["reach", "lower"]


def test_three_jabs_are_three_left_punches():
    report = recognise_actions(body({"left_hand": left_jabs}, 3.5))
    punches = report.of("punch")
    assert len(punches) == 3 and all(m.effector == "left_hand" for m in punches)
    assert not [m for m in report.movements if m.effector == "right_hand"]
    assert report.locomotion == ()
    starts = [m.t_start for m in punches]
    np.testing.assert_allclose(starts, [0.5, 1.5, 2.5], atol=0.06)
    for punch in punches:
        assert punch.peak_speed > 1.5
        np.testing.assert_allclose(punch.excursion, JAB - GUARD, atol=2e-3)
        assert np.linalg.norm(punch.displacement) < 0.01
        start, farthest, end = punch.arm_extension
        assert start == pytest.approx(np.linalg.norm(GUARD - SHOULDER["left_hand"]) / ARM, abs=0.01)
        assert farthest == pytest.approx(0.57 / ARM, abs=0.01) and end < 0.4


def test_jabs_of_a_body_without_arm_geometry_are_not_punches_and_say_why():
    report = recognise_actions(body({"left_hand": left_jabs}, 3.5, with_arms=False))
    assert not report.of("punch") and len(report.of("gesture")) == 3
    assert any("left_hand" in note and "punch" in note for note in report.notes)
    assert all(m.arm_extension is None for m in report.movements)


def loop_stroke(duration: float) -> Local:
    """Out 0.42 m forward from the guard and back along an ellipse (0.06 m higher on the way
    out), one bell of speed; perimeter ≈ 0.9 m, peak speed ≈ 1.7/``duration`` m/s."""

    def hand(t: np.ndarray) -> np.ndarray:
        angle = 2 * np.pi * minimum_jerk((t - 0.3) / duration)
        loop = np.column_stack([0.21 * (1 - np.cos(angle)), 0 * t, 0.06 * np.sin(angle)])
        return GUARD + loop

    return hand


def _swing(centre: np.ndarray, start: float, end: float, plane: str) -> Local:
    """The straight arm (``ARM`` long) swung out and back about the left shoulder, from angle
    ``start`` to ``end`` [rad] (0: hanging; forward in the x–z plane, sideways in y–z) in
    0.6 s from 0.3 s: a fast out-and-back whose elbow never bends."""

    def hand(t: np.ndarray) -> np.ndarray:
        angle = start + (end - start) * out_and_back(t, 0.3, 0.6)
        side = np.sin(angle) * ARM
        offset = (
            [side, 0 * t, -np.cos(angle) * ARM]
            if plane == "x"
            else [0 * t, side, -np.cos(angle) * ARM]
        )
        return centre + np.column_stack(offset)

    return hand


def wave(t: np.ndarray) -> np.ndarray:
    """A wave: the hand beside the head, 0.15 m side to side at 3 Hz for 2 s."""
    beside_head = SHOULDER["left_hand"] + [0.1, 0.05, 0.35]
    return beside_head + np.outer(0.15 * np.sin(2 * np.pi * 3 * np.clip(t - 0.3, 0, 2)), [0, 1, 0])


@pytest.mark.parametrize(
    ("move", "label"),
    [
        (loop_stroke(0.6), "punch"),  # guard → extended → guard, 2.9 m/s
        (loop_stroke(2.0), "gesture"),  # the same at 0.9 m/s < punch_speed
        (  # fast out and back from the guard, but straight up: the arm overhead
            lambda t: GUARD + np.outer(0.4 * out_and_back(t, 0.3, 0.5), [0.3, 0, 1]),
            "gesture",
        ),
        (  # to a new place, but 0.15 m < reach_distance
            lambda t: GUARD + np.outer(0.15 * minimum_jerk((t - 0.3) / 0.3), [1, 0, 0]),
            "gesture",
        ),
        # the straight arm swung forward to the horizontal and back: no elbow extension
        (_swing(SHOULDER["left_hand"], 0.0, np.pi / 2, "x"), "gesture"),
        # a kick's counter-swing: the straight arm thrown backward and down, and back
        (_swing(SHOULDER["left_hand"], 0.3, -0.9, "x"), "gesture"),
        (wave, "gesture"),  # many strokes side to side beside the head
    ],
    ids=["fast loop", "slow loop", "vertical", "short", "straight swing", "kick swing", "wave"],
)
def test_hand_movement_shapes_and_speeds_are_labelled(move, label):
    report = recognise_actions(body({"left_hand": move}, 2.6))
    assert [m.label for m in report.movements] == [label], [
        (m.label, m.peak_speed, m.arm_extension) for m in report.movements
    ]


# --- walking: the feet alternate support -----------------------------------------------------

WALK_SPEED = 1.2  # [m/s]


def gait_foot(side: str, phase: float, stride: float = WALK_SPEED, lift: float = 0.1) -> Local:
    """A foot in the world: planted, then ``stride`` [m] forward in 0.4 s (raised ``lift``)
    every second from ``phase`` + 0.6 s, under a root starting at (0.3, −0.4, 1.0)."""

    def foot(t: np.ndarray) -> np.ndarray:
        cycle = (t - phase) % 1.0
        progress = minimum_jerk((cycle - 0.6) / 0.4)
        done = np.maximum(np.floor((t - phase) / 1.0), 0) + np.where(t >= phase, progress, 0)
        start = np.array([0.3, -0.4, 1.0]) + REST[side]
        height = lift * np.sin(np.pi * progress) * (t >= phase)
        return start + np.column_stack([stride * done, 0 * t, height])

    return foot


def walking_feet() -> dict[str, Local]:
    return {"right_foot": gait_foot("right_foot", 0.0), "left_foot": gait_foot("left_foot", 0.5)}


def test_walking_feet_give_alternating_steps_and_a_gait():
    trajectories = body({}, 4.0, velocity=(WALK_SPEED, 0, 0), feet=walking_feet())
    steps = find_steps(trajectories, ActionSettings())
    assert [s.foot for s in steps] == ["right_foot", "left_foot"] * 3 + ["right_foot"]
    for step in steps:
        np.testing.assert_allclose(step.displacement, [WALK_SPEED, 0.0], atol=0.02)
        assert step.t_end - step.t_start == pytest.approx(0.4, abs=0.06)
    (window,) = gait_intervals(steps, ActionSettings())
    assert window == (steps[0].start, steps[-1].stop)
    report = recognise_actions(trajectories)
    ((start, end),) = report.locomotion
    assert start == pytest.approx(0.6, abs=0.06) and end == pytest.approx(4.0, abs=0.06)


def test_jabs_while_walking_are_arm_swing():
    walk = body({"left_hand": left_jabs}, 3.5, velocity=(WALK_SPEED, 0, 0), feet=walking_feet())
    report = recognise_actions(walk)
    assert not report.of("punch") and not report.of("reach")
    assert len(report.of("arm swing")) == 3
    walking = sum(b - a for a, b in report.locomotion)
    assert walking >= 0.75 * report.duration, report.locomotion


def _steps_at(side: str, moves: list[tuple[float, float]]) -> Local:
    """A foot planted at REST, stepping ``dx`` [m] forward in 0.4 s from each ``(t0, dx)``."""

    def foot(t: np.ndarray) -> np.ndarray:
        x = sum(dx * minimum_jerk((t - t0) / 0.4) for t0, dx in moves)
        lift = sum(0.1 * np.sin(np.pi * minimum_jerk((t - t0) / 0.4)) for t0, _ in moves)
        return np.array([0.3, -0.4, 1.0]) + REST[side] + np.column_stack([x, 0 * t, lift])

    return foot


def test_a_lunge_out_and_back_is_not_walking():
    """Both feet step 0.6 m forward, then both back (the sword fighter's lunge): the root
    travels 0.6 m and back, four steps alternate feet, but the direction turns."""
    feet = {
        "right_foot": _steps_at("right_foot", [(0.5, 0.6), (2.0, -0.6)]),
        "left_foot": _steps_at("left_foot", [(1.0, 0.6), (2.5, -0.6)]),
    }

    def root(t: np.ndarray) -> np.ndarray:
        x = 0.6 * minimum_jerk((t - 0.5) / 0.9) - 0.6 * minimum_jerk((t - 2.0) / 0.9)
        return np.array([0.3, -0.4, 1.0]) + np.outer(x, [1.0, 0.0, 0.0])

    report = recognise_actions(body({}, 3.5, feet=feet, origin=root))
    assert [s.foot for s in report.steps] == ["right_foot", "left_foot"] * 2
    assert report.locomotion == ()


def test_one_foot_shuffling_in_and_out_is_not_walking():
    """A boxer's front foot steps 0.3 m in and out four times; the other stays planted."""
    moves = [(0.3 + 0.9 * k, 0.3 * (-1) ** k) for k in range(4)]
    report = recognise_actions(body({}, 4.0, feet={"left_foot": _steps_at("left_foot", moves)}))
    assert len(report.steps) == 4 and report.locomotion == ()


def test_the_root_travelling_with_planted_feet_is_not_walking():
    """The root glides 1 m (a lean, a skate, a retargeting drift): no foot leaves support."""
    planted = {f: (lambda t, f=f: np.tile([0.3, -0.4, 1.0] + REST[f], (len(t), 1))) for f in FEET}
    report = recognise_actions(body({}, 2.0, velocity=(0.5, 0, 0), feet=planted))
    assert report.steps == () and report.locomotion == ()


def test_heading_frame_turns_with_the_body():
    straight = recognise_actions(body({"right_hand": raise_right_hand}, 1.2))
    turned_body = body({"right_hand": raise_right_hand}, 1.2, heading=np.pi / 2)
    hand = turned_body.points["right_hand"]  # forward is world +y: the hand moves along y
    np.testing.assert_allclose(hand[-1] - hand[0], [0.0, RAISE[0], RAISE[2]], atol=1e-9)
    turned = recognise_actions(turned_body)
    assert [m.label for m in turned.movements] == ["reach"]
    np.testing.assert_allclose(
        turned.movements[0].excursion, straight.movements[0].excursion, atol=1e-3
    )
    np.testing.assert_allclose(turned.movements[0].excursion, RAISE, atol=1e-3)


def test_turning_on_the_spot_with_still_arms_is_no_movement():
    # a full turn in 2 s: the hands sweep 0.25 m · π/s ≈ 0.8 m/s in the world
    trajectories = body({}, 2.0, heading=np.linspace(0.0, 2 * np.pi, 201))
    world_speed = np.linalg.norm(np.diff(trajectories.points["left_hand"], axis=0), axis=1) / DT
    assert world_speed.max() > 2 * ActionSettings().speed_floor
    report = recognise_actions(trajectories)
    assert report.movements == () and report.locomotion == ()


def test_too_few_frames_are_refused():
    with pytest.raises(SotseqError, match="7 frames"):
        recognise_actions(body({"right_hand": raise_right_hand}, 0.06))
    assert recognise_actions(body({}, 0.07)).movements == ()  # 8 frames are enough


@pytest.mark.parametrize("axis", [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], ids=["sideways", "vertical"])
def test_out_and_back_off_the_x_axis_is_recognised(axis):
    def stroke(t: np.ndarray) -> np.ndarray:
        return REST["left_hand"] + np.outer(0.3 * out_and_back(t, 0.2, 0.5), axis)

    report = recognise_actions(body({"left_hand": stroke}, 1.2))
    assert len(report.movements) == 1


def test_foot_movements_are_steps():
    def step(side: str, phase: float) -> Local:
        def foot(t: np.ndarray) -> np.ndarray:
            # world: planted, then 1.2 m forward in 0.4 s, every second; minus the root's travel
            cycle = (t - phase) % 1.0
            steps = np.floor((t - phase) / 1.0) + minimum_jerk((cycle - 0.6) / 0.4)
            return REST[side] + np.outer(1.2 * steps - 1.2 * t, [1.0, 0.0, 0.0])

        return foot

    trajectories = body(
        {"right_foot": step("right_foot", 0.0), "left_foot": step("left_foot", 0.5)},
        4.0,
        velocity=(1.2, 0.0, 0.0),
    )
    report = recognise_actions(trajectories, effectors=FEET)
    assert report.movements
    assert {m.label for m in report.movements} == {"step"}  # never a hand's label


# --- Cartesian identification of one trajectory ---------------------------------------------


def test_fit_points_on_a_short_reach_has_finite_r2():
    t = np.arange(7) / 30  # 0.2 s at 30 Hz: a movement recognise_actions keeps
    values = np.outer(minimum_jerk(t / t[-1]), [0.2, 0.0, 0.1])
    fit, path_fit = fit_points(t, values)
    assert math.isfinite(fit.r2) and fit.r2 > 0.9, (fit.model, fit.r2)
    # the path model has 6 parameters and needs 8 samples: it reports no fit, not a bad one
    assert math.isnan(path_fit.r2) and path_fit.amplitude_rms == 0


def test_fit_points_on_a_reach_picks_minimum_jerk():
    t = np.arange(121) * DT
    values = np.outer(minimum_jerk((t - 0.2) / 0.8), [0.2, -0.1, 0.4])
    fit, path_fit = fit_points(t, values)
    assert fit.model == "minimum-jerk" and fit.r2 > 0.999
    np.testing.assert_allclose(fit.target, [0.2, -0.1, 0.4], atol=2e-3)
    assert path_fit.model == "minimum-jerk-path" and path_fit.r2 > 0.999


# --- JSON -----------------------------------------------------------------------------------


def test_actions_json_is_strict_json_with_schema_and_counts():
    trajectories = body({"left_hand": left_jabs, "right_hand": raise_right_hand}, 3.5)
    report = recognise_actions(trajectories)
    document = json.loads(json.dumps(actions_to_json(report), allow_nan=False))
    assert document["schema"] == ACTIONS_SCHEMA == "sotseq/actions/v1"
    assert document["counts"] == {"reach": {"right_hand": 1}, "punch": {"left_hand": 3}}
    assert document["source"] == "synthetic"
    assert document["duration"] == pytest.approx(3.5)
    assert len(document["movements"]) == 4
    first = document["movements"][0]
    assert first["effector"] == "right_hand" and first["label"] == "reach"
    assert first["path_fit"]["model"] == "minimum-jerk-path"
    assert len(first["excursion"]) == 3 and len(first["fit"]["target"]) == 3


def test_a_movement_too_short_to_fit_is_dropped():
    t = np.arange(31) / 30  # 1 s at 30 Hz, the reach starts 5 frames before the end
    hand = REST["right_hand"] + np.outer(0.5 * minimum_jerk((t - t[-6]) / 0.5), [1, 0, 0])
    points = {n: np.tile(r, (len(t), 1)) for n, r in REST.items()} | {"right_hand": hand}
    trajectories = PointTrajectories(
        times=t, points=points, origin=np.zeros((len(t), 3)), heading=np.zeros(len(t))
    )
    report = recognise_actions(trajectories)
    assert report.movements == ()  # 6 frames: fewer than the minimum-jerk fits need
    json.dumps(actions_to_json(report), allow_nan=False)
    longer = PointTrajectories(
        times=t, points=points | {"right_hand": np.roll(hand, -3, axis=0)},
        origin=np.zeros((len(t), 3)), heading=np.zeros(len(t)),
    )  # fmt: skip
    assert len(recognise_actions(longer).movements) == 1


# --- real motion capture --------------------------------------------------------------------

REACH_CLIP = "dataset-2_raise-up-right-hand_normal_001.bvh"
LEFT_PUNCHES = "dataset-1_punch_normal_001.bvh"
RIGHT_PUNCHES = "dataset-1_punch_normal_002.bvh"
WALK = "dataset-2_walk_normal_001.bvh"
CMU_WALK = "131_01.bvh"


@functools.cache
def recording(name: str) -> Recording:
    path = MOCAP / name
    if not path.exists():
        pytest.skip(f"{path} is absent")
    return read_bvh(path)


@functools.cache
def retargeted(name: str) -> Retargeting:
    return retarget(recording(name), load_robot("human"))


@functools.cache
def actions(name: str) -> ActionReport:
    return recognise_actions(
        trajectories_from_context(prepare_identification(retargeted(name).motion))
    )


@functools.cache
def cartesian_actions(name: str) -> ActionReport:
    clip = recording(name)
    return recognise_actions(trajectories_from_recording(clip, choose_skeleton_map(clip).effectors))


def test_raised_right_hand_is_one_right_reach():
    assert retargeted(REACH_CLIP).mean_error < 0.06
    report = actions(REACH_CLIP)
    (reach,) = report.of("reach")
    assert reach.effector == "right_hand"
    assert reach.t_start < 0.2
    assert reach.path_fit.r2 >= 0.98
    assert reach.excursion[2] > 0.5  # the hand goes overhead
    assert [m.effector for m in report.of("lower")] == ["right_hand"]
    assert report.locomotion == ()


@pytest.mark.parametrize(
    ("clip", "hand"), [(LEFT_PUNCHES, "left_hand"), (RIGHT_PUNCHES, "right_hand")]
)
@pytest.mark.parametrize("path", ["retargeted", "cartesian"])
def test_boxing_clips_have_five_punches_of_one_hand(clip, hand, path):
    report = actions(clip) if path == "retargeted" else cartesian_actions(clip)
    punches = report.of("punch")
    assert [m.effector for m in punches] == [hand] * 5
    starts = np.array([m.t_start for m in punches])
    assert np.all(np.diff(starts) >= 0.5), starts
    assert report.locomotion == ()  # the boxer's lunges step out and back
    json.dumps(actions_to_json(report), allow_nan=False)


def _assert_walk(report: ActionReport, walk: tuple[float, float]) -> None:
    """No reach or punch, and the walking intervals cover ``walk`` [s] (what the clip's
    README documents, to a frame or two)."""
    labels = {m.label for m in report.movements}
    assert not labels & {"reach", "punch"}, report.counts()
    covered = sum(max(0.0, min(b, walk[1]) - max(a, walk[0])) for a, b in report.locomotion)
    assert covered >= 0.95 * (walk[1] - walk[0]), report.locomotion


def test_bandai_walk_is_locomotion_not_reaches():
    # walks from the first step (≈ 0.4 s) to the end
    _assert_walk(actions(WALK), (0.5, 9.0))
    _assert_walk(cartesian_actions(WALK), (0.5, 9.0))


@pytest.mark.slow
def test_cmu_walk_with_raised_arms_is_locomotion_not_reaches():
    assert retargeted(CMU_WALK).mean_error < 0.06
    _assert_walk(actions(CMU_WALK), (4.5, 6.5))  # "walks about 2.6 m … between 4.5 and 6.5 s"
    _assert_walk(cartesian_actions(CMU_WALK), (4.5, 6.5))


def test_the_head_is_a_body_point_fitted_but_never_a_reach_or_punch():
    clip = recording(RIGHT_PUNCHES)
    trajectories = trajectories_from_recording(clip, choose_skeleton_map(clip).effectors)
    np.testing.assert_allclose(trajectories.points["head"], clip.joint("Head"))
    context_points = trajectories_from_context(
        prepare_identification(retargeted(REACH_CLIP).motion)
    )
    assert "head" in context_points.points  # the human library's head candidate
    report = recognise_actions(trajectories, effectors=("head",))
    assert report.movements and {m.label for m in report.movements} == {"gesture"}
    assert all(np.isfinite(m.path_fit.r2) for m in report.movements)


@pytest.mark.slow
@pytest.mark.parametrize("path", ["retargeted", "cartesian"])
def test_every_labelled_clip_gets_its_labels(path):
    """The bar of the labelled set: on every clip of the folder, punch counts per hand exact,
    walking right, reach counts right where labelled (``labels.json``, from each clip's
    documented content)."""
    labels_path = MOCAP / "labels.json"
    if not labels_path.exists():
        pytest.skip(f"{labels_path} is absent")
    labels = read_labels(labels_path)
    report_of = actions if path == "retargeted" else cartesian_actions
    failures = {}
    for name, clip_labels in labels.items():
        score = score_clip(name, clip_labels, report_of(name))
        if not score.passed:
            failures[name] = score.mismatches
    assert not failures, failures
