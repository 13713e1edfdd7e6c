"""Hostile HTTP requests against a real service (uvicorn on 127.0.0.1): none may hang or 5xx.

A catalogue of kinds of input a hostile or careless client sends — raw bytes, wrong content
types, text that is not UTF-8, NaN/Infinity/1e400 in every numeric field, absurd sizes and
counts, huge integers, deep nesting, wrong shapes, unknown names, resampling bombs, BVH text
with line separators — each must be answered 4xx within 5 s with a JSON ``detail`` on one line
(a 422 lists its errors in ``detail`` and sums them up on one line in ``message``). Then raw
bytes under arbitrary content types, fuzzed by Hypothesis: no 5xx, no hang. Then the
deadline, the compute slots and the memory estimate, on a server with small limits, and
SIGTERM while a request computes, on a real ``sotseq serve``.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from conftest import free_port, serving, wait_until_up
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sotseq.robots.model import load_robot

TIMEOUT = 5.0  # [s] every hostile request is answered within this


# -- servers ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def client(service) -> Iterator[httpx.Client]:
    url, _ = service
    with httpx.Client(base_url=url, timeout=TIMEOUT) as http:
        yield http


def assert_refused(response: httpx.Response, case: str) -> None:
    """A 4xx, JSON, whose detail is one line (a 422: ``message`` is)."""
    assert 400 <= response.status_code < 500, (case, response.status_code, response.text[:300])
    assert response.headers["content-type"].startswith("application/json"), case
    assert response.headers.get("x-request-id"), case
    answer = response.json()
    detail = answer["detail"]
    line = answer["message"] if isinstance(detail, list) else detail
    assert isinstance(line, str) and line and "\n" not in line, (case, answer)
    assert len(line) <= 600, (case, len(line))


# -- the catalogue -----------------------------------------------------------------------------

TALOS = load_robot("talos")
HUMAN = load_robot("human")
POSTURE = TALOS.reference_posture.tolist()


def q_rows(n: int = 50, posture: list[float] | None = None) -> list[list[float]]:
    return [list(posture or POSTURE) for _ in range(n)]


def motion(**changes: Any) -> dict[str, Any]:
    document: dict[str, Any] = {"robot": "talos", "dt": 0.005, "q": q_rows()}
    document.update(changes)
    return {k: v for k, v in document.items() if v is not None}


def text(document: Any) -> bytes:
    """JSON as Python writes it: NaN and Infinity as the bare words JSON does not have."""
    return json.dumps(document, allow_nan=True).encode()


def with_value(row: int, column: int, value: Any) -> list[list[Any]]:
    q: list[list[Any]] = q_rows()
    q[row][column] = value
    return q


def raw_q(token: str) -> bytes:
    """An identify body whose q[3][10] is the raw JSON ``token`` (1e400, a 40-digit integer)."""
    body = text({"motion": motion(q=with_value(3, 10, 12345.678))})
    return body.replace(b"12345.678", token.encode())


def deep(levels: int, leaf: str = "0") -> str:
    return "[" * levels + leaf + "]" * levels


def nested_object(levels: int) -> dict[str, Any]:
    document: dict[str, Any] = {}
    for _ in range(levels):
        document = {"a": document}
    return document


BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
0 90 0 0 0 0 0 0 0
"""


def bvh(text_: str, **changes: Any) -> dict[str, Any]:
    return {"bvh": text_, **changes}


JSON = "application/json"
Case = tuple[str, str, str, bytes | None, str | None]


