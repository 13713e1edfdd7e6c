"""ROS bags in: real bags written with rosbags' writers (ROS 1, ROS 2 sqlite3, ROS 2 mcap) from a
simulated motion, read back to within interpolation error; bad bags refused in one line.

The bags publish the reach motion (200 Hz) at unevenly spaced frames (steps of 1, 2 or 3
frames: a median of 100 Hz), the joint list shuffled, with the floating base on four topics
(Odometry, PoseStamped, PoseWithCovarianceStamped, TF) at frames of their own. Read back at
the median rate, every frame falls on a simulated frame: the truth is known there, exactly.
The error bound between two published frames a < b is the linear-interpolation bound
max|Δ²q| (b − a)² / 8, with Δ²q the simulated motion's second differences (for a sampled
sequence it holds as it does for max|q̈| h²/8); at a published frame the error is rounding.
"""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from rosbag_samples import (
    KINDS,
    ODOMETRY,
    POSE,
    POSE_COVARIANCE,
    START_NS,
    TF,
    BagMessages,
    Topic,
    bag_path,
    base_topic,
    joint_topic,
    stamps_of,
    uneven_frames,
    write_topics,
)

from sotseq.cli import build_parser, main
from sotseq.cli.options import bag_options
from sotseq.errors import BagError, BagTopicError, MotionError, MotionFileError, MotionTooLongError
from sotseq.identification import identify_stack
from sotseq.io.bags import BagOptions, load_joint_map, read_bag
from sotseq.io.motion_files import read_motion, write_motion
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import load_robot

SEED = 20240617
BASE_TOPICS = {"/odom": ODOMETRY, "/pose": POSE, "/pose_cov": POSE_COVARIANCE, "/tf": TF}
ROUNDING = 1e-9  # [rad, m] the error at a published frame: float rounding only
CURVATURE = 1e-3  # relative slack of the root's bound: SE(3) is curved, Δ² is taken in charts


@pytest.fixture(scope="module")
def published(reach_motion):
    """The frames the joint and the base topics publish, and the joint order (seeded)."""
    print(f"seed {SEED}")
    rng = np.random.default_rng(SEED)
    joints = uneven_frames(reach_motion.n_frames, SEED)
    base = uneven_frames(reach_motion.n_frames, SEED + 1)
    order = rng.permutation(len(reach_motion.joint_names))
    return joints, base, order


def _topics(kind: str, motion, published) -> list[Topic]:
    joints, base, order = published
    topics = [joint_topic(kind, motion, joints, stamps_of(joints, motion.dt), order)]
    for name, msgtype in BASE_TOPICS.items():
        stamps = stamps_of(base, motion.dt)
        topics.append(base_topic(kind, motion.q[base, :7], stamps, msgtype, name))
    return topics


@pytest.fixture(scope="module")
def bags(tmp_path_factory, reach_motion, published):
    """A bag of each kind: the joints and the four base topics."""
    folder = tmp_path_factory.mktemp("bags")
    return {k: write_topics(folder, k, _topics(k, reach_motion, published), k) for k in KINDS}


def _bounds(published_frames: np.ndarray, frames: np.ndarray, second: np.ndarray):
    """``(len(frames), width)``: the interpolation bound at each of ``frames`` between the
    published frames around it, from the second differences ``second: (T, width)``."""
    after = np.clip(np.searchsorted(published_frames, frames, side="right"), 1, None)
    bounds = np.zeros((len(frames), second.shape[1]))
    for i, (frame, a, b) in enumerate(
        zip(
            frames,
            published_frames[after - 1],
            published_frames[np.minimum(after, len(published_frames) - 1)],
            strict=True,
        )
    ):
        if frame not in (a, b):
            bounds[i] = second[a + 1 : b].max(axis=0) * (b - a) ** 2 / 8
    return bounds


def _joint_second_differences(motion) -> np.ndarray:
    q = motion.q[:, 7:]
    second = np.zeros_like(q)
    second[1:-1] = np.abs(q[2:] - 2 * q[1:-1] + q[:-2])
    return second


def _root_second_differences(robot, motion) -> np.ndarray:
    q = motion.q
    steps = np.array([pin.difference(robot.model, a, b)[:6] for a, b in itertools.pairwise(q)])
    second = np.zeros((motion.n_frames, 6))
    second[1:-1] = np.abs(steps[1:] - steps[:-1])
    return second


