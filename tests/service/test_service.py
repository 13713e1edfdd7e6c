"""The REST service over real HTTP (uvicorn on 127.0.0.1, the ``service`` fixture).

Answers are compared with the library's own; every bad input of the catalogue must come back
as a 4xx whose detail names the problem.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

import httpx
import numpy as np
import pytest
from conftest import API_KEY

from sotseq.identification import identify_stack, stack_to_json
from sotseq.io.motion_files import motion_to_json
from sotseq.sequences.segmentation import segmentation_to_json
from sotseq.sequences.sequence_model import load_model, resolve_model
from sotseq.simulation.scenarios import generate


@pytest.fixture(scope="module")
def client(service):
    url, _ = service
    with httpx.Client(base_url=url, timeout=120) as http:
        yield http


@pytest.fixture(scope="module")
def boxing():
    return generate("boxing", seed=7, noise=1e-3, duration=6.0).motion


def _body(motion) -> dict:
    document = motion_to_json(motion)
    document.pop("schema")
    return document


def _strip(document):
    """JSON round trip with NaN → None, as the service answers."""
    return json.loads(json.dumps(document).replace("NaN", "null"))


def test_health_robots_candidates(client, talos):
    assert client.get("/health").json()["status"] == "ok"
    robots = {r["name"]: r for r in client.get("/v1/robots").json()}
    assert robots["talos"]["nq"] == talos.nq
    assert robots["talos"]["joint_names"] == talos.joint_names
    library = client.get("/v1/robots/talos/candidates").json()
    assert {"right_hand", "left_hand", "com"} <= {c["name"] for c in library["candidates"]}
    missing = client.get("/v1/robots/asimo/candidates")
    assert missing.status_code == 404 and "unknown robot 'asimo'" in missing.json()["detail"]


def _first_punch(boxing):
    """The boxing motion's first punch: one stack (a whole sequence is not one)."""
    punch = boxing.truth["segments"][1]
    start, end = (round(punch[key] / boxing.dt) for key in ("t_start", "t_end"))
    return replace(boxing, q=boxing.q[start:end], truth=None)


@pytest.mark.parametrize("which", ["reach", "boxing"])
def test_identify_matches_library(client, reach_motion, boxing, which):
    motion = reach_motion if which == "reach" else _first_punch(boxing)
    response = client.post("/v1/identify", json={"motion": _body(motion)})
    assert response.status_code == 200, response.text
    expected = _strip(stack_to_json(identify_stack(motion)))
    answer = response.json()
    assert answer["tasks"], answer
    assert [t["name"] for t in answer["tasks"]] == [t["name"] for t in expected["tasks"]]
    for got, want in zip(answer["tasks"], expected["tasks"], strict=True):
        np.testing.assert_allclose(got["target"], want["target"], atol=1e-9)
        assert got["gain"] == pytest.approx(want["gain"], rel=1e-9)


def test_identify_takes_the_family_and_says_it(client, reach_motion):
    """The request may force a family; the answer names the one reported; an unknown one is
    a 422 that names the choices."""
    forced = client.post(
        "/v1/identify", json={"motion": _body(reach_motion), "family": "strict-priority"}
    )
    assert forced.status_code == 200, forced.text
    assert forced.json()["family"] == "strict-priority"
    assert all(task["weight"] is None for task in forced.json()["tasks"])
    unknown = client.post("/v1/identify", json={"motion": _body(reach_motion), "family": "soft"})
    assert unknown.status_code == 422 and "weighted-qp" in unknown.text


def test_identify_with_a_client_library_and_subset(client, reach_motion):
    library = client.get("/v1/robots/talos/candidates").json()
    names = ["right_hand", "left_foot", "right_foot"]  # contacts must be candidates too
    body = {"motion": _body(reach_motion), "library": library, "candidates": names}
    answer = client.post("/v1/identify", json=body).json()
    # the motion's CoM and left-hand tasks are not among the candidates: 74 % stays unexplained
    assert answer["verdict"] == "not explained" and answer["tasks"] == []
    assert [t["name"] for t in answer["closest"]] == ["right_hand"]


