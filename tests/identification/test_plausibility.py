"""Unidentifiable parameters and unexplained motions are said so, never reported as numbers."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from sotseq.identification import UNEXPLAINED_LIMIT, identify_stack, stack_to_json
from sotseq.identification.plausibility import (
    GAZE_DEPTH_FACTOR,
    POSTURE_MARGIN,
    REACH_FACTOR,
    implausible,
    robot_span,
)
from sotseq.motion import make_motion
from sotseq.robots.candidates import load_candidates

DT = 0.005


@pytest.fixture(scope="module")
def library(talos):
    return load_candidates(talos)


def test_the_span_is_the_farthest_frame_from_the_root(talos):
    data = talos.model.createData()
    pin.framesForwardKinematics(talos.model, data, talos.reference_posture)
    root = data.oMi[1].translation
    by_hand = max(np.linalg.norm(data.oMf[i].translation - root) for i in range(len(data.oMf)))
    assert robot_span(talos) == pytest.approx(by_hand)
    assert 0.8 < robot_span(talos) < 2.0  # Talos is 1.75 m tall, its root at the pelvis


@pytest.mark.parametrize(
    ("gain", "flagged"), [(5.0, False), (199.0, False), (201.0, True), (0.0, True), (-1.0, True)]
)
def test_a_gain_lies_in_0_to_the_sampling_rate(talos, library, gain, flagged):
    task = library["right_hand"]
    found = implausible(talos, task, np.zeros(3), gain, {}, DT, np.zeros(3))
    assert ("gain" in found) is flagged
    assert implausible(talos, task, np.zeros(3), float("nan"), {}, DT, np.zeros(3)) == {}


def test_a_damping_lies_below_twice_the_sampling_rate(talos, library):
    task = library["right_hand"]
    assert "kd" in implausible(talos, task, np.zeros(3), 10.0, {"kd": 401.0}, DT, np.zeros(3))
    assert "kd" not in implausible(talos, task, np.zeros(3), 10.0, {"kd": 30.0}, DT, np.zeros(3))


def test_a_point_target_lies_within_reach_of_the_root(talos, library):
    reach = REACH_FACTOR * robot_span(talos)
    root = np.array([1.0, 2.0, 1.0])
    for name in ("right_hand", "com"):
        task = library[name]
        near = root + np.array([0.0, 0.0, 0.99 * reach])
        far = root + np.array([0.0, 0.0, 1.01 * reach])
        assert implausible(talos, task, near, 5.0, {}, DT, root) == {}
        reason = implausible(talos, task, far, 5.0, {}, DT, root)["target"]
        assert "beyond the robot's reach" in reason
    com_xy = library["com_xy"]  # its target holds x, y only
    assert implausible(talos, com_xy, root[:2] + 0.1, 5.0, {}, DT, root) == {}
    assert "target" in implausible(talos, com_xy, root[:2] + 1e6, 5.0, {}, DT, root)


def test_a_gaze_point_beyond_its_depth_bound_has_only_a_direction(talos, library):
    head = np.array([0.0, 0.0, 1.5])
    depth = GAZE_DEPTH_FACTOR * robot_span(talos)
    task = library["gaze"]
    ahead = np.array([1.0, 0.0, 0.0])
    near = implausible(talos, task, head + 0.9 * depth * ahead, 5.0, {}, DT, np.zeros(3), head)
    assert near == {}
    far = implausible(talos, task, head + 1e11 * ahead, 5.0, {}, DT, np.zeros(3), head)
    assert "only its direction" in far["target"]


def test_posture_references_outside_the_limits_are_flagged_joint_by_joint(talos, library):
    task = library["posture"]
    lower = talos.model.lowerPositionLimit[task.idx_q]
    upper = talos.model.upperPositionLimit[task.idx_q]
    target = 0.5 * (lower + upper)
    target[[2, 5]] = upper[[2, 5]] + 2 * POSTURE_MARGIN
    target[7] = lower[7] - 0.5 * POSTURE_MARGIN  # within the margin: plausible
    found = implausible(talos, task, target, 1.0, {}, DT, np.zeros(3))
    assert set(found) == {"target[2]", "target[5]"}
    assert task.joints[2] in found["target[2]"]


def test_the_stack_document_writes_null_with_the_reason(reach_motion):
    stack = identify_stack(reach_motion)
    reasons = {"gain": "a reason", "target[1]": "another"}
    first = replace(stack.tasks[0], unidentifiable=reasons)
    document = stack_to_json(replace(stack, tasks=(first, *stack.tasks[1:])))
    json.dumps(document, allow_nan=False)
    written = document["tasks"][0]
    assert written["gain"] is None and written["unidentifiable"] == reasons
    assert written["target"][1] is None
    assert written["target"][0] == pytest.approx(first.target[0])


def _unexplained_motion(talos):
    """Four arm joints swinging as sines: no task model fits a sine."""
    t = np.arange(0.0, 3.0, DT)
    q = np.tile(talos.reference_posture, (t.size, 1))
    for k, joint in enumerate(
        ("arm_right_1_joint", "arm_right_2_joint", "arm_right_4_joint", "arm_left_4_joint")
    ):
        index = talos.model.joints[talos.model.getJointId(joint)].idx_q
        q[:, index] += 0.3 * np.sin(2 * np.pi * (0.7 + 0.4 * k) * t + k)
    return make_motion(talos, q, dt=DT, contacts=["left_foot", "right_foot"])


def test_a_motion_no_task_model_fits_is_not_explained(talos):
    stack = identify_stack(_unexplained_motion(talos))
    assert stack.unexplained > UNEXPLAINED_LIMIT and not stack.explained
    document = stack_to_json(stack)
    assert document["verdict"] == "not explained" and document["tasks"] == []
    assert document["near_misses"], "it names the candidates that came closest"


def test_an_explained_stack_keeps_its_tasks(reach_motion):
    stack = identify_stack(reach_motion)
    document = stack_to_json(stack)
    assert stack.explained and document["verdict"] == "explained"
    assert [t["name"] for t in document["tasks"]] == stack.names and document["closest"] == []
    assert all(t["unidentifiable"] == {} for t in document["tasks"])