def _simulated_frames(read, truth) -> np.ndarray:
    """The simulated frame of each frame read (the grid falls on simulated frames)."""
    start = read.report.trimmed[0] if read.report.trimmed else 0.0
    frames = np.rint((start + read.motion.times) / truth.dt).astype(int)
    assert np.allclose(frames * truth.dt, start + read.motion.times, atol=1e-9)
    return frames


# -- round trips --------------------------------------------------------------------------------


@pytest.mark.parametrize("base", list(BASE_TOPICS))
@pytest.mark.parametrize("kind", KINDS)
def test_round_trip_recovers_q_within_interpolation_error(
    bags, reach_motion, published, talos, kind, base
) -> None:
    joints, base_frames, _ = published
    read = read_bag(bags[kind], base_topic=base)
    motion, report = read.motion, read.report
    frames = _simulated_frames(read, reach_motion)
    assert motion.dt == pytest.approx(2 * reach_motion.dt, abs=1e-15)  # the median rate
    assert report.messages == len(joints) and report.stamps == "header"
    assert report.robot == "talos" and report.robot_guessed
    assert len(report.joints) == 32 and not report.extra and not report.held
    assert report.base.kind == "topic" and report.base.msgtype == BASE_TOPICS[base]
    assert report.base.frame == "base_link" and report.base.parent_frame == "odom"
    assert {t.name for t in report.topics} == {"/joint_states", *BASE_TOPICS}
    # the span read is the one both topics cover (each has its own uneven frames)
    last = min(joints[-1], base_frames[-1]) * reach_motion.dt
    assert read.motion.duration == pytest.approx(np.floor(last / motion.dt + 1e-9) * motion.dt)
    # joints: within the bound, exact where a message was published
    bound = _bounds(joints, frames, _joint_second_differences(reach_motion))
    error = np.abs(motion.q[:, 7:] - reach_motion.q[frames, 7:])
    assert np.all(error <= bound + ROUNDING), float(np.max(error - bound))
    assert np.max(bound) > 1e-5  # the bound is not vacuous: the frames between are tested
    # the root, in the tangent space of SE(3), within its own topic's bound
    root_bound = _bounds(base_frames, frames, _root_second_differences(talos, reach_motion))
    truth = reach_motion.q[frames]
    root_error = np.abs(
        [pin.difference(talos.model, a, b)[:6] for a, b in zip(truth, motion.q, strict=True)]
    )
    assert np.all(root_error <= root_bound * (1 + CURVATURE) + ROUNDING)


def test_single_storage_files_and_metadata_read_like_the_folder(bags) -> None:
    folder = read_bag(bags["mcap"], base_topic="/odom").motion
    for path in (
        bag_path(bags["mcap"].parent, "mcap", "mcap", single_file=True),
        bags["mcap"] / "metadata.yaml",
    ):
        assert np.array_equal(read_bag(path, base_topic="/odom").motion.q, folder.q)
    sqlite = read_bag(
        bag_path(bags["sqlite3"].parent, "sqlite3", "sqlite3", single_file=True), base_topic="/odom"
    )
    assert sqlite.report.storage == "ROS 2 SQLite file"
    assert np.array_equal(sqlite.motion.q, folder.q)