def catalogue() -> list[Case]:
    """(kind, method, path, body bytes, content type)."""
    identify = "/v1/identify"
    segment = "/v1/segment"
    nan_dt = text({"motion": motion(dt=float("nan"))})
    human_q = q_rows(300, HUMAN.reference_posture.tolist())
    cases: list[Case] = [
        # raw bytes and content types
        ("empty body", "POST", identify, b"", JSON),
        ("not JSON", "POST", identify, b"not json at all", JSON),
        ("truncated JSON", "POST", identify, b'{"motion": {"q": [[0.1, ', JSON),
        ("NUL bytes", "POST", identify, b"\x00" * 64, JSON),
        ("latin-1 text as JSON", "POST", identify, '{"motion": "é"}'.encode("latin-1"), JSON),
        ("non-UTF-8, text/plain", "POST", identify, b"\xff\xfe\xfa garbage", "text/plain"),
        ("non-UTF-8, no content type", "POST", identify, b"\xff\xfe\xfa garbage", None),
        ("UTF-16 JSON", "POST", identify, json.dumps({"motion": {}}).encode("utf-16"), JSON),
        ("JSON as text/plain", "POST", identify, text({"motion": motion()}), "text/plain"),
        (
            "JSON as octet-stream",
            "POST",
            segment,
            text({"motion": motion()}),
            "application/octet-stream",
        ),
        (
            "multipart",
            "POST",
            identify,
            b"--x\r\n\r\nhi\r\n--x--",
            "multipart/form-data; boundary=x",
        ),
        ("form encoded", "POST", identify, b"motion=1&q=2", "application/x-www-form-urlencoded"),
        ("malformed content type", "POST", identify, b"{}", "application/;;;==="),
        ("null document", "POST", identify, b"null", JSON),
        ("array document", "POST", identify, b"[1, 2, 3]", JSON),
        ("string document", "POST", identify, b'"motion"', JSON),
        ("number document", "POST", identify, b"1e400", JSON),
        (
            "lone surrogate robot",
            "POST",
            identify,
            b'{"motion": {"robot": "\\ud800", "dt": 0.005, "q": [[0]]}}',
            JSON,
        ),
        ("NUL in robot name", "POST", identify, text({"motion": motion(robot="ta\x00los")}), JSON),
        # non-finite and absurd numbers, in every numeric field
        (
            "NaN in q",
            "POST",
            identify,
            text({"motion": motion(q=with_value(3, 10, float("nan")))}),
            JSON,
        ),
        (
            "Infinity in q",
            "POST",
            identify,
            text({"motion": motion(q=with_value(3, 10, float("inf")))}),
            JSON,
        ),
        (
            "-Infinity in q",
            "POST",
            identify,
            text({"motion": motion(q=with_value(3, 10, -float("inf")))}),
            JSON,
        ),
        ("1e400 in q", "POST", identify, raw_q("1e400"), JSON),
        ("40-digit integer in q", "POST", identify, raw_q("1" * 40), JSON),
        ("5000-digit integer in q", "POST", identify, raw_q("9" * 5000), JSON),
        (
            "1e308 joint value",
            "POST",
            identify,
            text({"motion": motion(q=with_value(3, 10, 1e308))}),
            JSON,
        ),
        (
            "root 1e9 m away",
            "POST",
            identify,
            text({"motion": motion(q=with_value(3, 0, 1e9))}),
            JSON,
        ),
        ("NaN dt", "POST", identify, nan_dt, JSON),
        ("Infinity dt", "POST", identify, text({"motion": motion(dt=float("inf"))}), JSON),
        (
            "1e400 dt",
            "POST",
            identify,
            text({"motion": motion(dt=123.5)}).replace(b"123.5", b"1e400"),
            JSON,
        ),
        ("1e308 dt", "POST", identify, text({"motion": motion(dt=1e308)}), JSON),
        ("1e-300 dt", "POST", identify, text({"motion": motion(dt=1e-300)}), JSON),
        ("zero dt", "POST", identify, text({"motion": motion(dt=0)}), JSON),
        ("string dt", "POST", identify, text({"motion": motion(dt="fast")}), JSON),
        (
            "NaN in timestamps",
            "POST",
            identify,
            text(
                {
                    "motion": motion(
                        dt=None, timestamps=[0.0, float("nan")] + [0.1 * k for k in range(2, 50)]
                    )
                }
            ),
            JSON,
        ),
        (
            "timestamps beyond 1e11 s",
            "POST",
            identify,
            text({"motion": motion(dt=None, timestamps=[1e12 + k for k in range(50)])}),
            JSON,
        ),
        (
            "resampling bomb",
            "POST",
            identify,
            text({"motion": motion(dt=None, q=q_rows(4), timestamps=[0, 0.001, 0.002, 300])}),
            JSON,
        ),
        (
            "resampling bomb, segment",
            "POST",
            segment,
            text({"motion": motion(dt=None, q=q_rows(4), timestamps=[0, 1e-5, 2e-5, 1e4])}),
            JSON,
        ),
        ("NaN window", "POST", identify, text({"motion": motion(), "window": float("nan")}), JSON),
        ("1e300 window", "POST", identify, text({"motion": motion(), "window": 1e300}), JSON),
        ("negative window", "POST", identify, text({"motion": motion(), "window": -0.1}), JSON),
        (
            "Infinity noise_std",
            "POST",
            identify,
            text({"motion": motion(), "noise_std": float("inf")}),
            JSON,
        ),
        ("huge noise_std", "POST", identify, text({"motion": motion(), "noise_std": 1e200}), JSON),
        # shapes, sizes and counts
        ("q as text", "POST", identify, text({"motion": motion(q="[[0]]")}), JSON),
        ("q as object", "POST", identify, text({"motion": motion(q={"a": 1})}), JSON),
        ("q one-dimensional", "POST", identify, text({"motion": motion(q=POSTURE)}), JSON),
        ("q three-dimensional", "POST", identify, text({"motion": motion(q=[q_rows(2)])}), JSON),
        ("q ragged", "POST", identify, text({"motion": motion(q=[POSTURE, POSTURE[:5]])}), JSON),
        ("q empty rows", "POST", identify, text({"motion": motion(q=[[], []])}), JSON),
        ("q no frames", "POST", identify, text({"motion": motion(q=[])}), JSON),
        ("q strings", "POST", identify, text({"motion": motion(q=[["0"] * 39] * 50)}), JSON),
        ("q booleans", "POST", identify, text({"motion": motion(q=[[True] * 39] * 50)}), JSON),
        ("q width 5", "POST", identify, text({"motion": motion(q=[[0.0] * 5] * 50)}), JSON),
        ("q 20 001 frames", "POST", identify, text({"motion": motion(q=q_rows(20_001))}), JSON),
        (
            "q 10 000 columns",
            "POST",
            identify,
            text({"motion": motion(q=[[0.0] * 10_000] * 3)}),
            JSON,
        ),
        ("body over 8 MiB", "POST", identify, b" " * (8 * 2**20 + 1), JSON),
        ("deep list 100 000", "POST", identify, deep(100_000).encode(), JSON),
        (
            "deep list 40 in q",
            "POST",
            identify,
            b'{"motion": {"dt": 0.005, "q": ' + deep(40).encode() + b"}}",
            JSON,
        ),
        (
            "deep object in library",
            "POST",
            identify,
            text({"motion": motion(), "library": nested_object(200)}),
            JSON,
        ),
        (
            "deep object in truth",
            "POST",
            identify,
            text({"motion": motion(truth=nested_object(40))}),
            JSON,
        ),
        (
            "library of 100 000 keys",
            "POST",
            identify,
            text({"motion": motion(), "library": {str(k): k for k in range(100_000)}}),
            JSON,
        ),
        # unknown names
        ("unknown robot", "POST", identify, text({"motion": motion(robot="asimo")}), JSON),
        ("URDF path robot", "POST", identify, text({"motion": motion(robot="/etc/passwd")}), JSON),
        ("10 kB robot name", "POST", identify, text({"motion": motion(robot="r" * 10_000)}), JSON),
        (
            "unknown joint names",
            "POST",
            identify,
            text({"motion": motion(joint_names=["knee"] * 32)}),
            JSON,
        ),
        (
            "10 000 joint names",
            "POST",
            identify,
            text({"motion": motion(joint_names=[f"j{k}" for k in range(10_000)])}),
            JSON,
        ),
        (
            "unknown candidate",
            "POST",
            identify,
            text({"motion": motion(), "candidates": ["tail"]}),
            JSON,
        ),
        (
            "100 000 candidates",
            "POST",
            identify,
            text({"motion": motion(), "candidates": ["x"] * 100_000}),
            JSON,
        ),
        (
            "unknown frame in library",
            "POST",
            identify,
            text(
                {
                    "motion": motion(),
                    "library": {
                        "candidates": [{"name": "x", "kind": "frame_position", "frame": "nose"}]
                    },
                }
            ),
            JSON,
        ),
        (
            "library of wrong types",
            "POST",
            identify,
            text({"motion": motion(), "library": {"candidates": "all"}}),
            JSON,
        ),
        ("unknown contact", "POST", identify, text({"motion": motion(contacts=["tail"])}), JSON),
        ("extra field", "POST", identify, text({"motion": motion(), "x": 1}), JSON),
        # segment
        ("unknown model", "POST", segment, text({"motion": motion(), "model": "nothing"}), JSON),
        (
            "model path traversal",
            "POST",
            segment,
            text({"motion": motion(), "model": "../../etc/passwd"}),
            JSON,
        ),
        (
            "model name 10 kB",
            "POST",
            segment,
            text({"motion": motion(), "model": "m" * 10_000}),
            JSON,
        ),
        (
            "segment NaN",
            "POST",
            segment,
            text({"motion": motion(q=with_value(3, 10, float("nan")))}),
            JSON,
        ),
        ("segment too short", "POST", segment, text({"motion": motion()}), JSON),
        (
            "segment another robot's motion",
            "POST",
            segment,
            text({"motion": {"robot": "human", "dt": 0.005, "q": human_q}}),
            JSON,
        ),
        # BVH
        ("BVH empty", "POST", "/v1/bvh", text(bvh("")), JSON),
        ("BVH garbage", "POST", "/v1/bvh", text(bvh("hello world")), JSON),
        ("BVH with U+2028", "POST", "/v1/bvh", text(bvh(BVH.replace("\n", "\u2028"))), JSON),
        ("BVH with form feeds", "POST", "/v1/bvh", text(bvh(BVH.replace("\n", "\x0c"))), JSON),
        (
            "BVH with \\x1c and \\x85",
            "POST",
            "/v1/bvh",
            text(bvh(BVH.replace("{\n", "{\x1c").replace("}\n", "}\x85"))),
            JSON,
        ),
        (
            "BVH with vertical tabs in values",
            "POST",
            "/v1/bvh",
            text(bvh(BVH.replace("0 90 0", "0\x0b90\x0b0"))),
            JSON,
        ),
        (
            "BVH 10^12 frames",
            "POST",
            "/v1/bvh",
            text(bvh(BVH.replace("Frames: 2", "Frames: 999999999999"))),
            JSON,
        ),
        ("BVH NaN frame time", "POST", "/v1/bvh", text(bvh(BVH.replace("0.0333333", "nan"))), JSON),
        ("BVH zero frame time", "POST", "/v1/bvh", text(bvh(BVH.replace("0.0333333", "0"))), JSON),
        (
            "BVH 1e400 channel",
            "POST",
            "/v1/bvh",
            text(bvh(BVH.replace("0 90 0 0", "0 1e400 0 0", 1))),
            JSON,
        ),
        (
            "BVH 10^6 channels",
            "POST",
            "/v1/bvh",
            text(bvh(BVH.replace("CHANNELS 6", "CHANNELS 1000000"))),
            JSON,
        ),
        ("BVH unknown units", "POST", "/v1/bvh", text(bvh(BVH, units="furlongs")), JSON),
        ("BVH negative units", "POST", "/v1/bvh", text(bvh(BVH, units=-1.0)), JSON),
        ("BVH 1e308 units", "POST", "/v1/bvh", text(bvh(BVH, units=1e308)), JSON),
        ("BVH up x", "POST", "/v1/bvh", text(bvh(BVH, up="x")), JSON),
        ("BVH unknown skeleton map", "POST", "/v1/bvh", text(bvh(BVH, skeleton_map="nope")), JSON),
        (
            "BVH skeleton map of wrong types",
            "POST",
            "/v1/bvh",
            text(bvh(BVH, skeleton_map={"joints": 5})),
            JSON,
        ),
        (
            "BVH deep skeleton map",
            "POST",
            "/v1/bvh",
            text(bvh(BVH, skeleton_map=nested_object(100))),
            JSON,
        ),
        # actions
        ("actions of nothing", "POST", "/v1/actions", b"{}", JSON),
        (
            "actions of both",
            "POST",
            "/v1/actions",
            text({"motion": motion(), "recording": bvh(BVH)}),
            JSON,
        ),
        (
            "actions cartesian motion",
            "POST",
            "/v1/actions",
            text({"motion": motion(robot="human", q=human_q), "cartesian": True}),
            JSON,
        ),
        (
            "actions NaN motion",
            "POST",
            "/v1/actions",
            text({"motion": motion(q=with_value(3, 10, float("nan")))}),
            JSON,
        ),
        (
            "actions BVH garbage",
            "POST",
            "/v1/actions",
            text({"recording": bvh("MOTION\u2028Frames: 1")}),
            JSON,
        ),
        (
            "actions resampling bomb",
            "POST",
            "/v1/actions",
            text({"motion": motion(dt=None, q=q_rows(4), timestamps=[0, 0.001, 0.002, 300])}),
            JSON,
        ),
        # read-only routes
        ("unknown robot's candidates", "GET", "/v1/robots/asimo/candidates", None, None),
        ("10 kB robot in path", "GET", "/v1/robots/" + "r" * 10_000 + "/candidates", None, None),
        ("NUL robot in path", "GET", "/v1/robots/%00/candidates", None, None),
        ("surrogate robot in path", "GET", "/v1/robots/%ED%A0%80/candidates", None, None),
        ("unknown model document", "GET", "/v1/models/nothing-here", None, None),
        ("model traversal in path", "GET", "/v1/models/..%2F..%2Fetc%2Fpasswd", None, None),
        ("model NUL in path", "GET", "/v1/models/a%00b", None, None),
        ("unknown job", "GET", "/v1/jobs/" + "j" * 500, None, None),
        ("robots with a non-UTF-8 body", "GET", "/v1/robots", b"\xff\xff", "text/plain"),
        ("POST to a read-only route", "POST", "/v1/robots", b"{}", JSON),
        ("unknown route", "GET", "/v1/everything", None, None),
    ]
    return cases


