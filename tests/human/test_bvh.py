"""BVH reading: world positions against hand-computed kinematics, axes, units, bad files.

The hand-built files are chains ``Hips → Spine → Neck → Head`` (+ an End Site). BVH
semantics used for every reference: a child's world position is its parent's world rotation
times its OFFSET plus the parent's world position; a joint's rotation channels are applied
intrinsically in the listed order (``Zrotation Xrotation Yrotation`` is ``Rz · Rx · Ry``); the
root's position channels are its position. bvhio lists joints only: End Sites are not in
``Recording.joint_names`` (they only shape bvhio's rest pose).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import MOCAP

import sotseq.human.bvh
from sotseq.errors import SotseqError, UnknownJointError
from sotseq.human.bvh import NOMINAL_STATURE, BvhError, check_bvh_text, read_bvh

ROOT_CHANNELS = "Xposition Yposition Zposition Zrotation Xrotation Yrotation"
JOINT_CHANNELS = "Zrotation Xrotation Yrotation"

CHAIN = ("Hips", "Spine", "Neck", "Head")
CHAIN_OFFSETS = ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 2.0, 0.0))
CHAIN_END_SITE = (0.0, 0.0, 0.5)
CHAIN_FRAMES = (
    # Hips: x y z, Z X Y [deg] | Spine: Z X Y | Neck: Z X Y | Head: Z X Y
    (0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),  # rest
    (1, 2, 3, 90, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),  # translated, 90° about Z
    (0.5, 0, 0, 90, 90, 0, 0, 0, 90, 0, 90, 0, 0, 0, 0),  # composed rotations down the chain
)
# World positions of CHAIN_FRAMES in file coordinates, worked out by hand:
# frame 1: Rz90 maps (x, y, z) to (−y, x, z).
# frame 2: Hips R0 = Rz90·Rx90 maps (x, y, z) to (z, x, y); Spine R1 = R0·Ry90 sends the Neck
#   offset (1, 0, 0) to R0·(0, 0, −1) = (−1, 0, 0); Neck R2 = R1·Rx90 sends the Head offset
#   (0, 2, 0) to R1·(0, 0, 2) = R0·(2, 0, 0) = (0, 2, 0).
CHAIN_WORLD = np.array(
    [
        [[0, 0, 0], [0, 0, 1], [1, 0, 1], [1, 2, 1]],
        [[1, 2, 3], [1, 2, 4], [1, 3, 4], [-1, 3, 4]],
        [[0.5, 0, 0], [1.5, 0, 0], [0.5, 0, 0], [0.5, 2, 0]],
    ],
    dtype=float,
)
# The same, Y up in the file, as sotseq's world (file (x, y, z) is world (z, x, y)).
CHAIN_WORLD_FROM_Y_UP = np.array(
    [
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 2]],
        [[3, 1, 2], [4, 1, 2], [4, 1, 3], [4, -1, 3]],
        [[0, 0.5, 0], [0, 1.5, 0], [0, 0.5, 0], [0, 0.5, 2]],
    ],
    dtype=float,
)

BANDAI_JOINTS = (
    "joint_Root",
    "Hips",
    "Spine",
    "Chest",
    "Neck",
    "Head",
    "Shoulder_L",
    "UpperArm_L",
    "LowerArm_L",
    "Hand_L",
    "Shoulder_R",
    "UpperArm_R",
    "LowerArm_R",
    "Hand_R",
    "UpperLeg_L",
    "LowerLeg_L",
    "Foot_L",
    "Toes_L",
    "UpperLeg_R",
    "LowerLeg_R",
    "Foot_R",
    "Toes_R",
)
CMU_JOINTS = (
    "Hips",
    "LHipJoint",
    "LeftHip",
    "LeftKnee",
    "LeftAnkle",
    "LeftToe",
    "RHipJoint",
    "RightHip",
    "RightKnee",
    "RightAnkle",
    "RightToe",
    "lowerback",
    "Chest",
    "Chest2",
    "lowerneck",
    "Neck",
    "Head",
    "LeftCollar",
    "LeftShoulder",
    "LeftElbow",
    "LeftWrist",
    "lhand",
    "LFingers",
    "LThumb",
    "RightCollar",
    "RightShoulder",
    "RightElbow",
    "RightWrist",
    "rhand",
    "RFingers",
    "RThumb",
)


def _numbers(values) -> str:
    return " ".join(f"{v:g}" for v in values)


def chain_hierarchy(names=CHAIN, offsets=CHAIN_OFFSETS, end_site=CHAIN_END_SITE) -> str:
    """HIERARCHY of a chain: ``names[0]`` is the root (6 channels), each next joint the
    previous one's child (3 rotation channels), the last one ending in an End Site."""
    lines = ["HIERARCHY"]
    for depth, (name, offset) in enumerate(zip(names, offsets, strict=True)):
        pad = "  " * depth
        kind, channels = (
            ("ROOT", f"6 {ROOT_CHANNELS}") if depth == 0 else ("JOINT", f"3 {JOINT_CHANNELS}")
        )
        lines += [f"{pad}{kind} {name}", f"{pad}{{"]
        lines += [f"{pad}  OFFSET {_numbers(offset)}", f"{pad}  CHANNELS {channels}"]
    pad = "  " * len(names)
    lines += [f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {_numbers(end_site)}", f"{pad}}}"]
    lines += ["  " * depth + "}" for depth in reversed(range(len(names)))]
    return "\n".join(lines) + "\n"