def test_without_a_base_topic_the_feet_stay_on_the_ground(bags, reach_motion, published, talos):
    read = read_bag(bags["ros1"])
    motion, report = read.motion, read.report
    assert report.base.kind == "feet" and report.base.lift == 0.0
    assert motion.contacts == ("left_foot", "right_foot")
    assert any("/odom" in note for note in report.notes)  # the pose topics it could have read
    data = talos.create_data()
    pin.framesForwardKinematics(talos.model, data, talos.reference_posture)
    soles = [talos.frame_id(f) for f in ("left_sole_link", "right_sole_link")]
    reference = [data.oMf[i].copy() for i in soles]
    drift = 0.0  # how far the simulation's own soles move (its contact tasks are not exact)
    for q in reach_motion.q:
        pin.framesForwardKinematics(talos.model, data, q)
        drift = max(
            drift,
            *(
                np.linalg.norm(pin.log6(r.inverse() * data.oMf[i]).vector)
                for r, i in zip(reference, soles, strict=True)
            ),
        )
    # each sole stays at its reference placement but for the simulation's drift and, between
    # published frames, the interpolation error of the leg joints (each moves a sole by at
    # most its error times 1.2 m, the longest lever from a leg joint to a sole)
    frames = _simulated_frames(read, reach_motion)
    legs = [i for i, n in enumerate(reach_motion.joint_names) if n.startswith("leg_")]
    bound = _bounds(published[0], frames, _joint_second_differences(reach_motion))
    allowed = 2 * drift + 1.2 * bound[:, legs].sum(axis=1) + ROUNDING
    for q, limit in zip(motion.q, allowed, strict=True):
        pin.framesForwardKinematics(talos.model, data, q)
        gaps = [
            np.linalg.norm(pin.log6(r.inverse() * data.oMf[i]).vector)
            for r, i in zip(reference, soles, strict=True)
        ]
        assert max(gaps) <= limit
    assert report.base.feet_disagreement <= 2 * np.max(allowed)
    # at the published frames the joints are exact: the root is the simulated one, but for
    # the drift carried along the leg (≤ 1.2 m from the sole to the root)
    exact = np.isin(frames, published[0])
    error = np.linalg.norm(motion.q[exact, :3] - reach_motion.q[frames[exact], :3], axis=1)
    assert np.max(error) <= drift * (1 + 1.2) + ROUNDING


def test_the_identified_stack_equals_that_of_the_npz(bags, reach_motion, talos) -> None:
    library = load_candidates(talos)
    expected = identify_stack(reach_motion, library)
    from_bag = identify_stack(
        read_motion(bags["mcap"], bag=BagOptions(base_topic="/odom")), library
    )
    assert (
        [t.name for t in from_bag.tasks]
        == [t.name for t in expected.tasks]
        == ["right_hand", "left_hand"]
    )
    for got, want in zip(from_bag.tasks, expected.tasks, strict=True):
        assert np.allclose(got.target, want.target, atol=2e-3)
        assert got.gain == pytest.approx(want.gain, rel=0.02)


def test_a_pose_of_another_frame_is_carried_to_the_root(tmp_path, reach_motion, published, talos):
    joints, _, order = published
    data = talos.create_data()
    torso = talos.frame_id("torso_2_link")
    poses = []
    for q in reach_motion.q[joints]:
        pin.framesForwardKinematics(talos.model, data, q)
        poses.append(pin.SE3ToXYZQUAT(data.oMf[torso]))
    stamps = stamps_of(joints, reach_motion.dt)
    bag = write_topics(tmp_path, "mcap", [
        joint_topic("mcap", reach_motion, joints, stamps, order),
        base_topic("mcap", np.array(poses), stamps, TF, "/tf", child="torso_2_link"),
    ])  # fmt: skip
    read = read_bag(bag, base_topic="/tf", base_frame="torso_2_link")
    assert read.report.base.frame == "torso_2_link"
    frames = _simulated_frames(read, reach_motion)
    exact = np.isin(frames, joints)
    assert np.allclose(read.motion.q[exact], reach_motion.q[frames[exact]], atol=ROUNDING)


CONTINUOUS_URDF = """<robot name="wheel">
  <link name="base"/><link name="arm"/><link name="wheel"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="arm"/><child link="wheel"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 0 1"/></joint>
</robot>
"""


def test_a_continuous_joint_is_interpolated_along_its_angle(tmp_path) -> None:
    urdf = tmp_path / "wheel.urdf"
    urdf.write_text(CONTINUOUS_URDF)
    build = BagMessages("ros1")
    times = np.cumsum(np.r_[0.0, np.tile([0.01, 0.02, 0.03], 40)])  # uneven, median 0.02 s
    angle = 0.5 + 3.0 * times  # turns past ±π
    messages = [
        (
            START_NS + round(t * 1e9),
            build.joint_state(START_NS + round(t * 1e9), ["spin", "shoulder"], [a, 0.1 * t]),
        )
        for t, a in zip(times, angle, strict=True)
    ]
    bag = write_topics(
        tmp_path, "ros1", [Topic("/joint_states", "sensor_msgs/msg/JointState", messages)]
    )
    read = read_bag(bag, robot=str(urdf))
    robot = load_robot(str(urdf))
    spin = robot.model.joints[robot.model.getJointId("spin")].idx_q
    q, t = read.motion.q, read.motion.times
    assert read.report.base.kind == "reference" and read.motion.dt == pytest.approx(0.02)
    assert np.allclose(
        np.arctan2(q[:, spin + 1], q[:, spin]), np.angle(np.exp(1j * (0.5 + 3.0 * t))), atol=1e-9
    )
    assert np.allclose(np.hypot(q[:, spin], q[:, spin + 1]), 1.0)


