"""ROS bag uploads over real HTTP (``POST /v1/bag``, the ``service`` fixture): the motion and
report equal the library's, the motion goes back into ``/v1/identify``, and every bad upload is
a 4xx with a useful detail — never a 500 — leaving no temporary file behind."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import httpx
import numpy as np
import pytest
from rosbag_samples import (
    ODOMETRY,
    bag_path,
    base_topic,
    joint_topic,
    stamps_of,
    uneven_frames,
    write_topics,
)

from sotseq.io.bags import read_bag

OCTET = {"Content-Type": "application/octet-stream"}
SEED = 20240617


@pytest.fixture(scope="module")
def client(service):
    url, _ = service
    with httpx.Client(base_url=url, timeout=120) as http:
        yield http


@pytest.fixture(scope="module")
def uploads(tmp_path_factory, reach_motion):
    """A ROS 1 bag, an MCAP file and a ROS 2 SQLite file of the reach motion, with odometry."""
    print(f"seed {SEED}")
    folder = tmp_path_factory.mktemp("uploads")
    frames = uneven_frames(reach_motion.n_frames, SEED)
    order = np.random.default_rng(SEED).permutation(len(reach_motion.joint_names))
    stamps = stamps_of(frames, reach_motion.dt)
    files = {}
    for kind in ("ros1", "mcap", "sqlite3"):
        topics = [
            joint_topic(kind, reach_motion, frames, stamps, order),
            base_topic(kind, reach_motion.q[frames, :7], stamps, ODOMETRY, "/odom"),
        ]
        write_topics(folder, kind, topics, kind)
        files[kind] = bag_path(folder, kind, kind, single_file=True)
    return files


def _leftovers() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("sotseq-bag-*")}


@pytest.mark.parametrize("kind", ["ros1", "mcap", "sqlite3"])
def test_an_uploaded_bag_is_the_librarys_motion(client, uploads, kind) -> None:
    before = _leftovers()
    response = client.post(
        "/v1/bag", params={"base_topic": "/odom"}, content=uploads[kind].read_bytes(), headers=OCTET
    )
    assert response.status_code == 200, response.text
    body = response.json()
    local = read_bag(uploads[kind], base_topic="/odom")
    assert np.array_equal(np.array(body["motion"]["q"]), local.motion.q)
    report = body["bag"]
    assert report["schema"] == "sotseq/bag-report/v1" and report["source"] == "the uploaded bag"
    assert report["robot"] == "talos" and report["base"]["kind"] == "topic"
    assert report["messages"] == local.report.messages and report["rate_hz"] == pytest.approx(100)
    assert _leftovers() <= before  # the temporary copy is gone


def test_the_motion_goes_back_into_identify(client, uploads) -> None:
    response = client.post("/v1/bag", content=uploads["ros1"].read_bytes(), headers=OCTET)
    assert response.status_code == 200, response.text
    assert response.json()["bag"]["base"]["kind"] == "feet"
    identified = client.post("/v1/identify", json={"motion": response.json()["motion"]})
    assert identified.status_code == 200, identified.text
    assert [t["name"] for t in identified.json()["tasks"]] == ["right_hand", "left_hand"]


def _cases(uploads) -> list[tuple[str, bytes, dict, dict, int, str]]:
    bag = uploads["mcap"].read_bytes()
    renamed = {"arm_left_1_joint": "arm_left_2_joint", "arm_right_1_joint": "arm_left_2_joint"}
    return [
        ("empty body", b"", OCTET, {}, 400, "no bag: send its bytes"),
        ("JSON content type", bag, {"Content-Type": "application/json"}, {}, 415, "octet-stream"),
        ("no content type", bag, {"Content-Type": ""}, {}, 415, "--data-binary"),
        ("not a bag", b"\x00\x01garbage" * 100, OCTET, {}, 400, "the upload is not a ROS bag"),
        ("truncated", bag[: len(bag) // 2], OCTET, {}, 400, "truncated or corrupt"),
        ("no such topic", bag, OCTET, {"topic": "/joints"}, 400, "no topic '/joints'"),
        ("another type", bag, OCTET, {"topic": "/odom"}, 400, "carries nav_msgs/msg/Odometry"),
        ("URDF robot", bag, OCTET, {"robot": "/etc/robot.urdf"}, 400, "unknown robot"),
        ("map not an object", bag, OCTET, {"joint_map": '"/etc/passwd"'}, 400, "JSON object"),
        ("map not JSON", bag, OCTET, {"joint_map": "{oops"}, 400, "joint_map parameter"),
        ("bad map", bag, OCTET, {"joint_map": json.dumps(renamed)}, 400, "maps both"),
        ("rate out of range", bag, OCTET, {"rate": "nan"}, 422, "rate"),
        ("too many frames", bag, OCTET, {"rate": "100000"}, 413, "limit"),
    ]


def test_bad_uploads_are_4xx_with_a_useful_detail(client, uploads) -> None:
    before = _leftovers()
    for name, content, headers, params, status, fragment in _cases(uploads):
        response = client.post("/v1/bag", params=params, content=content, headers=headers)
        assert response.status_code == status, (name, response.text)
        body = response.json()
        detail = body["message"] if status == 422 else body["detail"]
        assert fragment in detail, (name, detail)
    assert _leftovers() <= before


def test_an_upload_over_the_body_limit_is_413(client, service) -> None:
    _, settings = service
    response = client.post(
        "/v1/bag", content=b"#ROSBAG V2.0\n" + b"\0" * settings.max_body_bytes, headers=OCTET
    )
    assert response.status_code == 413 and "limit" in response.json()["detail"]


def test_other_routes_still_refuse_octet_stream(client, uploads) -> None:
    response = client.post("/v1/identify", content=uploads["ros1"].read_bytes(), headers=OCTET)
    assert response.status_code == 415