def test_segment_matches_library(client, boxing):
    response = client.post("/v1/segment", json={"motion": _body(boxing)})
    assert response.status_code == 200, response.text
    model = load_model(resolve_model("boxing-talos"))
    expected = segmentation_to_json(model.segment(boxing))
    answer = response.json()
    assert answer["model"] == "boxing-talos"
    assert [s["label"] for s in answer["segments"]] == [s["label"] for s in expected["segments"]]
    np.testing.assert_allclose(
        [s["t_start"] for s in answer["segments"]], [s["t_start"] for s in expected["segments"]]
    )
    assert len(answer["segments"]) >= 4


def test_models_listing_and_document(client):
    listing = {m["name"]: m for m in client.get("/v1/models").json()}
    assert listing["boxing-talos"]["shipped"] is True
    document = client.get("/v1/models/boxing-talos").json()
    assert document["schema"] == "sotseq/sequence-model/v1"
    missing = client.get("/v1/models/nothing-here")
    assert missing.status_code == 404 and "unknown model 'nothing-here'" in missing.text


def _wait(client, job: dict, timeout: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout
    while job["status"] in ("queued", "running"):
        assert time.monotonic() < deadline, job
        time.sleep(0.2)
        job = client.get(job["status_url"]).json()
    return job


def test_train_as_a_job_then_segment_and_delete(client, service):
    _, settings = service
    demos = [_body(generate("boxing", seed=s, noise=1e-3, duration=4.0).motion) for s in (50, 51)]
    body = {"name": "tiny-boxing", "demonstrations": demos, "labels": True}
    assert client.post("/v1/models", json=body).status_code == 401
    headers = {"X-API-Key": API_KEY}
    response = client.post("/v1/models", json=body, headers=headers)
    assert response.status_code == 202, response.text
    job = _wait(client, response.json())
    assert job["status"] == "done", job
    assert (settings.model_dir / "tiny-boxing.json").is_file()
    listing = {m["name"]: m for m in client.get("/v1/models").json()}
    assert listing["tiny-boxing"]["shipped"] is False
    assert client.post("/v1/models", json=body, headers=headers).status_code == 409
    segmented = client.post("/v1/segment", json={"motion": demos[0], "model": "tiny-boxing"})
    assert segmented.status_code == 200 and segmented.json()["model"] == "tiny-boxing"
    assert client.delete("/v1/models/tiny-boxing").status_code == 401
    assert client.delete("/v1/models/tiny-boxing", headers=headers).status_code == 204
    assert client.get("/v1/models/tiny-boxing").status_code == 404


def test_a_failing_job_reports_why(client):
    demo = _body(generate("boxing", seed=52, duration=4.0).motion)
    body = {"name": "bad-effectors", "demonstrations": [demo], "labels": False, "states": 40}
    response = client.post("/v1/models", json=body, headers={"X-API-Key": API_KEY})
    assert response.status_code == 202
    job = _wait(client, response.json())
    assert job["status"] == "failed" and job["detail"]
    assert client.get("/v1/jobs/not-a-job").status_code == 404


def _motion(talos, **changes) -> dict:
    q = np.tile(talos.reference_posture, (50, 1))
    document = {"robot": "talos", "dt": 0.005, "q": q.tolist()}
    document.update(changes)
    return {"motion": document}


def _catalogue(talos) -> list[tuple[str, str, str, dict, dict, int, str]]:
    """(case, method, path, json body, headers, status, detail substring)."""
    posture = talos.reference_posture
    nan = np.tile(posture, (50, 1)).tolist()
    nan[10][12] = float("nan")
    key = {"X-API-Key": API_KEY}
    wrong_key = {"X-API-Key": "guess"}
    long_q = np.tile(posture, (20_001, 1)).tolist()
    demo = _motion(talos)["motion"]
    return [
        ("nan", "POST", "/v1/identify", _motion(talos, q=nan), {}, 400, "NaN"),
        ("ragged", "POST", "/v1/identify", _motion(talos, q=[[0.0] * 39, [0.0]]), {}, 400, "q"),
        ("width", "POST", "/v1/identify", _motion(talos, q=[[0.0] * 5] * 50), {}, 400, "columns"),
        ("1-D", "POST", "/v1/identify", {"motion": {"dt": 0.005, "q": [1.0]}}, {}, 422, "q"),
        ("empty", "POST", "/v1/identify", _motion(talos, q=[]), {}, 400, "empty"),
        ("one frame", "POST", "/v1/identify", _motion(talos, q=[posture.tolist()]), {}, 400, "2"),
        ("robot", "POST", "/v1/identify", _motion(talos, robot="asimo"), {}, 400, "unknown robot"),
        (
            "urdf path",
            "POST",
            "/v1/identify",
            _motion(talos, robot="/etc/passwd"),
            {},
            400,
            "unknown robot",
        ),
        (
            "frame",
            "POST",
            "/v1/identify",
            {
                **_motion(talos),
                "library": {
                    "candidates": [{"name": "x", "kind": "frame_position", "frame": "nose"}]
                },
            },
            {},
            400,
            "unknown frame 'nose'",
        ),
        (
            "task",
            "POST",
            "/v1/identify",
            {**_motion(talos), "candidates": ["tail"]},
            {},
            400,
            "unknown task 'tail'",
        ),
        (
            "joint name",
            "POST",
            "/v1/identify",
            _motion(talos, joint_names=["knee"] * 32),
            {},
            400,
            "unknown joint 'knee'",
        ),
        (
            "joint count",
            "POST",
            "/v1/identify",
            _motion(talos, joint_names=talos.joint_names[:-1]),
            {},
            400,
            "lacks 1",
        ),
        ("dt zero", "POST", "/v1/identify", _motion(talos, dt=0), {}, 400, "dt"),
        ("dt negative", "POST", "/v1/identify", _motion(talos, dt=-0.01), {}, 400, "dt"),
        ("no dt", "POST", "/v1/identify", _motion(talos, dt=None), {}, 400, "dt"),
        (
            "timestamps",
            "POST",
            "/v1/identify",
            _motion(talos, dt=None, timestamps=[0.0] * 50),
            {},
            400,
            "increase",
        ),
        ("oversized", "POST", "/v1/identify", _motion(talos, q=long_q), {}, 413, "limit"),
        (
            "model",
            "POST",
            "/v1/segment",
            {**_motion(talos), "model": "nothing"},
            {},
            400,
            "unknown model",
        ),
        (
            "traversal body",
            "POST",
            "/v1/segment",
            {**_motion(talos), "model": "../../etc/passwd"},
            {},
            422,
            "pattern",
        ),
        ("short segment", "POST", "/v1/segment", _motion(talos), {}, 400, "at least"),
        ("traversal get", "GET", "/v1/models/..%2F..%2Fetc%2Fpasswd", {}, {}, 404, ""),
        ("dotted get", "GET", "/v1/models/.hidden", {}, {}, 400, "invalid model name"),
        ("traversal delete", "DELETE", "/v1/models/..", {}, key, 404, ""),
        ("shipped delete", "DELETE", "/v1/models/boxing-talos", {}, key, 403, "shipped"),
        ("wrong key", "DELETE", "/v1/models/boxing-talos", {}, wrong_key, 401, "API key"),
        (
            "train key",
            "POST",
            "/v1/models",
            {"name": "x", "demonstrations": [demo]},
            wrong_key,
            401,
            "API key",
        ),
        (
            "train labels",
            "POST",
            "/v1/models",
            {"name": "x", "demonstrations": [demo]},
            key,
            400,
            "no labelled segments",
        ),
        (
            "train name",
            "POST",
            "/v1/models",
            {"name": "../x", "demonstrations": [demo]},
            key,
            422,
            "pattern",
        ),
        ("extra field", "POST", "/v1/identify", {**_motion(talos), "x": 1}, {}, 422, "x"),
    ]


def test_bad_input_catalogue(client, talos):
    for case, method, path, body, headers, status, detail in _catalogue(talos):
        content = json.dumps(body).encode() if body else None
        response = client.request(
            method,
            path,
            content=content,
            headers={**headers, "content-type": "application/json"},
        )
        assert response.status_code == status, (case, response.status_code, response.text)
        assert detail in json.dumps(response.json()["detail"]), (case, response.text)


def test_body_limit(client, service):
    _, settings = service
    big = b" " * (settings.max_body_bytes + 1)
    response = client.post(
        "/v1/identify", content=big, headers={"content-type": "application/json"}
    )
    assert response.status_code == 413 and "limit" in response.json()["detail"]

    def chunks():  # no Content-Length: the limit is counted as the body streams in
        for _ in range(settings.max_body_bytes // 2**20 + 2):
            yield b" " * 2**20

    response = client.post(
        "/v1/identify", content=chunks(), headers={"content-type": "application/json"}
    )
    assert response.status_code == 413