# -- what is reported ---------------------------------------------------------------------------


def _named_bag(tmp_path, motion, published, names, kind="sqlite3", drop=()):
    """The reach joints under other ``names``, without the joints at indices ``drop``."""
    joints, _, order = published
    kept = [i for i in order if i not in drop]
    topic = joint_topic(kind, motion, joints, stamps_of(joints, motion.dt), kept, names=names)
    return write_topics(tmp_path, kind, [topic], name="named")


def test_renamed_joints_are_refused_with_the_hint_and_read_with_a_joint_map(
    tmp_path, reach_motion, published
):
    names = list(reach_motion.joint_names)
    renamed = {f"talos/{names[i]}": names[i] for i in (0, 5)}
    for bag_name, model_name in renamed.items():
        names[names.index(model_name)] = bag_name
    bag = _named_bag(tmp_path, reach_motion, published, names)
    with pytest.raises(
        BagError, match=r"lacks 2 of the 32 joints of robot 'talos'.*talos/.*--joint-map"
    ):
        read_bag(bag)
    path = tmp_path / "map.json"
    path.write_text(json.dumps(renamed))
    read = read_bag(bag, joint_map=path)
    assert read.report.renamed == renamed and len(read.report.joints) == 32
    plain = read_bag(_named_bag(tmp_path / "p", reach_motion, published, None))
    assert np.array_equal(read.motion.q, plain.motion.q)


def test_extra_joints_are_refused_unless_ignored(tmp_path, reach_motion, published) -> None:
    joints, _, order = published
    build = BagMessages("mcap")
    names = [*(reach_motion.joint_names[i] for i in order), "gripper_left_inner_double_joint"]
    messages = [
        (s, build.joint_state(s, names, np.r_[reach_motion.q[f, 7:][order], 0.3]))
        for f, s in zip(joints, stamps_of(joints, reach_motion.dt), strict=True)
    ]
    bag = write_topics(
        tmp_path, "mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", messages)]
    )
    read = read_bag(bag, ignore_extra_joints=True)
    assert read.report.extra == ("gripper_left_inner_double_joint",)
    with pytest.raises(BagError, match=r"gripper_left_inner_double_joint.*joint map"):
        read_bag(bag)


def test_missing_joints_are_refused_unless_held(tmp_path, reach_motion, published, talos) -> None:
    bag = _named_bag(tmp_path, reach_motion, published, None, drop=(3, 4))
    missing = [reach_motion.joint_names[i] for i in (3, 4)]
    with pytest.raises(
        BagError, match=f"lacks 2 of the 32 joints of robot 'talos'.*{missing[0]}.*--hold-missing"
    ):
        read_bag(bag)
    read = read_bag(bag, hold_missing=True)
    assert sorted(read.report.held) == sorted(missing)
    for name in missing:
        index = talos.model.joints[talos.model.getJointId(name)].idx_q
        assert np.all(read.motion.q[:, index] == talos.reference_posture[index])


def test_zero_header_stamps_fall_back_to_receive_times(tmp_path, reach_motion, published) -> None:
    joints, _, order = published
    stamps = stamps_of(joints, reach_motion.dt)
    topic = joint_topic("ros1", reach_motion, joints, stamps, order, header_ns=[0] * len(joints))
    read = read_bag(write_topics(tmp_path, "ros1", [topic]))
    assert read.report.stamps == "receive" and "receive times" in read.report.notes[0]
    assert read.motion.dt == pytest.approx(2 * reach_motion.dt)


def test_gaps_are_reported_with_their_times(tmp_path, reach_motion) -> None:
    frames = np.r_[np.arange(0, 200, 2), np.arange(260, 600, 2)]  # 0.3 s missing after 0.99 s
    stamps = stamps_of(frames, reach_motion.dt)
    topic = joint_topic("mcap", reach_motion, frames, stamps, range(32))
    report = read_bag(write_topics(tmp_path, "mcap", [topic])).report
    assert len(report.gaps) == 1
    assert report.gaps[0].t_start == pytest.approx(0.99) and report.gaps[
        0
    ].duration == pytest.approx(0.31)
    assert report.to_json()["gaps"] == [
        {"t_start": report.gaps[0].t_start, "duration": report.gaps[0].duration}
    ]


