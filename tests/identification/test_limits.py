"""Joints at a limit are constraints of the controller, not task motion (issue 13)."""

from __future__ import annotations

import numpy as np
import pytest

from sotseq.identification import identify_stack, stack_to_json
from sotseq.identification.limits import (
    LIMIT_TOLERANCE,
    joints_at_limits,
    limit_rows,
    position_limit_onsets,
)
from sotseq.motion import Motion, make_motion
from sotseq.robots.candidates import load_candidates
from sotseq.simulation.controller import StackEntry, StackOfTasksController, StackPhase
from sotseq.tasks import KinematicState

LIMITED = "leg_right_2_joint"
OFFSET = np.array([0.3, -0.3, -0.1])  # [m] low and to the right: the right hip rolls to its limit
GAIN = 3.0  # [1/s]


@pytest.fixture(scope="module")
def limited_reach(talos) -> tuple[Motion, np.ndarray, np.ndarray]:
    """A strict-priority right-hand reach during which the right hip roll meets its limit and
    is locked there (the project's controller), the feet and the CoM held: the motion, the
    target and the frames the controller saturated."""
    library = load_candidates(talos)
    q0 = talos.reference_posture
    state = KinematicState(talos).update(q0)
    held = [
        StackEntry(library[n], 50.0, library[n].feature(state), held=True)
        for n in ("left_foot", "right_foot", "com")
    ]
    target = library["right_hand"].feature(state) + OFFSET
    phase = StackPhase(0.0, (*held, StackEntry(library["right_hand"], GAIN, target)), "reach")
    simulation = StackOfTasksController(talos).simulate(
        [phase], 3.0, 0.005, q0=q0, contacts=("left_foot", "right_foot")
    )
    return simulation.motion, target, simulation.saturated


def test_the_detection_against_hand_set_positions_and_velocities(talos) -> None:
    model = talos.model
    joint = model.joints[model.getJointId("arm_right_4_joint")]
    iq, iv = joint.idx_q, joint.idx_v
    q = np.tile(talos.reference_posture, (5, 1))
    qdot = np.zeros((5, talos.nv))
    q[1, iq] = model.upperPositionLimit[iq] - 0.5 * LIMIT_TOLERANCE  # at it
    q[2, iq] = model.upperPositionLimit[iq] - 2.0 * LIMIT_TOLERANCE  # near it, not at it
    qdot[3, iv] = model.velocityLimit[iv]  # at the velocity limit
    qdot[4, iv] = 0.5 * model.velocityLimit[iv]
    at = joints_at_limits(talos, q, qdot)
    assert at[:, iv].tolist() == [False, True, False, True, False]
    assert not at[:, : talos.root_nv].any()
    indices, rows = limit_rows(at)
    assert iv in indices
    k = int(np.flatnonzero(indices == iv)[0])
    assert rows[:, k, iv].tolist() == [0.0, 1.0, 0.0, 1.0, 0.0]
    assert np.count_nonzero(rows[:, k]) == 2


def test_onsets_are_the_frames_a_joint_comes_to_rest_at_a_position_limit(talos) -> None:
    model = talos.model
    q = np.tile(talos.reference_posture, (8, 1))
    elbow = model.joints[model.getJointId("arm_right_4_joint")].idx_q
    hip = model.joints[model.getJointId(LIMITED)].idx_q
    q[3:6, elbow] = model.upperPositionLimit[elbow]  # at it on frames 3–5, then leaves it
    q[6:, hip] = model.lowerPositionLimit[hip] + 0.5 * LIMIT_TOLERANCE  # from frame 6 on
    assert position_limit_onsets(talos, q).tolist() == [3, 6]
    assert position_limit_onsets(talos, q[3:]).tolist() == [3]  # already at it: no onset
    assert position_limit_onsets(talos, q[:1]).size == 0


def test_the_reach_really_meets_the_limit(limited_reach, talos) -> None:
    motion, _, saturated = limited_reach
    model = talos.model
    iq = model.joints[model.getJointId(LIMITED)].idx_q
    limits = (model.lowerPositionLimit[iq], model.upperPositionLimit[iq])
    assert saturated.mean() > 0.5
    assert min(abs(motion.q[-1, iq] - limits[0]), abs(motion.q[-1, iq] - limits[1])) < 2e-3


@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_a_joint_held_at_its_limit_is_a_constraint_not_a_task(
    limited_reach, talos, noise: float
) -> None:
    """Without the joint held, the part of the reach the locked hip would have taken showed
    as motion no task explains: the left hand and its orientation came as tasks (16 % left
    unexplained, noiseless)."""
    motion, target, _ = limited_reach
    q = motion.q.copy()
    if noise:
        rng = np.random.default_rng(0)
        q[:, talos.root_nq :] += rng.normal(0.0, noise, (len(q), talos.nq - talos.root_nq))
    observed = make_motion(talos, q, motion.dt, contacts=motion.contacts)
    stack = identify_stack(observed)
    assert stack.names == ["right_hand"], stack.names
    assert stack.limited_joints.get(LIMITED, 0.0) > 0.5
    task = stack.task("right_hand")
    assert np.linalg.norm(task.target - target) < 1e-3
    assert task.gain == pytest.approx(GAIN, rel=0.02)
    document = stack_to_json(stack)
    assert document["limited_joints"][LIMITED] == pytest.approx(stack.limited_joints[LIMITED])