def motion_section(frames, frame_time: float = 0.04) -> str:
    rows = "".join(_numbers(frame) + "\n" for frame in frames)
    return f"MOTION\nFrames: {len(frames)}\nFrame Time: {frame_time:g}\n{rows}"


def chain_text() -> str:
    return chain_hierarchy() + motion_section(CHAIN_FRAMES)


def write(tmp_path: Path, text: str, name: str = "clip.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _rotation(axis: str, degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return {
        "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def chain_world_reference(offsets, frame) -> np.ndarray:
    """``(joints, 3)`` world positions of a chain in one frame (ZXY channels), by numpy."""
    position, rotation = np.asarray(frame[:3], dtype=float), np.eye(3)
    world = []
    for k, offset in enumerate(offsets):
        if k > 0:
            position = position + rotation @ np.asarray(offset, dtype=float)
        z, x, y = frame[3 + 3 * k : 6 + 3 * k]
        rotation = rotation @ _rotation("Z", z) @ _rotation("X", x) @ _rotation("Y", y)
        world.append(position)
    return np.array(world)


# --- world positions -------------------------------------------------------------------------


def test_chain_positions_match_hand_computed_kinematics(tmp_path: Path) -> None:
    path = write(tmp_path, chain_text())
    recording = read_bvh(path, units="m", up="z")
    np.testing.assert_allclose(recording.positions, CHAIN_WORLD, rtol=0, atol=1e-6)
    # End Sites are not joints: four joints, not five.
    assert recording.joint_names == CHAIN
    assert recording.parents == (-1, 0, 1, 2)
    assert recording.positions.shape == (3, 4, 3)
    assert recording.frame_time == 0.04
    assert recording.n_frames == 3
    assert recording.duration == pytest.approx(0.08, abs=1e-12)
    assert recording.source == str(path)
    assert (recording.units, recording.unit_scale) == ("m", 1.0)


def test_rotation_channels_compose_intrinsically_in_listed_order(tmp_path: Path) -> None:
    # Frame 2 alone: with extrinsic order (Ry·Rx·Rz) the Spine would land at (0.5, −1, 0).
    path = write(tmp_path, chain_text())
    spine = read_bvh(path, units="m", up="z").joint("Spine")[2]
    np.testing.assert_allclose(spine, [1.5, 0, 0], atol=1e-6)


def test_generic_angles_match_numpy_forward_kinematics(tmp_path: Path) -> None:
    frames = (
        (0.3, -0.2, 0.1, 30, -45, 60, 20, 35, -50, -70, 15, 25, 10, 20, 30),
        (-1.0, 0.5, 2.0, -120, 10, 170, 0, -80, 45, 33, 44, 55, -90, 0, 90),
    )
    path = write(tmp_path, chain_hierarchy() + motion_section(frames))
    recording = read_bvh(path, units="m", up="z")
    for k, frame in enumerate(frames):
        expected = chain_world_reference(CHAIN_OFFSETS, frame)
        np.testing.assert_allclose(recording.positions[k], expected, rtol=0, atol=1e-6)


def test_branching_skeleton_lists_parents_before_children(tmp_path: Path) -> None:
    text = f"""HIERARCHY
ROOT Hips
{{
  OFFSET 0 0 0
  CHANNELS 6 {ROOT_CHANNELS}
  JOINT LegL
  {{
    OFFSET 0 1 -1
    CHANNELS 3 {JOINT_CHANNELS}
    End Site
    {{
      OFFSET 0 0 -1
    }}
  }}
  JOINT LegR
  {{
    OFFSET 0 -1 -1
    CHANNELS 3 {JOINT_CHANNELS}
    JOINT FootR
    {{
      OFFSET 0 0 -1
      CHANNELS 3 {JOINT_CHANNELS}
      End Site
      {{
        OFFSET 1 0 0
      }}
    }}
  }}
  JOINT Spine
  {{
    OFFSET 0 0 1
    CHANNELS 3 {JOINT_CHANNELS}
    End Site
    {{
      OFFSET 0 0 1
    }}
  }}
}}
MOTION
Frames: 2
Frame Time: 0.01
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
0 0 1 0 90 0 0 0 0 0 0 0 0 0 0 0 0 0
"""
    recording = read_bvh(write(tmp_path, text), units="m", up="z")
    assert recording.joint_names == ("Hips", "LegL", "LegR", "FootR", "Spine")
    assert recording.parents == (-1, 0, 0, 2, 0)
    # Frame 1: Hips raised to z = 1 and turned 90° about X, which maps (x, y, z) to (x, −z, y).
    expected = [[0, 0, 1], [0, 1, 2], [0, 1, 0], [0, 2, 0], [0, -1, 1]]
    np.testing.assert_allclose(recording.positions[1], expected, atol=1e-6)


def test_joint_returns_one_joints_track_and_refuses_unknown_names(tmp_path: Path) -> None:
    recording = read_bvh(write(tmp_path, chain_text()), units="m", up="z")
    np.testing.assert_allclose(recording.joint("Head"), CHAIN_WORLD[:, 3], atol=1e-6)
    with pytest.raises(UnknownJointError, match="Tail"):
        recording.joint("Tail")


# --- up axis and units ------------------------------------------------------------------------


def test_y_up_file_maps_to_z_up_world(tmp_path: Path) -> None:
    recording = read_bvh(write(tmp_path, chain_text()), units="m", up="y")
    np.testing.assert_allclose(recording.positions, CHAIN_WORLD_FROM_Y_UP, rtol=0, atol=1e-6)


def test_y_up_is_the_default(tmp_path: Path) -> None:
    recording = read_bvh(write(tmp_path, chain_text()), units="m")
    np.testing.assert_allclose(recording.positions, CHAIN_WORLD_FROM_Y_UP, rtol=0, atol=1e-6)


def test_y_up_actor_facing_plus_z_faces_plus_x_with_left_on_plus_y(tmp_path: Path) -> None:
    # In the file (Y up, facing +Z) the actor's left is +X: Head up, Nose forward, HandL left.
    text = f"""HIERARCHY
ROOT Hips
{{
  OFFSET 0 0 0
  CHANNELS 6 {ROOT_CHANNELS}
  JOINT Head
  {{
    OFFSET 0 80 0
    CHANNELS 3 {JOINT_CHANNELS}
    JOINT Nose
    {{
      OFFSET 0 0 10
      CHANNELS 3 {JOINT_CHANNELS}
      End Site
      {{
        OFFSET 0 0 1
      }}
    }}
  }}
  JOINT HandL
  {{
    OFFSET 30 0 0
    CHANNELS 3 {JOINT_CHANNELS}
    End Site
    {{
      OFFSET 10 0 0
    }}
  }}
}}
MOTION
Frames: 2
Frame Time: 0.01
0 90 0 0 0 0 0 0 0 0 0 0 0 0 0
0 90 0 0 0 0 0 0 0 0 0 0 0 0 0
"""
    recording = read_bvh(write(tmp_path, text), units="cm")
    hips, head, nose, hand = (
        recording.joint(name)[0] for name in ("Hips", "Head", "Nose", "HandL")
    )
    np.testing.assert_allclose(hips, [0, 0, 0.9], atol=1e-6)
    np.testing.assert_allclose(head - hips, [0, 0, 0.8], atol=1e-6)
    np.testing.assert_allclose(nose - head, [0.1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(hand - hips, [0, 0.3, 0], atol=1e-6)


def standing_text(height: float) -> str:
    """A Y-up chain standing on its root at the origin, its Head ``height`` file units up."""
    offsets = ((0, 0, 0), (0, 0.5 * height, 0), (0, 0.3 * height, 0), (0, 0.2 * height, 0))
    frames = ((0,) * 15, (0,) * 15)
    return chain_hierarchy(offsets=offsets, end_site=(0, 0.05 * height, 0)) + motion_section(frames)


@pytest.mark.parametrize(
    ("height", "units", "metres_per_unit"),
    [(1.7, "m", 1.0), (170.0, "cm", 0.01), (1700.0, "mm", 0.001), (67.0, "inch", 0.0254)],
)
def test_units_are_read_from_the_stature(
    tmp_path: Path, height: float, units: str, metres_per_unit: float
) -> None:
    recording = read_bvh(write(tmp_path, standing_text(height)))
    assert recording.units == units
    assert recording.unit_scale == pytest.approx(metres_per_unit, rel=1e-12)
    assert recording.joint("Head")[0, 2] == pytest.approx(height * metres_per_unit, rel=1e-6)
    assert recording.joint("Spine")[0, 2] == pytest.approx(0.5 * height * metres_per_unit, rel=1e-6)


def test_implausible_stature_is_scaled_to_the_nominal_one(tmp_path: Path) -> None:
    recording = read_bvh(write(tmp_path, standing_text(23.0)))
    assert recording.units == "nominal stature"
    assert recording.unit_scale == pytest.approx(NOMINAL_STATURE / 23.0, rel=1e-6)
    assert recording.joint("Head")[0, 2] == pytest.approx(NOMINAL_STATURE, rel=1e-6)
    assert recording.joint("Spine")[0, 2] == pytest.approx(0.5 * NOMINAL_STATURE, rel=1e-6)


def test_explicit_units_override_the_stature(tmp_path: Path) -> None:
    path = write(tmp_path, standing_text(23.0))
    by_number = read_bvh(path, units=0.5)
    assert by_number.unit_scale == 0.5
    assert by_number.units == "0.5 m per unit"
    assert by_number.joint("Head")[0, 2] == pytest.approx(11.5, rel=1e-6)
    by_name = read_bvh(path, units="cm")
    assert (by_name.units, by_name.unit_scale) == ("cm", 0.01)
    assert by_name.joint("Head")[0, 2] == pytest.approx(0.23, rel=1e-6)


@pytest.mark.parametrize(
    ("units", "match"),
    [
        ("furlong", "unknown units 'furlong'; known: auto, m, cm, mm, inch"),
        (
            -1.0,
            r"unit scale must be a positive number of metres per unit in \[1e-06, 1000\], not -1.0",
        ),
        (1e308, "unit scale must be a positive number of metres per unit"),
        (0.0, "unit scale must be a positive number of metres"),
        (float("nan"), "unit scale must be a positive number of metres"),
        (float("inf"), "unit scale must be a positive number of metres"),
    ],
)
def test_bad_units_are_refused(tmp_path: Path, units, match: str) -> None:
    with pytest.raises(BvhError, match=match):
        read_bvh(write(tmp_path, standing_text(170.0)), units=units)


@pytest.mark.parametrize("up", ["x", "Y", "-z", ""])
def test_bad_up_axis_is_refused(tmp_path: Path, up: str) -> None:
    with pytest.raises(BvhError, match=r"unknown up axis .*; known: y, z"):
        read_bvh(write(tmp_path, chain_text()), up=up)


FLAT_TEXT = chain_hierarchy(offsets=((0, 0, 0), (10, 0, 0), (10, 0, 0), (0, 0, 10))) + (
    motion_section(((0,) * 15, (0,) * 15))
)  # Y up in the file, every joint at file y = 0


def test_flat_skeleton_is_read_with_explicit_units(tmp_path: Path) -> None:
    recording = read_bvh(write(tmp_path, FLAT_TEXT), units="cm")
    expected = [[0, 0, 0], [0, 0.1, 0], [0, 0.2, 0], [0.1, 0.2, 0]]
    np.testing.assert_allclose(recording.positions[0], expected, atol=1e-6)


def test_flat_skeleton_has_no_stature_to_read_units_from(tmp_path: Path) -> None:
    with pytest.raises(BvhError, match="the skeleton has no height in its first frame"):
        read_bvh(write(tmp_path, FLAT_TEXT))


# --- bad input --------------------------------------------------------------------------------

GOOD = chain_text()
HEAD, _, _ = GOOD.partition("MOTION")
DATA_LINES = [_numbers(frame) for frame in CHAIN_FRAMES]


def _motion_text(frames_line: str, time_line: str, data_lines) -> str:
    return (
        HEAD + "MOTION\n" + "".join(f"{line}\n" for line in (frames_line, time_line, *data_lines))
    )


BAD_TEXTS = {
    "no HIERARCHY": (GOOD.replace("HIERARCHY\n", ""), "it must start with HIERARCHY"),
    "empty": ("", "it must start with HIERARCHY"),
    "no MOTION": (HEAD, "ends where the MOTION section after the hierarchy should follow"),
    "no ROOT": (
        GOOD.replace("ROOT Hips", "JOINT Hips"),
        "line 2: the first joint must be 'ROOT name'",
    ),
    "unbalanced braces": (
        GOOD.replace("}\nMOTION", "MOTION"),
        "line 25: expected 'JOINT name', 'End Site' or '}'",
    ),
    "extra brace": (GOOD.replace("MOTION", "}\nMOTION"), "line 26: expected 'MOTION'"),
    "channels without count": (
        GOOD.replace(f"CHANNELS 3 {JOINT_CHANNELS}", f"CHANNELS {JOINT_CHANNELS}", 1),
        "line 9: expected 'CHANNELS n' followed by n channel names",
    ),
    "channel count and labels disagree": (
        GOOD.replace(f"CHANNELS 3 {JOINT_CHANNELS}", "CHANNELS 3 Zrotation Xrotation", 1),
        "line 9: CHANNELS declares 3 channels but names 2",
    ),
    "no Frames line": (
        _motion_text("Frame Time: 0.04", DATA_LINES[0], DATA_LINES[1:]),
        "Frames: N",
    ),
    "Frames not a count": (
        _motion_text("Frames: three", "Frame Time: 0.04", DATA_LINES),
        "Frames: N",
    ),
    "no Frame Time line": (
        _motion_text("Frames: 3", DATA_LINES[0], DATA_LINES[1:]),
        "'Frame Time: T' must follow the frame count",
    ),
    "Frame Time without colon": (
        _motion_text("Frames: 3", "Frame Time 0.04", DATA_LINES),
        "'Frame Time: T' must follow the frame count",
    ),
    "Frame Time not a number": (
        _motion_text("Frames: 3", "Frame Time: fast", DATA_LINES),
        "'Frame Time: T' must follow the frame count",
    ),
    "Frame Time NaN": (
        _motion_text("Frames: 3", "Frame Time: nan", DATA_LINES),
        "'Frame Time: T' must follow the frame count",
    ),
    "Frame Time zero": (
        _motion_text("Frames: 3", "Frame Time: 0", DATA_LINES),
        r"frame time 0 s is outside \[0.0001, 1\] s",
    ),
    "Frame Time negative": (
        _motion_text("Frames: 3", "Frame Time: -0.04", DATA_LINES),
        r"frame time -0.04 s is outside \[0.0001, 1\] s",
    ),
    "Frame Time 5 s": (
        _motion_text("Frames: 3", "Frame Time: 5", DATA_LINES),
        r"frame time 5 s is outside \[0.0001, 1\] s",
    ),
    "Frame Time 10 us": (
        _motion_text("Frames: 3", "Frame Time: 1e-5", DATA_LINES),
        r"frame time 1e-05 s is outside \[0.0001, 1\] s",
    ),
    "truncated by a frame": (
        _motion_text("Frames: 3", "Frame Time: 0.04", DATA_LINES[:2]),
        r"declares 3 frames but holds 2 frame lines",
    ),
    "truncated mid-frame": (
        _motion_text("Frames: 3", "Frame Time: 0.04", [*DATA_LINES[:2], "0 0 0 0"]),
        r"frame 2 \(line 31\) holds 4 values; the skeleton has 15 channels",
    ),
    "more values than declared": (
        _motion_text("Frames: 2", "Frame Time: 0.04", DATA_LINES),
        r"declares 2 frames but holds 3 frame lines",
    ),
    "non-numeric value": (
        _motion_text("Frames: 3", "Frame Time: 0.04", [*DATA_LINES[:2], "0 " * 14 + "x"]),
        "holds a non-numeric or non-finite value",
    ),
    "nan value": (
        _motion_text("Frames: 3", "Frame Time: 0.04", [*DATA_LINES[:2], "0 " * 14 + "nan"]),
        "holds a non-numeric or non-finite value",
    ),
    "inf value": (
        _motion_text("Frames: 3", "Frame Time: 0.04", ["-inf " + "0 " * 14, *DATA_LINES[1:]]),
        "holds a non-numeric or non-finite value",
    ),
    "one frame": (
        _motion_text("Frames: 1", "Frame Time: 0.04", DATA_LINES[:1]),
        r"has 1 frame\(s\); a motion needs at least 2",
    ),
    "no frames": (
        _motion_text("Frames: 0", "Frame Time: 0.04", []),
        r"has 0 frame\(s\); a motion needs at least 2",
    ),
    "duplicate joint names": (
        GOOD.replace("JOINT Head", "JOINT Spine"),
        "joint names are not unique",
    ),
}


@pytest.mark.parametrize("case", list(BAD_TEXTS))
def test_malformed_file_is_a_bvh_error(tmp_path: Path, case: str) -> None:
    text, match = BAD_TEXTS[case]
    with pytest.raises(BvhError, match=match):
        read_bvh(write(tmp_path, text))


def test_no_channels_is_a_bvh_error(tmp_path: Path) -> None:
    text = "HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 0\n}\n"
    text += "MOTION\nFrames: 2\nFrame Time: 0.1\n"
    with pytest.raises(BvhError, match="declares no channels"):
        read_bvh(write(tmp_path, text))


def test_bvh_error_is_a_sotseq_error() -> None:
    assert issubclass(BvhError, SotseqError)


def test_missing_file_is_a_bvh_error(tmp_path: Path) -> None:
    with pytest.raises(BvhError, match=r"BVH file .*absent\.bvh does not exist"):
        read_bvh(tmp_path / "absent.bvh")


def test_directory_is_a_bvh_error(tmp_path: Path) -> None:
    with pytest.raises(BvhError, match="is not a regular file"):
        read_bvh(tmp_path)


def test_binary_file_is_a_bvh_error(tmp_path: Path) -> None:
    path = tmp_path / "clip.bvh"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x00" + bytes(range(256)))
    with pytest.raises(BvhError, match=r"is not UTF-8 text \(byte 0 is 0x89\)"):
        read_bvh(path)


def test_latin1_joint_name_is_a_bvh_error(tmp_path: Path) -> None:
    path = tmp_path / "clip.bvh"
    path.write_bytes(GOOD.replace("Spine", "Hüfte").encode("latin-1"))
    with pytest.raises(BvhError, match="is not UTF-8 text"):
        read_bvh(path)


def test_oversized_file_is_refused_before_reading(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write(tmp_path, GOOD)
    monkeypatch.setattr(sotseq.human.bvh, "MAX_BVH_BYTES", 100)
    size = len(GOOD.encode())
    with pytest.raises(BvhError, match=r"is larger than the limit of 100 bytes$"):
        read_bvh(path)
    monkeypatch.setattr(sotseq.human.bvh, "MAX_BVH_BYTES", size)
    assert read_bvh(path).n_frames == 3  # a file exactly at the limit is read


def test_check_bvh_text_returns_frames_and_frame_time() -> None:
    assert check_bvh_text(GOOD) == (3, 0.04)
    with pytest.raises(BvhError, match=r"^clip, line 28: 'Frame Time: T'"):
        check_bvh_text(GOOD.replace("Frame Time: 0.04", "Frame Time: x"), source="clip")


def test_blank_lines_and_crlf_in_motion_are_accepted(tmp_path: Path) -> None:
    text = _motion_text("Frames: 3", "Frame Time: 0.04", [DATA_LINES[0], "", *DATA_LINES[1:]])
    path = tmp_path / "clip.bvh"
    path.write_bytes(text.replace("\n", "\r\n").encode())
    recording = read_bvh(path, units="m", up="z")
    np.testing.assert_allclose(recording.positions, CHAIN_WORLD, atol=1e-6)


# bvhio reads one line per frame and, at the end of the file, loops forever waiting for more.
# check_bvh_text counts values, not lines, so frames packed on fewer lines than declared pass it.
_READ_WITH_ALARM = """
import signal, sys
from sotseq.human.bvh import BvhError, read_bvh
signal.alarm(3)  # the default SIGALRM action kills this process if read_bvh hangs
try:
    print("frames", read_bvh(sys.argv[1]).n_frames)
except BvhError as exc:
    print("BvhError", exc)
"""


def test_frames_packed_on_one_line_do_not_hang(tmp_path: Path) -> None:
    text = _motion_text("Frames: 3", "Frame Time: 0.04", [" ".join(DATA_LINES)])
    path = write(tmp_path, text)
    done = subprocess.run(
        [sys.executable, "-c", _READ_WITH_ALARM, str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, f"read_bvh hung (killed by SIGALRM): {done.stderr[-500:]}"
    assert done.stdout.startswith("BvhError"), done.stdout
    assert "declares 3 frames but holds 1 frame lines" in done.stdout


def test_joint_name_containing_motion_is_read(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD.replace("Neck", "NeckMOTIONSensor"))
    recording = read_bvh(path, units="m", up="z")
    assert recording.joint_names == ("Hips", "Spine", "NeckMOTIONSensor", "Head")


# --- the real recordings ----------------------------------------------------------------------


def _read_mocap(name: str):
    path = MOCAP / name
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return read_bvh(path)


@pytest.fixture(scope="module")
def bandai_raise_hand():
    return _read_mocap("dataset-2_raise-up-right-hand_normal_001.bvh")


@pytest.fixture(scope="module")
def cmu_walk():
    return _read_mocap("131_01.bvh")


def test_bandai_recording_timing_units_and_skeleton(bandai_raise_hand) -> None:
    recording = bandai_raise_hand
    assert recording.n_frames == 59
    assert recording.frame_time == pytest.approx(1 / 30, abs=1e-4)
    assert recording.duration == pytest.approx(58 / 30, abs=1e-3)
    assert (recording.units, recording.unit_scale) == ("cm", 0.01)
    assert len(recording.joint_names) == 22
    assert {"Hand_R", "Hips"} <= set(recording.joint_names)
    assert recording.joint_names == BANDAI_JOINTS
    names = recording.joint_names
    assert recording.parents[names.index("Hips")] == names.index("joint_Root")
    assert recording.parents[names.index("Hand_R")] == names.index("LowerArm_R")
    assert recording.parents[names.index("joint_Root")] == -1


def test_bandai_actor_stands_z_up_facing_plus_x(bandai_raise_hand) -> None:
    recording = bandai_raise_hand
    assert 1.3 < recording.joint("Head")[0, 2] < 1.5
    assert recording.joint("Foot_L")[0, 2] < 0.2
    assert recording.joint("Foot_R")[0, 2] < 0.2
    hips_y = recording.joint("Hips")[:, 1]
    assert np.all(recording.joint("Hand_R")[:, 1] < hips_y)  # right on −y
    assert np.all(recording.joint("Hand_L")[:, 1] > hips_y)  # left on +y


def test_bandai_right_hand_matches_the_independent_parser(bandai_raise_hand) -> None:
    # README: Hand_R file-unit range (−21.2, 85.1, 5.8)…(−15.5, 148.3, 24.2), from a separate
    # numpy parser; file (x, y, z) cm is world (z, x, y) / 100 m.
    hand = bandai_raise_hand.joint("Hand_R")
    np.testing.assert_allclose(hand.min(axis=0), [0.058, -0.212, 0.851], atol=1e-3)
    np.testing.assert_allclose(hand.max(axis=0), [0.242, -0.155, 1.483], atol=1e-3)


def test_cmu_recording_timing_units_and_skeleton(cmu_walk) -> None:
    recording = cmu_walk
    assert recording.n_frames == 994
    assert recording.frame_time == 0.0083333
    assert recording.duration == pytest.approx(993 * 0.0083333, rel=1e-12)
    assert len(recording.joint_names) == 31
    assert recording.joint_names == CMU_JOINTS
    assert recording.units == "nominal stature"
    assert np.ptp(recording.positions[0, :, 2]) == pytest.approx(NOMINAL_STATURE, rel=1e-9)


def test_cmu_right_wrist_matches_the_independent_parser(cmu_walk) -> None:
    # README: RightWrist (−8.1, 10.1, −32.6)…(22.0, 25.3, 14.8) and Head at 24.0 up in frame 0,
    # in file units (Y up).
    in_file_units = cmu_walk.positions / cmu_walk.unit_scale
    wrist = in_file_units[:, cmu_walk.joint_names.index("RightWrist")]
    np.testing.assert_allclose(wrist.min(axis=0), [-32.6, -8.1, 10.1], atol=0.06)
    np.testing.assert_allclose(wrist.max(axis=0), [14.8, 22.0, 25.3], atol=0.06)
    assert in_file_units[0, cmu_walk.joint_names.index("Head"), 2] == pytest.approx(24.0, abs=0.06)
