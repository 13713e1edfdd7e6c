"""Retargeting by inverse kinematics: recovers known motions of the model, reports its error,
and rejects maps that do not fit the recording or the model."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import MOCAP

from sotseq.human.bvh import Recording, read_bvh
from sotseq.human.retarget import (
    SkeletonMap,
    SkeletonMapError,
    choose_skeleton_map,
    default_skeleton_maps,
    load_skeleton_map,
    retarget,
)
from sotseq.robots.model import load_robot

REACH = MOCAP / "dataset-2_raise-up-right-hand_normal_001.bvh"
FRAMES = [
    "middle_thoracic_Z", "middle_cervical_Z", "right_clavicle_joint_X", "right_shoulder_Z",
    "right_elbow_Z", "right_wrist_Z", "left_clavicle_joint_X", "left_shoulder_Z", "left_elbow_Z",
    "left_wrist_Z", "right_hip_Z", "right_knee_Z", "right_ankle_Z", "left_hip_Z", "left_knee_Z",
    "left_ankle_Z",
]  # fmt: skip


@pytest.fixture(scope="module")
def human():
    return load_robot("human")


def _joint_trajectory(robot, frames: int, seed: int) -> np.ndarray:
    """A smooth motion of the model: every joint swings about the reference within its limits,
    the root sways and turns."""
    rng = np.random.default_rng(seed)
    model = robot.model
    t = np.linspace(0.0, 2.0, frames)
    q = np.tile(robot.reference_posture, (frames, 1))
    low, high = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    centre = np.clip(q[0, 7:], low + 0.3, high - 0.3)
    amplitude = np.minimum(0.3, np.minimum(centre - low, high - centre) - 0.05)
    phase = rng.uniform(0, 2 * np.pi, len(centre))
    q[:, 7:] = centre + amplitude * np.sin(2 * np.pi * 0.5 * t[:, None] + phase)
    for k, time in enumerate(t):
        base = pin.XYZQUATToSE3(robot.reference_posture[:7])
        turn = pin.rpy.rpyToMatrix(0.0, 0.0, 0.4 * time)
        place = pin.SE3(turn @ base.rotation, base.translation + np.array([0.1 * time, 0.0, 0.0]))
        q[k, :7] = pin.SE3ToXYZQUAT(place)
    return q


def _recording_of(robot, q: np.ndarray, unit: float = 1.0) -> Recording:
    """The world positions of the mapped frames, as a recording with the model's tree."""
    model, data = robot.model, robot.create_data()
    ids = [model.getFrameId(name) for name in FRAMES]
    positions = np.empty((len(q), len(FRAMES), 3))
    for k, config in enumerate(q):
        pin.framesForwardKinematics(model, data, config)
        positions[k] = [data.oMf[i].translation for i in ids]
    joint_of = {model.frames[ids[i]].parentJoint: i for i in range(len(FRAMES))}
    parents = []
    for i in ids:
        joint = model.parents[model.frames[i].parentJoint]
        while joint > 0 and joint not in joint_of:
            joint = model.parents[joint]
        parents.append(joint_of.get(joint, -1))
    return Recording(
        source="synthetic",
        joint_names=tuple(f"bvh_{n}" for n in FRAMES),
        parents=tuple(parents),
        positions=positions / unit,
        frame_time=0.01,
        units="test",
        unit_scale=1.0,
    )


def _map() -> SkeletonMap:
    return SkeletonMap(name="synthetic", joints={f"bvh_{n}": n for n in FRAMES})


def test_retargeting_recovers_a_motion_of_the_model_itself(human) -> None:
    q = _joint_trajectory(human, 120, seed=1)
    result = retarget(_recording_of(human, q), human, _map())
    assert result.scale == pytest.approx(1.0, rel=1e-9)
    assert result.mean_error < 1e-3, result.joint_errors()  # positions matched to < 1 mm
    assert result.max_error < 5e-3
    assert result.motion.n_frames == 120 and result.motion.dt == pytest.approx(0.01)
    # the root is found to within a cm; its pitch about the hip axis is not observable from
    # joint positions (both hip joints lie on that axis and the lumbar joints compensate)
    for k in (0, 60, 119):
        true = pin.XYZQUATToSE3(q[k, :7])
        found = pin.XYZQUATToSE3(result.motion.q[k, :7])
        assert np.linalg.norm(found.translation - true.translation) < 0.01
        a, b = true.rotation[:2, 0], found.rotation[:2, 0]  # forward axis, seen from above
        assert abs(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)) < 0.02


def test_retargeting_scales_a_smaller_actor_onto_the_model(human) -> None:
    q = _joint_trajectory(human, 40, seed=2)
    result = retarget(_recording_of(human, q, unit=1.25), human, _map())
    assert result.scale == pytest.approx(1.25, rel=1e-6)  # bone lengths were all ÷ 1.25
    assert result.mean_error < 1e-3


