"""Motions to look at (built once per session): a G1 raising its right arm, a Talos standing
still, and motion files of a teacher and an imitator."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pinocchio as pin

from sotseq.io.motion_files import write_motion
from sotseq.motion import Motion, make_motion
from sotseq.robots.model import load_robot

G1_ANKLE_HEIGHT = 0.035  # [m] above the ground, about where G1's ankle is when it stands


@functools.cache
def g1_wave() -> Motion:
    """G1 standing on its soles, raising its right arm forward and lowering it: 3 s at 50 Hz."""
    robot = load_robot("g1")
    posture = robot.reference_posture.copy()
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, posture)
    ankle = data.oMf[robot.frame_id("left_ankle_roll_link")].translation[2]
    q = np.tile(posture, (151, 1))
    q[:, 2] += G1_ANKLE_HEIGHT - ankle
    shoulder = robot.model.joints[robot.model.getJointId("right_shoulder_pitch_joint")].idx_q
    q[:, shoulder] = -1.2 * np.sin(np.linspace(0.0, np.pi, 151))
    return make_motion(robot, q, dt=0.02)


@functools.cache
def still_talos() -> Motion:
    """Talos in its reference posture for 1 s at 100 Hz."""
    robot = load_robot("talos")
    return make_motion(robot, np.tile(robot.reference_posture, (101, 1)), dt=0.01)


def write_pair(teacher: Motion, folder: Path) -> tuple[Path, Path]:
    """``teacher.npz`` (``teacher``) and ``imitator.npz`` (the G1 wave) in ``folder``."""
    return (
        write_motion(teacher, folder / "teacher.npz"),
        write_motion(g1_wave(), folder / "imitator.npz"),
    )