CATALOGUE = catalogue()


def test_the_catalogue_is_large_and_distinct():
    kinds = [case[0] for case in CATALOGUE]
    assert len(kinds) == len(set(kinds))
    assert len(kinds) >= 60


@pytest.mark.parametrize("case", CATALOGUE, ids=[case[0] for case in CATALOGUE])
def test_hostile_request_is_refused_with_a_one_line_detail(client, case):
    kind, method, path, body, content_type = case
    headers = {"content-type": content_type} if content_type is not None else {}
    started = time.monotonic()
    response = client.request(method, path, content=body, headers=headers)
    assert time.monotonic() - started < TIMEOUT, kind
    assert_refused(response, kind)


def test_the_service_still_answers_after_the_catalogue(client):
    assert client.get("/health").status_code == 200
    assert client.get("/v1/robots").status_code == 200


def test_an_unexpected_error_is_a_logged_json_500_with_the_request_id(caplog, tmp_path):
    def add_a_defect(app: Any) -> None:
        @app.get("/defect")
        def defect() -> None:
            raise RuntimeError("a defect")

    with (
        caplog.at_level("ERROR", logger="service.middleware"),
        serving(add_a_defect, model_dir=tmp_path) as url,
    ):
        response = httpx.get(f"{url}/defect", timeout=TIMEOUT)
    assert response.status_code == 500
    request_id = response.headers["x-request-id"]
    assert response.json() == {
        "detail": f"internal error; quote request id {request_id} to the operator",
        "request_id": request_id,
    }
    assert any(request_id in record.getMessage() for record in caplog.records)