def test_errors_report_each_joint(human) -> None:
    q = _joint_trajectory(human, 30, seed=3)
    recording = _recording_of(human, q)
    moved = recording.positions.copy()
    moved[:, FRAMES.index("right_wrist_Z"), 2] += 0.5  # a hand the arm cannot follow
    shifted = Recording(**{**recording.__dict__, "positions": moved})
    result = retarget(shifted, human, _map())
    errors = result.joint_errors()
    assert errors["bvh_right_wrist_Z"] == max(errors.values())
    assert errors["bvh_right_wrist_Z"] > 0.05
    report = result.report()
    assert report["skeleton_map"] == "synthetic" and report["frames"] == 30
    assert json.dumps(report, allow_nan=False)


def test_human_reference_posture_stands_z_up_facing_x(human) -> None:
    data = human.create_data()
    pin.framesForwardKinematics(human.model, data, human.reference_posture)
    where = {n: data.oMf[human.frame_id(n)].translation for n in ("left_foot", "right_foot",
             "left_hand", "right_hand", "middle_head", "gaze")}  # fmt: skip
    assert where["left_foot"][2] == pytest.approx(0.07, abs=1e-6)  # ankles at 7 cm
    assert where["middle_head"][2] > 1.4
    assert where["left_hand"][1] > 0.15 > -0.15 > where["right_hand"][1]  # left is +y
    assert where["gaze"][0] > where["middle_head"][0]  # eyes in front: facing +x


def test_a_map_naming_joints_the_recording_lacks_says_which(human) -> None:
    recording = _recording_of(human, _joint_trajectory(human, 10, seed=0))
    wrong = SkeletonMap(name="other", joints={"Hips": "root_joint", "bvh_right_knee_Z": "x",
                                                "Spine": "y"})  # fmt: skip
    with pytest.raises(SkeletonMapError, match="lacks the mapped joints Hips, Spine"):
        retarget(recording, human, wrong)
    with pytest.raises(SkeletonMapError, match="matches no shipped skeleton map"):
        choose_skeleton_map(recording)


def test_a_map_naming_frames_the_model_lacks_says_which(human) -> None:
    recording = _recording_of(human, _joint_trajectory(human, 10, seed=0))
    joints = {**_map().joints, "bvh_right_knee_Z": "right_knee_of_a_robot"}
    with pytest.raises(SkeletonMapError, match="does not have: right_knee_of_a_robot"):
        retarget(recording, human, SkeletonMap(name="bad", joints=joints))


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ([1, 2], "must be a JSON object"),
        ({"schema": "other/v9", "joints": {}}, "unsupported skeleton map schema"),
        ({"joints": {"a": "b"}}, "at least 3"),
        ({"joints": {"a": "f", "b": "f", "c": "g"}}, "same model frame"),
        ({"joints": {"a": "f", "b": "g", "c": 3}}, "at least 3"),
        ({"joints": {"a": "f", "b": "g", "c": "h"}, "effectors": ["x"]}, "'effectors'"),
    ],
)
def test_malformed_skeleton_maps_are_rejected(tmp_path, document, message) -> None:
    path = tmp_path / "map.json"
    path.write_text(json.dumps(document))
    with pytest.raises(SkeletonMapError, match=message):
        load_skeleton_map(path)


def test_unreadable_skeleton_map_files(tmp_path) -> None:
    with pytest.raises(SkeletonMapError, match="does not exist"):
        load_skeleton_map(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(SkeletonMapError, match="cannot read skeleton map"):
        load_skeleton_map(tmp_path / "bad.json")


def test_shipped_maps_name_frames_of_the_human_model(human) -> None:
    maps = default_skeleton_maps()
    assert {m.name for m in maps} >= {"bandai-namco", "cmu", "mixamo"}
    for skeleton in maps:
        missing = [f for f in skeleton.joints.values() if not human.model.existFrame(f)]
        assert not missing, (skeleton.name, missing)
        assert set(skeleton.effectors) == {"right_hand", "left_hand", "right_foot", "left_foot",
                                           "root", "left_hip", "right_hip", "head",
                                           "right_shoulder", "right_elbow",
                                           "left_shoulder", "left_elbow"}  # fmt: skip


@pytest.mark.skipif(not REACH.is_file(), reason="motion-capture clips not available")
def test_the_reach_clip_retargets_within_a_few_centimetres(human) -> None:
    recording = read_bvh(REACH)
    assert choose_skeleton_map(recording).name == "bandai-namco"
    result = retarget(recording, human)
    errors = result.joint_errors()
    assert result.mean_error < 0.05
    assert errors["Hand_R"] < 0.025 and errors["Hand_L"] < 0.025  # the hands are what counts
    assert 1.0 < result.scale < 1.4  # the actor is smaller than the model
    assert result.motion.robot == "human" and result.motion.n_frames == recording.n_frames
