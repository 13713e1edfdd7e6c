"""Actions of human motions (``sotseq.human.actions``): movements, their fits and their labels.

References are independent of the code under test: trajectories are synthesised with the
closed-form minimum-jerk polynomial 10τ³ − 15τ⁴ + 6τ⁵ (not the code's four-stage profile),
quarter circles with a known arc length, speed signals whose rest minima are placed by
construction, and real motion-capture clips whose content is documented in
``/work/shared/data/mocap/README.md`` (5 left punches, 5 right punches, a raised hand, walks).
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
    PointTrajectories,
    actions_to_json,
    fit_points,
    movement_windows,
    recognise_actions,
    trajectories_from_context,
    trajectories_from_recording,
)
from sotseq.human.bvh import Recording, read_bvh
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
Local = Callable[[np.ndarray], np.ndarray]


def body(
    moves: dict[str, Local],
    duration: float,
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
    heading: float | np.ndarray = 0.0,
    with_rest: bool = True,
) -> PointTrajectories:
    """A body at 100 Hz whose points follow ``moves`` (time → heading-frame positions), the
    others at rest; the root travels at ``velocity`` [m/s] and faces ``heading`` [rad]."""
    t = np.arange(round(duration / DT) + 1) * DT
    origin = np.array([0.3, -0.4, 1.0]) + np.outer(t, velocity)
    yaw = np.broadcast_to(np.asarray(heading, dtype=float), t.shape).copy()
    c, s = np.cos(yaw), np.sin(yaw)
    points = {}
    for name, rest in REST.items():
        local = moves[name](t) if name in moves else np.tile(rest, (len(t), 1))
        world = np.column_stack(
            [c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1], local[:, 2]]
        )
        points[name] = origin + world
    rest = {n: REST[n] for n in ("right_hand", "left_hand")} if with_rest else {}
    return PointTrajectories(
        times=t, points=points, origin=origin, heading=yaw, rest=rest, source="synthetic"
    )


RAISE = np.array([0.2, 0.0, 0.4])  # [m] up 0.4, forward 0.2


def raise_right_hand(t: np.ndarray) -> np.ndarray:
    """Rest → rest + RAISE in 0.6 s from 0.3 s (peak speed 1.875·0.447/0.6 ≈ 1.40 m/s)."""
    return REST["right_hand"] + np.outer(minimum_jerk((t - 0.3) / 0.6), RAISE)


def lower_right_hand(t: np.ndarray) -> np.ndarray:
    return REST["right_hand"] + np.outer(1.0 - minimum_jerk((t - 0.3) / 0.6), RAISE)


def left_strokes(t: np.ndarray) -> np.ndarray:
    """Three 0.4 m forward-and-back strokes of 0.5 s (peak 3 m/s), 0.5 s of rest between."""
    x = sum(out_and_back(t, 0.5 + k * 1.0, 0.5) for k in range(3))
    return REST["left_hand"] + np.outer(0.4 * x, [1.0, 0.0, 0.0])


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
    assert report.locomotion == ()
    assert report.duration == pytest.approx(1.2)


@pytest.mark.parametrize("with_rest", [True, False], ids=["rest known", "no rest"])
def test_bringing_the_hand_back_to_rest_is_a_lower(with_rest):
    report = recognise_actions(body({"right_hand": lower_right_hand}, 1.2, with_rest=with_rest))
    assert report.counts() == {"lower": {"right_hand": 1}}
    np.testing.assert_allclose(report.movements[0].displacement, -RAISE, atol=1e-3)


def test_reach_hold_lower_in_order():
    def reach_then_lower(t: np.ndarray) -> np.ndarray:
        up = minimum_jerk((t - 0.3) / 0.6) - minimum_jerk((t - 1.4) / 0.6)
        return REST["right_hand"] + np.outer(up, RAISE)

    report = recognise_actions(body({"right_hand": reach_then_lower}, 2.3))
    assert [m.label for m in report.movements] == ["reach", "lower"]


def test_three_fast_strokes_are_three_left_punches():
    report = recognise_actions(body({"left_hand": left_strokes}, 3.5))
    punches = report.of("punch")
    assert len(punches) == 3 and all(m.effector == "left_hand" for m in punches)
    assert not [m for m in report.movements if m.effector == "right_hand"]
    assert report.locomotion == ()
    starts = [m.t_start for m in punches]
    np.testing.assert_allclose(starts, [0.5, 1.5, 2.5], atol=0.06)
    for punch in punches:
        assert punch.peak_speed > 1.5
        np.testing.assert_allclose(punch.excursion, [0.4, 0.0, 0.0], atol=2e-3)
        assert np.linalg.norm(punch.displacement) < 0.01


def loop_stroke(duration: float) -> Local:
    """Out 0.4 m forward and back along an ellipse (0.1 m higher on the way out), one bell
    of speed; perimeter ≈ 0.97 m, so the peak speed is about 1.9/``duration`` m/s."""

    def hand(t: np.ndarray) -> np.ndarray:
        angle = 2 * np.pi * minimum_jerk((t - 0.3) / duration)
        loop = np.column_stack([0.2 * (1 - np.cos(angle)), 0 * t, 0.1 * np.sin(angle)])
        return REST["left_hand"] + loop

    return hand


@pytest.mark.parametrize(
    ("move", "label"),
    [
        (loop_stroke(0.6), "punch"),  # out and back, level, 3 m/s
        (loop_stroke(2.0), "gesture"),  # the same at 0.9 m/s < punch_speed
        (  # fast out and back, but mostly vertical
            lambda t: REST["left_hand"] + np.outer(0.4 * out_and_back(t, 0.3, 0.5), [0.3, 0, 1]),
            "gesture",
        ),
        (  # to a new place, but 0.15 m < reach_distance
            lambda t: REST["left_hand"] + np.outer(0.15 * minimum_jerk((t - 0.3) / 0.3), [1, 0, 0]),
            "gesture",
        ),
    ],
    ids=["fast loop", "slow loop", "vertical", "short"],
)
def test_hand_movement_shapes_and_speeds_are_labelled(move, label):
    report = recognise_actions(body({"left_hand": move}, 2.6))
    assert [m.label for m in report.movements] == [label]


def test_strokes_while_walking_are_arm_swing():
    report = recognise_actions(body({"left_hand": left_strokes}, 3.5, velocity=(1.2, 0.0, 0.0)))
    assert not report.of("punch") and not report.of("reach")
    assert len(report.of("arm swing")) == 3
    walking = sum(b - a for a, b in report.locomotion)
    assert walking >= 0.8 * report.duration, report.locomotion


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
    trajectories = body({"left_hand": left_strokes, "right_hand": raise_right_hand}, 3.5)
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


def _assert_walk(report: ActionReport) -> None:
    labels = {m.label for m in report.movements}
    assert not labels & {"reach", "punch"}, report.counts()
    walking = sum(b - a for a, b in report.locomotion)
    assert walking >= 0.5 * report.duration, report.locomotion


def test_bandai_walk_is_locomotion_not_reaches():
    _assert_walk(actions(WALK))
    _assert_walk(cartesian_actions(WALK))


@pytest.mark.slow
def test_cmu_walk_with_raised_arms_is_locomotion_not_reaches():
    assert retargeted(CMU_WALK).mean_error < 0.06
    _assert_walk(actions(CMU_WALK))
    _assert_walk(cartesian_actions(CMU_WALK))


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
