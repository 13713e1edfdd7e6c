"""The arms a candidate library names (shoulder and elbow joints of each hand).

Checked against the kinematics, not against the file: turning the named shoulder joint moves
the hand on a sphere about that joint (its distance to the shoulder stays), and bending the
named elbow changes that distance — which is what ``actions`` reads as the arm's extension.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sotseq.errors import CandidateLibraryError, UnknownJointError
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import load_robot

ROBOTS = ("talos", "romeo", "g1", "human")


def _hand_to_shoulder(robot, library, hand: str, q: np.ndarray) -> float:
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, q)
    shoulder, _ = library.arm_joints(hand)
    frame = library[hand].frame_index
    return float(np.linalg.norm(data.oMf[frame].translation - data.oMi[shoulder].translation))


def _turned(robot, joint: int, angle: float) -> np.ndarray:
    q = robot.reference_posture.copy()
    index = robot.model.joints[joint].idx_q
    low, high = robot.model.lowerPositionLimit[index], robot.model.upperPositionLimit[index]
    q[index] = np.clip(q[index] + angle, low, high)
    return q


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("hand", ["right_hand", "left_hand"])
def test_shipped_arms_are_a_shoulder_and_an_elbow(name, hand):
    robot = load_robot(name)
    library = load_candidates(robot)
    shoulder, elbow = library.arm_joints(hand)
    rest = _hand_to_shoulder(robot, library, hand, robot.reference_posture)
    for angle in (-0.4, 0.4):  # the shoulder turns the arm about itself
        turned = _hand_to_shoulder(robot, library, hand, _turned(robot, shoulder, angle))
        assert turned == pytest.approx(rest, abs=1e-3), (name, hand, angle)
    bent = [
        _hand_to_shoulder(robot, library, hand, _turned(robot, elbow, angle)) for angle in (-1, 1)
    ]
    assert max(abs(b - rest) for b in bent) > 0.02, (name, hand, bent, rest)


def test_arms_round_trip_through_json_and_subsets():
    robot = load_robot("talos")
    library = load_candidates(robot)
    again = CandidateLibrary.from_json(robot, library.to_json())
    assert again.arms == library.arms and set(again.arms) == {"right_hand", "left_hand"}
    assert library.subset(["right_hand", "com"]).arms == {"right_hand": library.arms["right_hand"]}
    assert "arms" not in library.subset(["com"]).to_json()


@pytest.mark.parametrize(
    ("arms", "error", "message"),
    [
        ({"com": {"shoulder": "arm_right_2_joint", "elbow": "arm_right_4_joint"}},
         CandidateLibraryError, "not a frame candidate"),
        ({"nose": {"shoulder": "arm_right_2_joint", "elbow": "arm_right_4_joint"}},
         CandidateLibraryError, "not a frame candidate"),
        ({"right_hand": {"shoulder": "arm_right_2_joint"}}, CandidateLibraryError, "exactly"),
        ({"right_hand": {"shoulder": "arm_right_2_joint", "elbow": "knee"}},
         UnknownJointError, "unknown joint 'knee'"),
        ({"right_hand": {"shoulder": 3, "elbow": "arm_right_4_joint"}},
         UnknownJointError, "unknown joint '3'"),
        ({"right_hand": "arm_right_2_joint"}, CandidateLibraryError, "exactly"),
        ([1, 2], CandidateLibraryError, "'arms' must be an object"),
    ],
    ids=["not a frame", "no such candidate", "no elbow", "unknown joint", "not a name",
         "not an object", "arms not an object"],
)  # fmt: skip
def test_bad_arms_are_refused_with_the_reason(arms, error, message):
    robot = load_robot("talos")
    document = load_candidates(robot).to_json() | {"arms": arms}
    with pytest.raises(error, match=message):
        CandidateLibrary.from_json(robot, document)