# -- raw-byte fuzzing --------------------------------------------------------------------------

FUZZED_PATHS = [
    "/v1/identify",
    "/v1/segment",
    "/v1/bvh",
    "/v1/actions",
    "/v1/imitate",
    "/v1/robots",
]
CONTENT_TYPES = st.one_of(
    st.none(),
    st.sampled_from(
        [
            JSON,
            "application/json; charset=latin-1",
            "application/vnd.api+json",
            "text/plain",
            "text/plain; charset=utf-16",
            "application/octet-stream",
            "multipart/form-data; boundary=x",
            "",
            "*/*",
        ]
    ),
    st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=40),
)
TEMPLATE = text({"motion": motion(q=q_rows(3)), "window": 0.1})


@st.composite
def mutated_template(draw: st.DrawFn) -> bytes:
    """The template body with a few bytes replaced, inserted or cut."""
    body = bytearray(TEMPLATE)
    for _ in range(draw(st.integers(1, 6))):
        at = draw(st.integers(0, len(body) - 1))
        action = draw(st.sampled_from(["replace", "insert", "cut"]))
        byte = draw(st.sampled_from([*b'{}[]",:.-eE0123456789 ', 0x00, 0xFF, 0x80]))
        if action == "replace":
            body[at] = byte
        elif action == "insert":
            body.insert(at, byte)
        else:
            del body[at : at + draw(st.integers(1, 50))]
    return bytes(body)


