"""The batched kinematics sweep against the per-frame task methods, and its SO(3) algebra
against pinocchio's.

The per-frame methods (:meth:`Task.feature`, :meth:`Task.feature_jacobian`, :meth:`Task.extras`)
call pinocchio at each configuration and are themselves checked against finite differences
(test_tasks.py); the sweep computes the same values from one pass's arrays in numpy.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sotseq.motion import Motion
from sotseq.robots import kinematics
from sotseq.robots.candidates import load_candidates
from sotseq.robots.kinematics import sweep_kinematics
from sotseq.robots.model import load_robot
from sotseq.tasks import KinematicArrays, KinematicState
from sotseq.tasks.rotations import skew, so3_log, so3_log_jacobian


def _configurations(robot_name: str, n: int, seed: int) -> np.ndarray:
    robot = load_robot(robot_name)
    rng = np.random.default_rng(seed)
    q = np.tile(robot.reference_posture, (n, 1))
    q[:, robot.root_nq :] += rng.uniform(-0.4, 0.4, (n, robot.nq - robot.root_nq))
    q[:, :3] += rng.uniform(-0.5, 0.5, (n, 3))
    if robot.root_nq == 7:  # a free flyer: a random base orientation too
        quaternions = rng.normal(size=(n, 4))
        q[:, 3:7] = quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True)
    return q


@pytest.mark.parametrize(
    ("robot_name", "chunk"), [("talos", 5), ("talos", 1024), ("g1", 5), ("romeo", 7)]
)
def test_the_sweep_equals_the_per_frame_methods_for_every_candidate(
    robot_name: str, chunk: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Chunks of 5 and 7 frames put chunk boundaries inside the 12 frames."""
    monkeypatch.setattr(kinematics, "CHUNK_FRAMES", chunk)
    robot = load_robot(robot_name)
    library = list(load_candidates(robot))
    q = _configurations(robot_name, 12, seed=1)
    motion = Motion(robot=robot_name, dt=0.005, q=q, joint_names=tuple(robot.joint_names))
    sweep = sweep_kinematics(robot, motion, library)
    state = KinematicState(robot)
    for k, configuration in enumerate(q):
        state.update(configuration)
        for task in library:
            np.testing.assert_allclose(
                sweep.features[task.name][k], task.feature(state), atol=1e-12,
                err_msg=f"{robot_name} {task.name} feature, frame {k}",
            )  # fmt: skip
            np.testing.assert_allclose(
                sweep.jacobians[task.name][k], task.feature_jacobian(state), atol=1e-11,
                err_msg=f"{robot_name} {task.name} Jacobian, frame {k}",
            )  # fmt: skip
            for key, value in task.extras(state).items():
                np.testing.assert_allclose(
                    sweep.extras[task.name][key][k], value, atol=1e-12,
                    err_msg=f"{robot_name} {task.name} extra {key}, frame {k}",
                )  # fmt: skip
    assert set(sweep.extras) == {t.name for t in library if t.extras(state)}
    assert sweep.jacobians["posture"].strides[0] == 0  # a constant Jacobian stays a view


def test_a_sweep_without_jacobians_gives_the_same_features() -> None:
    robot = load_robot("talos")
    library = list(load_candidates(robot))
    q = _configurations("talos", 5, seed=2)
    motion = Motion(robot="talos", dt=0.005, q=q, joint_names=tuple(robot.joint_names))
    full = sweep_kinematics(robot, motion, library)
    bare = sweep_kinematics(robot, motion, library, jacobians=False)
    assert bare.jacobians == {} and bare.extras == {}
    for name in full.names:
        np.testing.assert_allclose(bare.features[name], full.features[name], atol=1e-12)


def test_the_pass_records_joint_positions_and_the_com() -> None:
    robot = load_robot("talos")
    q = _configurations("talos", 4, seed=3)
    joint = robot.model.getJointId("arm_right_1_joint")
    arrays = KinematicArrays(robot, q, com=True, joints=[joint])
    data = robot.model.createData()
    for k, configuration in enumerate(q):
        pin.forwardKinematics(robot.model, data, configuration)
        np.testing.assert_allclose(arrays.joint_positions[joint][k], data.oMi[joint].translation)
        np.testing.assert_allclose(
            arrays.com[k], pin.centerOfMass(robot.model, data, configuration), atol=1e-12
        )
        np.testing.assert_allclose(
            arrays.com_jacobian[k], pin.jacobianCenterOfMass(robot.model, data, configuration),
            atol=1e-12,
        )  # fmt: skip


def _rotation_vectors(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [np.logspace(-10, -2, 100), rng.uniform(0.0, np.pi, 100), np.pi - np.logspace(-8, -1, 100)]
    )
    return axes * angles[:, None]


def test_the_rotation_log_and_its_jacobian_match_pinocchio() -> None:
    omega = _rotation_vectors(4)
    rotations = np.array([pin.exp3(w) for w in omega])
    logs = so3_log(rotations)
    np.testing.assert_allclose(np.linalg.norm(logs, axis=1), np.linalg.norm(omega, axis=1),
                               atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(np.array([pin.exp3(w) for w in logs]), rotations, atol=1e-12)
    jacobians = so3_log_jacobian(omega)
    for rotation, jacobian in zip(rotations, jacobians, strict=True):
        np.testing.assert_allclose(jacobian, pin.Jlog3(rotation), atol=1e-7, rtol=1e-9)


def test_skew_matches_pinocchio() -> None:
    vectors = np.random.default_rng(5).normal(size=(20, 3))
    np.testing.assert_array_equal(skew(vectors), np.array([pin.skew(v) for v in vectors]))
