"""Motion validation and the JSON / NPZ / CSV file contracts."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from sotseq.errors import MotionError, MotionFileError, UnknownJointError, UnknownRobotError
from sotseq.io.motion_files import motion_from_json, motion_to_json, read_motion, write_motion
from sotseq.motion import make_motion


@pytest.mark.parametrize("suffix", [".npz", ".json", ".csv"])
def test_round_trip_keeps_q_dt_contacts(tmp_path: Path, reach_motion, suffix: str) -> None:
    path = write_motion(reach_motion, tmp_path / f"m{suffix}")
    back = read_motion(path)
    assert back.robot == "talos"
    assert back.q.shape == reach_motion.q.shape
    np.testing.assert_array_equal(back.q, reach_motion.q)
    assert back.dt == pytest.approx(reach_motion.dt, rel=1e-12)
    assert back.contacts == reach_motion.contacts
    if suffix != ".csv":  # CSV carries no truth
        assert back.truth == reach_motion.truth


def test_npz_contract_fields(tmp_path: Path, reach_motion) -> None:
    path = write_motion(reach_motion, tmp_path / "m.npz")
    with np.load(path, allow_pickle=False) as archive:
        assert set(archive.files) >= {"q", "dt", "robot", "joint_names", "truth", "schema"}
        assert archive["q"].dtype == np.float64
        assert archive["q"].shape == (601, 39)
        assert float(archive["dt"]) == 0.005
        assert str(archive["robot"]) == "talos"
        truth = json.loads(str(archive["truth"]))
    task = truth["segments"][0]["tasks"][0]
    assert set(task) >= {"name", "kind", "frame", "target", "gain", "priority"}


def test_joint_names_map_another_order(talos, reach_motion) -> None:
    names = list(talos.joint_names)
    rng = np.random.default_rng(0)
    order = rng.permutation(len(names))
    shuffled = np.hstack([reach_motion.q[:, :7], reach_motion.q[:, 7:][:, order]])
    motion = make_motion(talos, shuffled, dt=0.005, joint_names=[names[i] for i in order])
    np.testing.assert_array_equal(motion.q, reach_motion.q)


def test_fixed_base_motion_gets_reference_root(talos, reach_motion) -> None:
    motion = make_motion(talos, reach_motion.q[:, 7:], dt=0.005)
    np.testing.assert_array_equal(motion.q[:, :7], np.tile(talos.reference_posture[:7], (601, 1)))


def test_jittery_timestamps_are_resampled(talos, reach_motion) -> None:
    rng = np.random.default_rng(1)
    stamps = reach_motion.times + rng.uniform(-1e-4, 1e-4, reach_motion.n_frames)
    stamps[0], stamps[-1] = 0.0, reach_motion.duration
    motion = make_motion(talos, reach_motion.q, timestamps=stamps)
    assert motion.dt == pytest.approx(0.005, rel=1e-2)
    assert abs(motion.n_frames - reach_motion.n_frames) <= 1
    assert np.allclose(np.linalg.norm(motion.q[:, 3:7], axis=1), 1.0)


def test_quaternion_slightly_off_is_normalised(talos, reach_motion) -> None:
    q = reach_motion.q.copy()
    q[:, 3:7] *= 1.001
    motion = make_motion(talos, q, dt=0.005)
    np.testing.assert_allclose(np.linalg.norm(motion.q[:, 3:7], axis=1), 1.0)


def _bad_inputs(talos, q):
    names = list(talos.joint_names)
    nan = q.copy()
    nan[5, 10] = np.nan
    inf = q.copy()
    inf[0, 0] = np.inf
    quat = q.copy()
    quat[3, 3:7] = [0, 0, 0, 2]
    return {
        "nan": (dict(q=nan, dt=0.005), r"NaN or infinite.*frame 5, column 10"),
        "inf": (dict(q=inf, dt=0.005), r"NaN or infinite"),
        "wrong width": (dict(q=q[:, :20], dt=0.005), r"20 columns.*nq = 39"),
        "one frame": (dict(q=q[:1], dt=0.005), r"at least 2 frames, got 1"),
        "empty": (dict(q=np.zeros((0, 39)), dt=0.005), r"the motion is empty"),
        "1-D": (dict(q=q[0], dt=0.005), r"2-D"),
        "dt zero": (dict(q=q, dt=0.0), r"dt must be a sampling period in \[1e-05, 1\] s"),
        "dt negative": (dict(q=q, dt=-0.01), r"dt must be a sampling period in \[1e-05, 1\] s"),
        "no timing": (dict(q=q), r"needs 'dt' or 'timestamps'"),
        "non-monotonic": (
            dict(q=q[:4], timestamps=[0.0, 0.01, 0.005, 0.02]),
            r"increase strictly; frame 2",
        ),
        "timestamps length": (dict(q=q[:4], timestamps=[0.0, 0.01]), r"one per frame"),
        "quaternion": (dict(q=quat, dt=0.005), r"quaternion.*norm 2 at frame 3"),
        "missing joints": (dict(q=q[:, :-1], dt=0.005, joint_names=names[:-1]), r"lacks 1"),
        "duplicate joints": (
            dict(q=q, dt=0.005, joint_names=[*names[:-1], names[0]]),
            r"more than once",
        ),
        "too long": (dict(q=q, dt=0.005, max_frames=100), r"601 frames; the limit is 100"),
    }


BAD = [
    "nan", "inf", "wrong width", "one frame", "empty", "1-D", "dt zero", "dt negative",
    "no timing", "non-monotonic", "timestamps length", "quaternion", "missing joints",
    "duplicate joints", "too long",
]  # fmt: skip


@pytest.mark.parametrize("case", BAD)
def test_bad_motion_rejected_with_message(talos, reach_motion, case: str) -> None:
    kwargs, message = _bad_inputs(talos, reach_motion.q)[case]
    with pytest.raises(MotionError, match=message):
        make_motion(talos, **kwargs)


def test_unknown_joint_name_lists_known(talos, reach_motion) -> None:
    names = list(talos.joint_names)
    names[3] = "elbow_of_nobody"
    with pytest.raises(UnknownJointError, match=r"unknown joint 'elbow_of_nobody'; known: arm_"):
        make_motion(talos, reach_motion.q, dt=0.005, joint_names=names)


def test_json_document_errors(reach_motion) -> None:
    document = motion_to_json(reach_motion)
    with pytest.raises(UnknownRobotError, match="unknown robot 'hrp2'; known: g1, human"):
        motion_from_json({**document, "robot": "hrp2"})
    with pytest.raises(MotionFileError, match="no 'q'"):
        motion_from_json({k: v for k, v in document.items() if k != "q"})
    with pytest.raises(MotionFileError, match="schema"):
        motion_from_json({**document, "schema": "sotseq/motion/v9"})
    with pytest.raises(MotionFileError, match="names no robot"):
        motion_from_json({k: v for k, v in document.items() if k != "robot"})
    with pytest.raises(MotionError, match="numeric"):
        motion_from_json({**document, "q": [["a", "b"], ["c", "d"]]})


def test_corrupt_files_rejected(tmp_path: Path, reach_motion) -> None:
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(MotionFileError, match="cannot read NPZ"):
        read_motion(tmp_path / "bad.npz")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(MotionFileError, match="cannot read JSON"):
        read_motion(tmp_path / "bad.json")
    (tmp_path / "bad.csv").write_text("# robot: talos\ntime,root_x\n0.0,abc\n")
    with pytest.raises(MotionFileError, match="non-numeric"):
        read_motion(tmp_path / "bad.csv")
    (tmp_path / "norobot.csv").write_text("time,a\n0,1\n")
    with pytest.raises(MotionFileError, match="names no robot"):
        read_motion(tmp_path / "norobot.csv")
    with pytest.raises(MotionFileError, match=r"unsupported motion file 'm\.bvhx'"):
        read_motion(tmp_path / "m.bvhx")
    with pytest.raises(MotionFileError, match="does not exist"):
        read_motion(tmp_path / "absent.npz")


def test_pickled_npz_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "pickled.npz"
    np.savez(path, q=np.array([object()], dtype=object), dt=0.005, robot="talos")
    with pytest.raises(MotionFileError, match="cannot read NPZ"):
        read_motion(path)


def test_write_is_atomic_and_leaves_no_temporary(tmp_path: Path, reach_motion) -> None:
    path = tmp_path / "m.npz"
    path.write_bytes(b"old content")
    write_motion(reach_motion, path)
    assert read_motion(path).n_frames == 601
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # the mode a plain open() gives