BODIES = st.one_of(
    st.binary(max_size=512),
    st.text(max_size=200).map(lambda s: s.encode("utf-8", "surrogatepass")),
    mutated_template(),
)


def test_raw_bodies_never_5xx_nor_hang(client, record_property):
    statuses: dict[int, int] = {}

    @settings(
        max_examples=1500,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(path=st.sampled_from(FUZZED_PATHS), content_type=CONTENT_TYPES, body=BODIES)
    def post(path: str, content_type: str | None, body: bytes) -> None:
        headers = {"content-type": content_type} if content_type is not None else {}
        try:
            response = client.post(path, content=body, headers=headers)
        except httpx.LocalProtocolError:  # a header httpx itself will not send
            return
        statuses[response.status_code] = statuses.get(response.status_code, 0) + 1
        assert response.status_code < 500, (path, content_type, body[:200], response.text[:300])
        response.json()  # every answer is JSON

    post()
    total = sum(statuses.values())
    print(f"\nraw-body fuzzing: {total} requests, statuses {sorted(statuses.items())}")
    record_property("raw_body_cases", total)
    assert total >= 1400


# -- deadline, compute slots, memory estimate ----------------------------------------------------


def swinging_motion(frames: int) -> dict[str, Any]:
    """Talos at its reference posture swinging one knee, ``frames`` frames at 200 Hz."""
    q = np.tile(TALOS.reference_posture, (frames, 1))
    q[:, 10] += 0.3 * np.sin(np.linspace(0, frames / 200, frames))
    return {"robot": "talos", "dt": 0.005, "q": q.tolist()}


@pytest.fixture(scope="module")
def limited() -> Iterator[str]:
    """A service with a 0.5 s deadline and one compute slot."""
    with serving(request_timeout=0.5, compute_slots=1) as url:
        yield url


def test_memory_estimate_refuses_before_computing():
    body = {"motion": motion(q=q_rows(1000))}  # 68 MiB by the estimate, 41 MiB to segment
    with serving(max_request_bytes=32 * 2**20) as url:
        started = time.monotonic()
        response = httpx.post(f"{url}/v1/identify", json=body, timeout=TIMEOUT)
        segmented = httpx.post(f"{url}/v1/segment", json=body, timeout=TIMEOUT)
    assert response.status_code == 413, response.text
    detail = response.json()["detail"]
    assert "MiB" in detail and "max_request_bytes" in detail
    assert time.monotonic() - started < 4.0
    assert segmented.status_code == 413 and "segmenting" in segmented.json()["detail"]


def test_deadline_answers_503_and_the_slot_stays_held(limited):
    """A computation past its 0.5 s deadline is a 503; it goes on holding the only slot, so a
    second request waiting for it gets the other 503 — each within the deadline and a bit."""
    body = {"motion": swinging_motion(3000)}  # seconds to identify
    with httpx.Client(base_url=limited, timeout=TIMEOUT) as http:
        started = time.monotonic()
        first = http.post("/v1/identify", json=body)
        elapsed = time.monotonic() - started
        assert first.status_code == 503, first.text
        assert "deadline" in first.json()["detail"] and first.json()["request_id"]
        assert first.headers["retry-after"] and elapsed < 3.0
        second = http.post("/v1/identify", json=body)
        assert second.status_code == 503, second.text
        assert "compute slot" in second.json()["detail"]
        assert http.get("/health").status_code == 200  # the event loop stays free


@pytest.mark.slow  # starting a server process takes ~10 s on a loaded machine
def test_sigterm_while_computing_ends_the_process(tmp_path):
    """A real ``sotseq serve`` computing a long identification exits within seconds of SIGTERM."""
    port = free_port()
    env = {
        **os.environ,
        "SOTSEQ_MODEL_DIR": str(tmp_path),
        "SOTSEQ_SHUTDOWN_TIMEOUT": "1",
        "SOTSEQ_REQUEST_TIMEOUT": "600",
    }
    sotseq = Path(sys.executable).with_name("sotseq")
    process = subprocess.Popen(
        [str(sotseq), "serve", "--host", "127.0.0.1", "--port", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        url = f"http://127.0.0.1:{port}"
        wait_until_up(url, 60)
        body = {"motion": swinging_motion(4000)}

        def post() -> None:
            with contextlib.suppress(httpx.HTTPError):
                httpx.post(f"{url}/v1/identify", json=body, timeout=120)

        sender = threading.Thread(target=post, daemon=True)
        sender.start()
        time.sleep(3.0)  # the body is read, the identification is computing
        assert process.poll() is None
        assert sender.is_alive()  # no answer yet: it computes
        started = time.monotonic()
        process.send_signal(signal.SIGTERM)
        code = process.wait(timeout=15)
        stopped = time.monotonic() - started
        print(f"\nSIGTERM while computing: exit {code} after {stopped:.1f} s")
        assert stopped < 8.0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