def test_a_chosen_rate_and_the_frame_limit(bags) -> None:
    read = read_bag(bags["ros1"], base_topic="/odom", rate=50)
    assert read.motion.dt == pytest.approx(0.02) and read.report.rate == pytest.approx(50)
    with pytest.raises(MotionTooLongError, match="limit is 100"):
        read_bag(bags["ros1"], max_frames=100)


# -- bad bags: one clear line each ----------------------------------------------------------------


def _truncated(tmp_path: Path, bag: Path) -> Path:
    copy = tmp_path / ("cut" + (".bag" if bag.suffix == ".bag" else ""))
    if bag.is_dir():
        shutil.copytree(bag, copy)
        storage = next(p for p in copy.iterdir() if p.suffix in (".mcap", ".db3"))
    else:
        shutil.copy(bag, copy)
        storage = copy
    data = storage.read_bytes()
    storage.write_bytes(data[: len(data) * 3 // 5])
    return copy


def _bad_stamps(tmp_path, motion, published, kind="mcap", equal=False):
    joints, _, order = published
    stamps = stamps_of(joints, motion.dt)
    headers = list(stamps)
    headers[10], headers[11] = (headers[10], headers[10]) if equal else (headers[11], headers[10])
    return write_topics(
        tmp_path, kind, [joint_topic(kind, motion, joints, stamps, order, header_ns=headers)]
    )


def _with_nan(tmp_path, motion, published):
    joints, _, order = published
    build = BagMessages("sqlite3")
    names = [motion.joint_names[i] for i in order]
    messages = []
    for k, (f, s) in enumerate(zip(joints, stamps_of(joints, motion.dt), strict=True)):
        positions = motion.q[f, 7:][order].copy()
        if k == 7:
            positions[2] = np.nan
        messages.append((s, build.joint_state(s, names, positions)))
    return write_topics(
        tmp_path, "sqlite3", [Topic("/joint_states", "sensor_msgs/msg/JointState", messages)]
    )


def _empty_topic(tmp_path, motion, published):
    joints, _, order = published
    stamps = stamps_of(joints, motion.dt)
    return write_topics(tmp_path, "ros1", [
        Topic("/joint_states", "sensor_msgs/msg/JointState", []),
        joint_topic("ros1", motion, joints, stamps, order, topic="/other_joints"),
    ])  # fmt: skip


def _garbage(tmp_path, *_):
    path = tmp_path / "noise.mcap"
    path.write_bytes(b"\x00not a bag at all" * 8)
    return path


def _misnamed(tmp_path, motion, published):
    """An MCAP storage file named .bag."""
    joints, _, order = published
    topic = joint_topic("mcap", motion, joints, stamps_of(joints, motion.dt), order)
    storage = next(write_topics(tmp_path / "m", "mcap", [topic]).glob("*.mcap"))
    return storage.rename(tmp_path / "misnamed.bag")


# (name, bag maker, read_bag options, exception, fragments of the message)
BAD_BAGS = [
    (
        "no such topic",
        "bag",
        {"topic": "/joints"},
        BagTopicError,
        [
            "no topic '/joints'",
            "/joint_states (sensor_msgs/msg/JointState, ",
            "/odom (nav_msgs/msg/Odometry",
        ],
    ),
    (
        "topic of another type",
        "bag",
        {"topic": "/odom"},
        BagTopicError,
        [
            "/odom",
            "carries nav_msgs/msg/Odometry, not sensor_msgs/msg/JointState",
            "JointState topics here: /joint_states",
        ],
    ),
    (
        "base topic of another type",
        "bag",
        {"base_topic": "/joint_states"},
        BagTopicError,
        ["carries sensor_msgs/msg/JointState, not nav_msgs/msg/Odometry or"],
    ),
    (
        "joint the model lacks",
        "renamed",
        {},
        BagError,
        ["joints of robot 'talos'", "model lacks: talos/", "joint map"],
    ),
    (
        "joint the model lacks (renamed)",
        "renamed",
        {},
        BagError,
        ["lacks 1 of the 32 joints of robot 'talos'", "talos/", "--joint-map"],
    ),
    ("truncated file", "truncated", {}, BagError, ["cannot read ROS bag", "truncated or corrupt"]),
    (
        "non-monotonic stamps",
        "swapped",
        {},
        BagError,
        ["header stamps of /joint_states", "do not increase: message 11"],
    ),
    ("repeated stamps", "repeated", {}, BagError, ["do not increase: message 11"]),
    ("empty topic", "empty", {}, BagError, ["topic /joint_states", "has no messages"]),
    ("NaN position", "nan", {}, BagError, ["is nan in message 7 of /joint_states"]),
    ("not a bag", "garbage", {}, BagError, ["is not a ROS bag", "starts with"]),
    ("misnamed storage", "misnamed", {}, BagError, ["holds an MCAP file: name it *.mcap"]),
    (
        "TF without the child frame",
        "bag",
        {"base_topic": "/tf", "base_frame": "pelvis"},
        BagError,
        ["0 transform(s) of the child frame 'pelvis'", "base_link"],
    ),
    (
        "none of the robot's joints",
        "bag",
        {"robot": "g1", "hold_missing": True},
        BagError,
        ["has none of the joints of robot 'g1'"],
    ),
    ("absent file", "absent", {}, BagError, ["does not exist"]),
    ("folder that is no bag", "folder", {}, BagError, ["no metadata.yaml"]),
    (
        "bad joint map",
        "bag",
        {"joint_map": {"a": "b", "c": "b"}},
        BagError,
        ["maps both 'a' and 'c' to 'b'"],
    ),
    (
        "joint map to no joint",
        "bag",
        {"joint_map": {"arm": "wing_joint"}},
        BagError,
        ["'wing_joint', which robot 'talos' does not have"],
    ),
]


@pytest.fixture
def bad_bag(tmp_path, bags, reach_motion, published):
    def make(case: str) -> Path:
        if case == "bag":
            return bags["ros1"]
        if case == "renamed":
            names = list(reach_motion.joint_names)
            names[0] = f"talos/{names[0]}"
            return _named_bag(tmp_path, reach_motion, published, names, kind="mcap")
        if case == "truncated":
            return _truncated(tmp_path, bags["sqlite3"])
        if case in ("swapped", "repeated"):
            return _bad_stamps(tmp_path, reach_motion, published, equal=case == "repeated")
        if case == "absent":
            return tmp_path / "absent.bag"
        if case == "folder":
            (tmp_path / "recording").mkdir()
            return tmp_path / "recording"
        maker = {
            "empty": _empty_topic,
            "nan": _with_nan,
            "garbage": _garbage,
            "misnamed": _misnamed,
        }
        return maker[case](tmp_path, reach_motion, published)

    return make


@pytest.mark.parametrize(
    ("name", "case", "options", "error", "fragments"), BAD_BAGS, ids=[c[0] for c in BAD_BAGS]
)
def test_bad_bags_are_one_clear_error(bad_bag, name, case, options, error, fragments) -> None:
    with pytest.raises(error) as raised:
        read_bag(bad_bag(case), **options)
    message = str(raised.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


@pytest.mark.parametrize("kind", KINDS)
def test_truncated_bags_of_every_storage(tmp_path, bags, kind) -> None:
    with pytest.raises(BagError, match=r"cannot read ROS bag .* \(truncated or corrupt\?\)"):
        read_bag(_truncated(tmp_path, bags[kind]))


@pytest.mark.parametrize("kind", KINDS)
def test_corrupted_bytes_give_a_bag_error_or_a_motion(tmp_path, bags, kind) -> None:
    """Bytes overwritten anywhere: a BagError (or MotionError) or a motion, never another
    exception. Seeded; each case is a copy of the bag with up to 64 random bytes."""
    rng = np.random.default_rng(SEED)
    source = bags[kind]
    storage = (
        source
        if source.is_file()
        else next(p for p in source.iterdir() if p.suffix in (".mcap", ".db3"))
    )
    data = storage.read_bytes()
    outcomes = []
    for trial in range(12):
        copy = tmp_path / f"{trial}{source.suffix}"
        if source.is_dir():
            shutil.copytree(source, copy)
            target = copy / storage.name
        else:
            target = copy
        damaged = bytearray(data)
        at, count = int(rng.integers(0, len(data) - 64)), int(rng.integers(1, 64))
        damaged[at : at + count] = rng.integers(0, 256, count, dtype=np.uint8).tobytes()
        target.write_bytes(bytes(damaged))
        try:
            read_bag(copy)
            outcomes.append("read")
        except BagError:
            outcomes.append("refused")
        except MotionError:  # make_motion's (absurd joint values): refused too
            outcomes.append("refused")
    print(kind, outcomes)


def test_joint_map_files_are_validated(tmp_path) -> None:
    path = tmp_path / "map.json"
    path.write_text("[1, 2]")
    with pytest.raises(BagError, match="must be a JSON object"):
        load_joint_map(path)
    path.write_text('{"a": 3}')
    with pytest.raises(BagError, match="both must be non-empty names"):
        load_joint_map(path)
    with pytest.raises(BagError, match="does not exist"):
        load_joint_map(tmp_path / "absent.json")


def test_bag_options_are_refused_for_other_motion_files(tmp_path, reach_motion) -> None:
    path = write_motion(reach_motion, tmp_path / "m.npz")
    with pytest.raises(MotionFileError, match="apply to ROS bags"):
        read_motion(path, bag=BagOptions(topic="/x"))


# -- the command line -----------------------------------------------------------------------------


def test_import_bag_prints_what_it_read_and_writes_the_motion(tmp_path, bags, capsys) -> None:
    output, report = tmp_path / "m.npz", tmp_path / "r.json"
    code = main(
        [
            "import-bag",
            str(bags["sqlite3"]),
            "--base-topic",
            "/tf",
            "-o",
            str(output),
            "--report",
            str(report),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    for fragment in (
        "ROS 2 bag folder (sqlite3)",
        "/joint_states",
        "messages at 100 Hz",
        "/tf (tf2_msgs/msg/TFMessage",
        "gaps: none",
        "joints: 32 read",
        "guessed",
    ):
        assert fragment in out, fragment
    document = json.loads(report.read_text())
    assert document["schema"] == "sotseq/bag-report/v1" and document["base"]["kind"] == "topic"
    assert np.array_equal(
        read_motion(output).q, read_bag(bags["sqlite3"], base_topic="/tf").motion.q
    )


def test_identify_reads_a_bag_directly(bags, capsys) -> None:
    code = main(["identify", str(bags["ros1"]), "--base-topic", "/odom"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "right_hand" in out and "left_hand" in out


CLI_BAD = [
    ("no such topic", "bag", ["--topic", "/joints"], ["no topic '/joints'"]),
    ("topic of another type", "bag", ["--topic", "/odom"], ["carries nav_msgs/msg/Odometry"]),
    ("joint the model lacks", "renamed", [], ["lacks: talos/"]),
    ("truncated file", "truncated", [], ["truncated or corrupt"]),
    ("non-monotonic stamps", "swapped", [], ["do not increase"]),
    ("empty topic", "empty", [], ["has no messages"]),
    ("NaN position", "nan", [], ["is nan"]),
]


@pytest.mark.parametrize(
    ("name", "case", "arguments", "fragments"), CLI_BAD, ids=[c[0] for c in CLI_BAD]
)
def test_bad_bags_through_the_cli_are_one_line_and_write_nothing(
    tmp_path, bad_bag, capsys, name, case, arguments, fragments
) -> None:
    output = tmp_path / "out.npz"
    code = main(
        [
            "import-bag",
            str(bad_bag(case)),
            *arguments,
            "-o",
            str(output),
            "--report",
            str(tmp_path / "r.json"),
        ]
    )
    captured = capsys.readouterr()
    assert code == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sotseq: error:"), captured.err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert not output.exists() and not (tmp_path / "r.json").exists()
    assert not list(tmp_path.glob(".out.npz.*"))  # no temporary left either


def test_an_unsupported_output_is_refused_before_reading(tmp_path, capsys) -> None:
    code = main(["import-bag", str(tmp_path / "absent.bag"), "-o", str(tmp_path / "m.bvh")])
    assert code == 2 and "unsupported motion file" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["identify", "segment", "actions", "import-bag"])
def test_the_commands_that_read_motions_take_the_bag_options(command) -> None:
    output = ["-o", "m.npz"] if command == "import-bag" else []
    given = [command, "run.bag", "--topic", "/js", "--base-topic", "/odom", "--rate", "50"]
    args = build_parser().parse_args([*given, "--hold-missing", *output])
    expected = BagOptions(topic="/js", base_topic="/odom", rate=50.0, hold_missing=True)
    assert bag_options(args) == expected
    assert bag_options(build_parser().parse_args([command, "run.bag", *output])) is None
