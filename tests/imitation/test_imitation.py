"""Imitation (issue 16): target mapping, strokes, the imitator's simulation, the report, and
the round trip through the project's own recognition."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import MOCAP

from sotseq.errors import ControllerError, ImitationError, UnknownRobotError
from sotseq.identification import identify_stack, stack_to_json
from sotseq.imitation import (
    LiveImitation,
    TargetMapping,
    imitate,
    imitation_report,
    recognise,
)
from sotseq.imitation.bodies import (
    BodyMap,
    balance_margins,
    measure_body,
    polygon_distance,
    support_polygon,
)
from sotseq.imitation.plan import truth_document
from sotseq.imitation.report import _rate
from sotseq.io.motion_files import read_motion, write_motion
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import load_robot
from sotseq.sequences.segmentation import SEGMENTS_SCHEMA
from sotseq.simulation.generators import StrokesEntry, minimum_jerk
from sotseq.simulation.scenarios import generate


@pytest.fixture(scope="module")
def reach():
    motion = generate("reach-task", seed=0).motion
    return motion, identify_stack(motion)


@pytest.fixture(scope="module")
def on_g1(reach):
    motion, stack = reach
    imitation = imitate(stack, motion, "g1")
    return imitation, imitation_report(imitation)


# ----------------------------------------------------------------------------- geometry


def test_support_polygon_and_distance_match_a_hand_built_square():
    corners = np.array([[0, 0], [2, 0], [2, 1], [0, 1], [1, 0.5]], dtype=float)
    hull = support_polygon(corners)
    assert len(hull) == 4  # the inner point is not a vertex
    assert {tuple(p) for p in hull} == {(0, 0), (2, 0), (2, 1), (0, 1)}
    points = np.array([[1.0, 0.5], [0.2, 0.5], [3.0, 0.5], [1.0, -0.25]])
    np.testing.assert_allclose(polygon_distance(hull, points), [0.5, 0.2, -1.0, -0.25])


def test_mapping_a_robot_onto_itself_from_the_same_start_is_the_identity():
    library = load_candidates(load_robot("talos"))
    q = library.robot.stance
    body = measure_body(library, q)
    same = BodyMap(body, body, TargetMapping())
    target = np.array([0.4, -0.3, 1.1])
    np.testing.assert_allclose(same.map("right_hand", target).target, target, atol=1e-12)
    np.testing.assert_allclose(same.map("gaze", [2.0, 0.3, 1.0]).target, [2.0, 0.3, 1.0])
    np.testing.assert_allclose(same.map("feet_distance", [0, -0.2, 0.05]).target, [0, -0.2, 0.05])
    rotation = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(same.map("torso", rotation).target, rotation, atol=1e-12)


def test_hand_targets_scale_by_arm_length_from_the_shoulder():
    talos, g1 = (load_candidates(load_robot(n)) for n in ("talos", "g1"))
    teacher, imitator = measure_body(talos, talos.robot.stance), measure_body(g1, g1.robot.stance)
    body_map = BodyMap(teacher, imitator, TargetMapping())
    offset = np.array([0.2, -0.05, 0.1])  # from the teacher's shoulder, in its ground frame
    target = teacher.ground.world(teacher.shoulders["right_hand"] + offset)
    mapped = body_map.map("right_hand", target)
    ratio = imitator.arm_lengths["right_hand"] / teacher.arm_lengths["right_hand"]
    expected = imitator.ground.world(imitator.shoulders["right_hand"] + ratio * offset)
    np.testing.assert_allclose(mapped.target, expected, atol=1e-12)
    assert mapped.clipped == 0.0
    # lengths about the target are carried by the same ratio; points by stature; angles not
    assert mapped.scale == pytest.approx(ratio)
    assert body_map.map("com", teacher.ground.world(np.array([0.0, 0.0, 0.9]))).scale == (
        pytest.approx(imitator.stature / teacher.stature)
    )
    assert body_map.map("torso", np.zeros(3)).scale == 1.0
    # by stature, the same offset scales by the other ratio
    by_stature = BodyMap(teacher, imitator, TargetMapping(scale="stature"))
    stretched = by_stature.map("right_hand", target).target
    shoulder = imitator.ground.world(imitator.shoulders["right_hand"])
    distance = np.linalg.norm(stretched - shoulder)
    assert distance <= np.linalg.norm(offset) * body_map.stature_ratio * (1 + 1e-9)


def test_a_com_target_outside_the_support_is_clipped_into_it():
    library = load_candidates(load_robot("g1"))
    body = measure_body(library, library.robot.stance)
    body_map = BodyMap(body, body, TargetMapping())
    far = body.ground.world(np.array([0.5, 0.0, 0.0]))[:2]  # half a metre ahead of the feet
    mapped = body_map.map("com_xy", far)
    assert mapped.clipped > 0.3
    polygon = body_map.support(("left_foot", "right_foot"))
    inside = polygon_distance(polygon, body.ground.local(np.r_[mapped.target, 0.0])[:2])
    assert inside[0] == pytest.approx(0.02, abs=1e-6)


def test_balance_margin_counts_only_the_soles_on_the_ground():
    robot = load_robot("talos")
    library = load_candidates(robot)
    q = np.array([robot.stance, robot.stance])
    q[1, 2] += 0.10  # the whole robot 10 cm up: no sole on its starting height
    margins = balance_margins(library, q)
    assert margins is not None
    assert margins[0] > 0.05  # half-sitting: the CoM well inside both soles
    assert margins[1] == -np.inf


# ----------------------------------------------------------------------------- strokes


def test_strokes_superpose_minimum_jerk_profiles():
    library = load_candidates(load_robot("talos"))
    targets = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 1.0], [2.0, 2.0, 2.0]])
    starts, durations = np.array([0.1, 0.5, 0.6]), np.array([0.3, 0.4, 0.2])
    entry = StrokesEntry(library["right_hand"], targets, starts, durations)
    start = np.array([0.5, -0.5, 0.0])
    for t in np.linspace(0.0, 1.5, 31):
        expected_p, expected_v = start.copy(), np.zeros(3)
        origin = start
        for target, t0, duration in zip(targets, starts, durations, strict=True):
            p, v = minimum_jerk(np.zeros(3), target - origin, t, t0, duration)
            expected_p, expected_v, origin = expected_p + p, expected_v + v, target
        p, v = entry.reference(start, t)
        np.testing.assert_allclose(p, expected_p, atol=1e-12)
        np.testing.assert_allclose(v, expected_v, atol=1e-12)
    np.testing.assert_allclose(entry.reference(start, 5.0)[0], targets[-1])
    # the reference's derivative is its velocity (finite differences)
    for t in (0.2, 0.55, 0.65):
        h = 1e-6
        slope = (entry.reference(start, t + h)[0] - entry.reference(start, t - h)[0]) / (2 * h)
        np.testing.assert_allclose(slope, entry.reference(start, t)[1], atol=1e-5)


@pytest.mark.parametrize(
    "starts, durations",
    [([0.5, 0.1], [0.2, 0.2]), ([0.1, -0.1], [0.2, 0.2]), ([0.1, 0.2], [0.2, 0.0])],
)
def test_strokes_reject_disordered_or_empty_timing(starts, durations):
    library = load_candidates(load_robot("talos"))
    with pytest.raises(ControllerError):
        StrokesEntry(library["right_hand"], np.zeros((2, 3)), np.array(starts), np.array(durations))


# ----------------------------------------------------------------------------- end to end


def test_talos_imitating_itself_replays_the_teacher(reach):
    motion, stack = reach
    imitation = imitate(stack, motion, "talos")
    joints = slice(7, None)
    error = np.sqrt(np.mean((imitation.motion.q[:, joints] - motion.q[:, joints]) ** 2))
    assert error < 2e-3  # same body, same start, same stack: the same motion


def test_reach_on_g1_reaches_every_target_at_the_teachers_rate(on_g1):
    imitation, report = on_g1
    assert imitation.motion.robot == "g1"
    assert imitation.motion.n_frames == imitation.teacher.n_frames
    tasks = [t for s in report["segments"] for t in s["tasks"]]
    assert {t["name"] for t in tasks} == {"right_hand", "left_hand"}
    for task in tasks:
        assert task["reached"] and task["error"] < 0.02
        assert task["rate_ratio"] == pytest.approx(1.0, abs=0.1)
        # G1's arm is shorter: the teacher's own residual, carried onto it, shrinks
        assert 0 < task["teacher_error_scaled"] < task["teacher_error"]
    assert report["limits"]["position_violations"] == 0
    assert report["balance"]["checked"] and report["balance"]["kept"]
    json.dumps(report)  # plain JSON


def test_round_trip_the_imitators_motion_gives_the_teachers_tasks(on_g1, reach):
    imitation, _ = on_g1
    teacher = reach[1]
    again = identify_stack(imitation.motion)
    assert sorted(again.names) == sorted(teacher.names)


def test_a_stack_document_imitates_as_the_stack(reach, on_g1):
    motion, stack = reach
    from_document = imitate(json.loads(json.dumps(stack_to_json(stack))), motion, "g1")
    np.testing.assert_allclose(from_document.motion.q, on_g1[0].motion.q, atol=1e-9)


def test_live_imitation_segment_by_segment_equals_the_offline_one():
    motion = generate("boxing", seed=1, duration=3.0).motion
    segmentation = recognise(motion, "segments")
    offline = imitate(segmentation, motion, "g1")
    live = LiveImitation("talos", "g1", motion.q[0], motion.dt)
    chunks = []
    for segment in segmentation.segments:
        chunks.append(live.extend(stack_to_json(segment.stack), segment.stop))
    q = np.concatenate(chunks)
    assert q.shape == offline.motion.q.shape
    if all(s.family != "second-order" for s in offline.segments):
        np.testing.assert_allclose(q, offline.motion.q, atol=1e-9)
    else:  # a change of controller family restarts the second-order one from rest
        assert np.max(np.abs(q - offline.motion.q)) < 0.05


def test_balance_first_a_foot_waits_for_the_com():
    motion = generate("scale", seed=0).motion
    imitation = imitate(identify_stack(motion), motion, "g1")
    report = imitation_report(imitation)
    delays = {t["name"]: t["delay"] for s in report["segments"] for t in s["tasks"]}
    assert delays["feet_distance"] > 0.0
    assert report["balance"]["kept"]
    assert [c["task"] for c in report["clipped"]] == ["com_xy"]  # G1's soles are narrower
    assert all(t["reached"] or t["clipped"] > 0 for s in report["segments"] for t in s["tasks"])


def _scale_in_two_segments(switch: float, com_shift: float = 0.0) -> tuple[dict, float, object]:
    """Talos's ``scale`` stack (CoM over the left sole, the right foot apart) split at
    ``switch`` [s]: the right foot in contact before, released to its task after; the CoM task
    the same in both (its target moved by ``com_shift`` [m] in the second). The plan, the CoM
    gain and the motion."""
    motion = generate("scale", seed=3).motion
    stack = truth_document(motion)["segments"][0]["stack"]
    first, second = copy.deepcopy(stack), copy.deepcopy(stack)
    first["t_end"] = second["t_start"] = switch
    first["tasks"] = [t for t in stack["tasks"] if t["name"] != "feet_distance"]
    first["constraints"].append({"name": "right_foot", "reason": "contact"})
    com = next(t for t in second["tasks"] if t["name"] == "com_xy")
    com["target"][1] += com_shift
    segments = [{"label": None, "stack": first}, {"label": None, "stack": second}]
    plan = {"schema": SEGMENTS_SCHEMA, "robot": "talos", "segments": segments}
    return plan, com["gain"], motion


@pytest.mark.parametrize("com_shift", [0.0, 0.02])
def test_a_com_task_going_on_counts_the_time_it_has_run(com_shift):
    switch = 0.5
    plan, gain, motion = _scale_in_two_segments(switch, com_shift)
    imitation = imitate(plan, motion, "talos")  # itself: the CoM target is not clipped
    second = imitation.segments[-1]
    ninety = np.log(10.0) / gain  # the CoM task's 90 % time
    if com_shift == 0.0:  # it has run since 0: the foot waits only for the rest of its way
        assert second.running["com_xy"] == pytest.approx(switch)
        assert second.delays["feet_distance"] == pytest.approx(ninety - switch)
    else:  # a new target: the CoM starts its way again
        assert "com_xy" not in second.running
        assert second.delays["feet_distance"] == pytest.approx(ninety)
    assert imitation_report(imitation)["balance"]["kept"]


def test_the_rate_is_counted_from_the_errors_fall_whatever_its_delay():
    dt, gain = 0.005, 2.5
    t = np.arange(0.0, 3.0, dt)
    for delay in (0.0, 0.037, 0.4):
        errors = 0.2 * np.exp(-gain * np.clip(t - delay, 0.0, None))
        assert _rate(errors, dt, floor=0.01) == pytest.approx(gain, rel=2e-3)
    assert _rate(np.full(50, 0.2), dt, floor=0.01) is None  # never falls
    assert _rate(np.full(50, 0.001), dt, floor=0.01) is None  # nothing to converge


# ----------------------------------------------------------------------------- bad input


def _stack_document(reach) -> dict:
    return json.loads(json.dumps(stack_to_json(reach[1])))


def test_an_imitator_without_a_needed_candidate_is_refused(reach):
    document = _stack_document(reach)
    document["tasks"][0]["name"] = "head"  # the human model's, not Talos's nor G1's
    with pytest.raises(ImitationError, match="head"):
        imitate(document, reach[0], "g1")


def test_a_stack_of_another_robot_is_refused(reach):
    document = _stack_document(reach)
    document["robot"] = "g1"
    with pytest.raises(ImitationError, match="recognised on 'g1'"):
        imitate(document, reach[0], "romeo")


@pytest.mark.parametrize(
    "change",
    [
        lambda d: d.update(schema="sotseq/unknown/v1"),
        lambda d: d.update(robot=7),
        lambda d: d.update(tasks="right_hand"),
        lambda d: d["tasks"][0].update(target=["a", 1, 2]),
        lambda d: d["tasks"][0].update(gain=float("inf")),
        lambda d: d["tasks"][0].update(gain=True),
        lambda d: d.update(t_start=-1.0),
        lambda d: d["constraints"].append({"reason": "contact"}),
        lambda d: d["tasks"][0].update(target=[0.4] * 10),
        lambda d: d["tasks"][0].update(target=[0.4, 0.1]),
        lambda d: d["tasks"][0].update(model="foo"),
    ],
)
def test_malformed_documents_are_refused(reach, change):
    document = _stack_document(reach)
    change(document)
    with pytest.raises(ImitationError):
        imitate(document, reach[0], "g1")


def test_a_nan_gain_is_an_unidentified_one(reach):
    """A Stack's own document writes a parameter its model lacks (a minimum jerk's gain) as
    NaN: read as null, so the task is reported, not refused."""
    document = _stack_document(reach)
    document["tasks"][0]["gain"] = float("nan")
    report = imitation_report(imitate(document, reach[0], "g1"))
    assert report["not_imitated"][0]["reason"] == "its gain is unidentifiable"


def test_live_imitation_resumes_only_from_a_valid_state(reach):
    live = LiveImitation("talos", "g1", reach[0].q[0], reach[0].dt)
    with pytest.raises(ImitationError):
        live.resume(np.full(3, np.nan), 0)
    live.resume(live.q, 100)
    assert live.extend(stack_to_json(reach[1]), 150).shape == (50, live.q.shape[0])


def test_a_motion_shorter_than_a_segment_is_imitated_as_one_stack():
    motion = generate("reach-task", seed=0, duration=0.25).motion
    assert recognise(motion).__class__.__name__ == "Stack"


def test_an_unknown_robot_is_refused(reach):
    with pytest.raises(UnknownRobotError):
        imitate(reach[1], reach[0], "asimo")


def test_bad_mapping_values_are_refused():
    with pytest.raises(ImitationError):
        TargetMapping(frame="elbow")
    with pytest.raises(ImitationError):
        TargetMapping(scale="double")


def test_unidentifiable_targets_are_skipped_and_reported(reach):
    document = _stack_document(reach)
    document["tasks"][1]["target"] = None
    imitation = imitate(document, reach[0], "g1")
    report = imitation_report(imitation)
    assert report["not_imitated"] == [
        {"segment": 0, "task": "left_hand", "reason": "its target is unidentifiable"}
    ]


# ----------------------------------------------------------------------------- CLI


SOTSEQ = str(Path(sys.executable).with_name("sotseq"))  # the installed command


def _sotseq(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([SOTSEQ, *args], capture_output=True, text=True, timeout=300)


def test_cli_imitate_writes_the_motion_report_and_plot(tmp_path, reach):
    teacher = write_motion(reach[0], tmp_path / "teacher.npz")
    out, report, plot = tmp_path / "g1.npz", tmp_path / "report.json", tmp_path / "fig.png"
    done = _sotseq(
        "imitate", str(teacher), "--on", "g1", "-o", str(out), "--report", str(report),
        "--plot", str(plot),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert read_motion(out).robot == "g1"
    assert json.loads(report.read_text())["summary"]["reached"] == 2
    assert plot.stat().st_size > 10_000
    assert "right_hand" in done.stdout


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--on", "asimo"], "asimo"),
        (["--on", "g1", "--stack", "missing.json"], "missing.json"),
        (["--on", "g1", "--scale", "double"], "invalid choice"),
    ],
)
def test_cli_imitate_bad_input_is_one_line_and_writes_nothing(tmp_path, reach, extra, message):
    teacher = write_motion(reach[0], tmp_path / "teacher.npz")
    out = tmp_path / "g1.npz"
    done = _sotseq("imitate", str(teacher), *extra, "-o", str(out))
    assert done.returncode == 2
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_cli_imitate_a_stack_of_another_robot_writes_nothing(tmp_path, reach):
    teacher = write_motion(reach[0], tmp_path / "teacher.npz")
    document = _stack_document(reach)
    document["tasks"][0]["name"] = "head"
    stack = tmp_path / "stack.json"
    stack.write_text(json.dumps(document))
    out = tmp_path / "g1.npz"
    done = _sotseq("imitate", str(teacher), "--on", "g1", "--stack", str(stack), "-o", str(out))
    assert done.returncode == 2 and "head" in done.stderr
    assert not out.exists()


# ----------------------------------------------------------------------------- human → robot


@pytest.mark.slow
@pytest.mark.skipif(not MOCAP.is_dir(), reason="the motion-capture clips are not here")
@pytest.mark.parametrize("robot", ["g1"])
def test_human_punches_are_punches_on_the_robot(robot):
    from sotseq.human.actions import (
        read_action_input,
        recognise_actions,
        trajectories_from_context,
    )
    from sotseq.identification import prepare_identification
    from sotseq.imitation.actions import imitate_actions

    labels = json.loads((MOCAP / "labels.json").read_text())["clips"]
    for clip in ("dataset-1_punch_normal_001.bvh", "dataset-1_punch_normal_002.bvh"):
        source = read_action_input(MOCAP / clip)
        actions = recognise_actions(source.trajectories)
        imitation = imitate_actions(source.trajectories, actions, robot)
        again = recognise_actions(
            trajectories_from_context(prepare_identification(imitation.motion))
        )
        punches = again.counts().get("punch", {})
        expected = labels[clip]["punches"]
        assert punches.get("left_hand", 0) == expected["left"], clip
        assert punches.get("right_hand", 0) == expected["right"], clip


def test_cli_imitate_refuses_a_plot_of_a_recording_before_reading_it(tmp_path):
    out = tmp_path / "talos.npz"
    done = _sotseq("imitate", str(tmp_path / "clip.bvh"), "--on", "talos", "-o", str(out),
                   "--plot", str(tmp_path / "fig.png"))  # fmt: skip
    assert done.returncode == 2 and "--plot" in done.stderr
    assert not out.exists() and not (tmp_path / "fig.png").exists()
