"""The stack-of-tasks view of human motion (issue 18 item 3): the motion-capture preset.

On retargeted motion capture, ``IdentificationSettings.for_motion_capture()`` finds the moving
hand as the first task (minimum jerk along its path), holds the feet as contacts and the CoM
as balance, and leaves the rest of the body to the posture regulariser. The clips come from
the workplace's motion-capture folder (``conftest.MOCAP``); those tests skip without it. The
balance and travel tests and the path model's prediction are checked on hand-built cases.
"""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import MOCAP

from sotseq.human.bvh import read_bvh
from sotseq.human.retarget import retarget
from sotseq.identification import IdentificationSettings, Stack, prepare_identification
from sotseq.identification.identify import identify_window
from sotseq.identification.task_models import TASK_MODELS, MinimumJerkPathModel
from sotseq.identification.window import _Window
from sotseq.robots.model import load_robot

REACH = "dataset-2_raise-up-right-hand_normal_001.bvh"
PUNCH = "dataset-1_punch_normal_002.bvh"
BALANCE = {"com", "com_xy", "feet_distance"}


# --- hand-built cases -------------------------------------------------------------------------


def _fake_window(kind: str, values: np.ndarray, margin: float | None, horizontal: bool = True):
    """What :meth:`_Window.balanced` and :meth:`_Window.travel` read: settings, the library's
    candidate and its feature on the window's frames."""
    task = SimpleNamespace(kind=kind, horizontal=horizontal)
    return SimpleNamespace(
        settings=IdentificationSettings(balance_margin=margin),
        context=SimpleNamespace(library={"c": task}),
        feature=lambda name: values,
    )


def _sway(amplitude: float) -> np.ndarray:
    """A horizontal CoM going out ``amplitude`` [m] along a 3-4-5 direction and back."""
    t = np.linspace(0.0, 1.0, 31)
    return np.outer(amplitude * np.sin(np.pi * t), [0.6, 0.8])


@pytest.mark.parametrize(
    ("amplitude", "held"), [(0.03, True), (0.049, True), (0.06, False), (0.15, False)]
)
def test_balance_holds_a_com_that_stays_within_the_margin(amplitude, held):
    window = _fake_window("com", _sway(amplitude), margin=0.05)
    balanced, ratio = _Window.balanced(window, "c")  # type: ignore[arg-type]
    assert balanced is held
    assert ratio == pytest.approx(amplitude / 0.05, rel=1e-3)  # the peak of sin is at t = 0.5


def test_balance_asks_nothing_without_a_margin_or_of_a_3d_com():
    assert math.isnan(_Window.balanced(_fake_window("com", _sway(0.01), None), "c")[1])  # type: ignore[arg-type]
    full = _fake_window("com", np.column_stack([_sway(0.01), np.zeros(31)]), 0.05, False)
    assert _Window.balanced(full, "c") == (False, pytest.approx(float("nan"), nan_ok=True))  # type: ignore[arg-type]


def test_travel_is_the_path_length_of_a_quarter_circle():
    angle = np.linspace(0.0, np.pi / 2, 2001)
    points = 0.2 * np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    window = _fake_window("frame_position", points, None)
    assert _Window.travel(window, "c") == pytest.approx(0.2 * np.pi / 2, rel=1e-5)  # type: ignore[arg-type]
    assert math.isnan(_Window.travel(_fake_window("frame_orientation", points, None), "c"))  # type: ignore[arg-type]


def test_path_model_is_a_task_model_whose_prediction_needs_no_path():
    t = np.linspace(0.0, 1.0, 61)
    tau = np.clip((t - 0.1) / 0.8, 0.0, 1.0)
    u = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # minimum jerk along a quarter circle
    values = 0.3 * np.column_stack([np.cos(u * np.pi / 2), np.sin(u * np.pi / 2), u])
    model = TASK_MODELS["minimum-jerk-path"]
    assert isinstance(model, MinimumJerkPathModel)
    fit = model.fit(t, values)
    assert fit.r2 > 0.9999
    np.testing.assert_allclose(model.predict(fit, t), model.predict_along(fit, t, values))
    np.testing.assert_allclose(model.predict(fit, t), values, atol=2e-3)


def test_robot_settings_name_no_tasks_and_the_preset_changes_only_its_fields():
    default, preset = IdentificationSettings(), IdentificationSettings.for_motion_capture()
    assert (default.tasks, default.min_task_travel, default.balance_margin) == (None, 0.0, None)
    assert preset.model == "minimum-jerk-path"
    assert preset.tasks is not None and not BALANCE & set(preset.tasks)
    assert preset.window == default.window and preset.max_fit_chi == default.max_fit_chi
    assert IdentificationSettings.for_motion_capture(window=0.2).window == 0.2


# --- retargeted clips -------------------------------------------------------------------------


@functools.cache
def _identified(clip: str, start: float, stop: float, contacts: tuple[str, ...]) -> Stack:
    path = MOCAP / clip
    if not path.exists():
        pytest.skip(f"no motion-capture clip {path}")
    motion = retarget(read_bvh(path), load_robot("human")).motion
    context = prepare_identification(motion, settings=IdentificationSettings.for_motion_capture())
    first, last = round(start / motion.dt), round(stop / motion.dt) + 1
    return identify_window(context, first, min(last, motion.n_frames), contacts=contacts)


def _assert_hand_then_posture(stack: Stack, hand: str) -> None:
    first = stack.tasks[0]
    assert (first.name, first.model) == (hand, "minimum-jerk-path")
    assert first.r2 > 0.95
    assert not BALANCE & set(stack.names), stack.names
    assert stack.tasks[-1].kind == "posture"  # the rest of the body: the regulariser
    assert stack.explained


def test_reach_clip_is_the_right_hand_over_feet_and_balance():
    stack = _identified(REACH, 0.0, 0.7, ("left_foot", "right_foot"))
    _assert_hand_then_posture(stack, "right_hand")
    assert stack.names == ["right_hand", "posture"]
    reasons = {c.name: c.reason for c in stack.constraints}
    assert reasons == {"left_foot": "contact", "right_foot": "contact", "com_xy": "balance"}
    assert stack.tasks[0].r2 > 0.9999


def test_punch_window_is_the_punching_hand_first():
    # the first right punch; the left foot steps under it (find_steps), so it is no contact:
    # the CoM travels with the step (no balance), and both are left to the posture
    stack = _identified(PUNCH, 1.23, 2.20, ("right_foot",))
    _assert_hand_then_posture(stack, "right_hand")
    assert [c.name for c in stack.constraints] == ["right_foot"]
