"""Motion capture over real HTTP: BVH retargeting and human actions, and their bad inputs."""

from __future__ import annotations

import httpx
import pytest
from conftest import MOCAP

REACH = MOCAP / "dataset-2_raise-up-right-hand_normal_001.bvh"
PUNCH_RIGHT = MOCAP / "dataset-1_punch_normal_002.bvh"

pytestmark = pytest.mark.skipif(not REACH.is_file(), reason="motion-capture clips not available")

TINY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Head
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
"""


def _tiny(frames: int, frame_time: float = 0.01) -> str:
    """A two-joint skeleton, 10 units tall, 90 units up."""
    header = f"Frames: {frames}\nFrame Time: {frame_time:g}\n"
    return TINY + header + "0 90 0 0 0 0 0 0 0\n" * frames


def _post(service, path: str, body: dict) -> httpx.Response:
    url, _ = service
    return httpx.post(f"{url}{path}", json=body, timeout=120)


def test_bvh_upload_is_retargeted_and_its_motion_is_accepted_back(service) -> None:
    response = _post(service, "/v1/bvh", {"bvh": REACH.read_text()})
    assert response.status_code == 200, response.text
    body = response.json()
    motion, report = body["motion"], body["retargeting"]
    assert motion["robot"] == "human" and len(motion["q"]) == 59
    assert report["skeleton_map"] == "bandai-namco"
    assert 0 < report["mean_error_m"] < 0.06
    assert set(report["joint_errors_m"]) >= {"Hand_R", "Hand_L"}
    # the library's own motion document (with its schema field) goes straight back in
    identified = _post(service, "/v1/identify", {"motion": motion})
    assert identified.status_code == 200, identified.text
    actions = _post(service, "/v1/actions", {"motion": motion})
    assert actions.status_code == 200, actions.text
    assert actions.json()["counts"].get("reach") == {"right_hand": 1}


@pytest.mark.parametrize("cartesian", [False, True])
def test_actions_of_an_uploaded_punch_clip(service, cartesian: bool) -> None:
    body = {"recording": {"bvh": PUNCH_RIGHT.read_text()}, "cartesian": cartesian}
    response = _post(service, "/v1/actions", body)
    assert response.status_code == 200, response.text
    result = response.json()
    assert result["schema"] == "sotseq/actions/v1"
    assert result["counts"]["punch"] == {"right_hand": 5}
    assert (result["retargeting"] is None) == cartesian
    punches = [m for m in result["movements"] if m["label"] == "punch"]
    starts = [m["t_start"] for m in punches]
    assert starts == sorted(starts) and len(set(starts)) == 5


def test_a_named_skeleton_map_that_does_not_fit_names_the_missing_joints(service) -> None:
    body = {"bvh": REACH.read_text(), "skeleton_map": "cmu"}
    response = _post(service, "/v1/bvh", body)
    assert response.status_code == 400
    assert "lacks the mapped joints LeftShoulder" in response.json()["detail"]


@pytest.mark.parametrize(
    ("path", "body", "status", "detail"),
    [
        (
            "/v1/bvh",
            {"bvh": "HIERARCHY\nROOT x {"},
            400,
            "ends where the joint's opening brace should follow",
        ),
        ("/v1/bvh", {"bvh": "not a bvh"}, 400, "must start with HIERARCHY"),
        ("/v1/bvh", {"bvh": _tiny(3, 0.0)}, 400, "frame time 0 s is outside"),
        ("/v1/bvh", {"bvh": _tiny(3)[:-7] + "\n"}, 400, "holds 6 values; the skeleton has"),
        ("/v1/bvh", {"bvh": _tiny(20_001)}, 413, "the limit is 20000"),
        ("/v1/bvh", {"bvh": _tiny(3), "units": "furlong"}, 400, "unknown units 'furlong'"),
        ("/v1/bvh", {"bvh": _tiny(3), "units": -2}, 400, "unit scale must be a positive"),
        ("/v1/bvh", {"bvh": _tiny(30), "skeleton_map": "hrp2"}, 400, "unknown skeleton map"),
        ("/v1/bvh", {"bvh": _tiny(30)}, 400, "matches no shipped skeleton map"),
        (
            "/v1/bvh",
            {"bvh": _tiny(30), "skeleton_map": {"joints": {"Hips": "root_joint"}}},
            400,
            "at least 3",
        ),
        ("/v1/actions", {}, 422, "exactly one of 'motion' and 'recording'"),
        (
            "/v1/actions",
            {"motion": {"q": [[0.0] * 39] * 3, "dt": 0.01}, "recording": {"bvh": _tiny(3)}},
            422,
            "exactly one",
        ),
        (
            "/v1/actions",
            {"motion": {"robot": "human", "q": [[0.0] * 43] * 20, "dt": 0.01}, "cartesian": True},
            422,
            "applies to recordings only",
        ),
    ],
)
def test_bad_motion_capture_requests_get_a_clear_4xx(service, path, body, status, detail) -> None:
    response = _post(service, path, body)
    assert response.status_code == status, response.text
    assert detail in str(response.json()["detail"])


def test_an_unknown_up_axis_is_a_validation_error(service) -> None:
    response = _post(service, "/v1/bvh", {"bvh": _tiny(3), "up": "x"})
    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"][-1] == "up"
