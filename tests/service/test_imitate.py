"""Imitation in the service over real HTTP and a real WebSocket (uvicorn on 127.0.0.1).

``POST /v1/imitate`` is compared with the library's own imitation; every bad input comes back
as a 4xx whose detail names the problem. ``WS /v1/stream?imitate=g1`` must cover the decided
segments' frames contiguously, in order, with the imitator's configurations.
"""

from __future__ import annotations

import asyncio
import itertools
import json
from typing import Any, get_args

import httpx
import numpy as np
import pytest
from conftest import serving, stream_opening

from service.client import stream_motion
from service.responses import finite
from service.routers.stream import on_stream_clock
from service.schemas import ImitateRequest, MappingIn
from sotseq.identification import stack_to_json
from sotseq.imitation import MODES, imitate, recognise
from sotseq.imitation.bodies import FRAMES, SCALES
from sotseq.io.motion_files import motion_from_json, motion_to_json
from sotseq.robots.model import load_robot
from sotseq.sequences.sequence_model import load_model, resolve_model
from sotseq.sequences.streaming import StreamSegmenter
from sotseq.simulation.scenarios import generate

G1 = load_robot("g1")


@pytest.fixture(scope="module")
def client(service):
    url, _ = service
    with httpx.Client(base_url=url, timeout=120) as http:
        yield http


def _body(motion) -> dict[str, Any]:
    document = motion_to_json(motion)
    document.pop("schema")
    document.pop("truth", None)
    return document


@pytest.fixture(scope="module")
def imitated(client, reach_motion) -> httpx.Response:
    """The Talos reach-task (seed 0, 3 s) imitated on G1, recognised by the service."""
    return client.post("/v1/imitate", json={"motion": _body(reach_motion), "on": "g1"})


def test_a_talos_reach_is_imitated_on_g1_and_its_tasks_reached(imitated, reach_motion):
    assert imitated.status_code == 200, imitated.text
    answer = imitated.json()
    motion = motion_from_json(answer["motion"])  # a motion document the library reads
    assert motion.robot == "g1" and motion.dt == reach_motion.dt
    assert motion.q.shape == (reach_motion.n_frames, G1.nq)
    assert answer["stack"]["schema"] == "sotseq/stack/v1"
    report = answer["report"]
    assert report["schema"] == "sotseq/imitation-report/v1"
    assert (report["teacher"], report["imitator"]) == ("talos", "g1")
    tasks = [task for segment in report["segments"] for task in segment["tasks"]]
    assert {t["name"] for t in tasks} == {"right_hand", "left_hand"}  # the reach-task's
    assert all(t["reached"] for t in tasks), tasks
    assert report["summary"]["reached"] == report["summary"]["tasks"] == 2


def test_the_service_imitates_as_the_library(imitated, reach_motion):
    expected = imitate(finite(stack_to_json(recognise(reach_motion))), reach_motion, "g1")
    np.testing.assert_allclose(imitated.json()["motion"]["q"], expected.motion.q, atol=1e-12)


def test_a_stack_sent_back_imitates_the_same_without_recognising(client, imitated, reach_motion):
    first = imitated.json()
    body = {"motion": _body(reach_motion), "on": "g1", "stack": first["stack"]}
    response = client.post("/v1/imitate", json=body)
    assert response.status_code == 200, response.text
    again = response.json()
    assert again["stack"] is None  # the client has it
    np.testing.assert_allclose(again["motion"]["q"], first["motion"]["q"], atol=1e-12)
    assert again["report"] == first["report"]


def test_mode_and_mapping_reach_the_library(client, reach_motion):
    body = {
        "motion": _body(reach_motion),
        "on": "g1",
        "mode": "segments",
        "mapping": {"frame": "root", "scale": "stature"},
    }
    response = client.post("/v1/imitate", json=body)
    assert response.status_code == 200, response.text
    answer = response.json()
    assert answer["stack"]["schema"] == "sotseq/segments/v1"
    assert len(answer["report"]["segments"]) >= len(answer["stack"]["segments"])
    assert answer["report"]["mapping"] == {"frame": "root", "scale": "stature"}


def test_the_request_schema_offers_what_the_library_takes():
    """The schema's choices are written out (for OpenAPI); they must stay the library's."""
    fields = MappingIn.model_fields
    assert get_args(fields["frame"].annotation) == FRAMES
    assert get_args(fields["scale"].annotation) == SCALES
    mode = ImitateRequest.model_fields["mode"].annotation
    assert get_args(get_args(mode)[0]) == MODES


# -- bad inputs ------------------------------------------------------------------------------

TALOS = load_robot("talos")
HUMAN = load_robot("human")


def _still(robot, frames: int = 50) -> dict[str, Any]:
    """A short motion of ``robot`` standing still (bad inputs are refused before it matters)."""
    q = [robot.reference_posture.tolist()] * frames
    return {"robot": robot.name, "dt": 0.005, "q": q, "contacts": ["left_foot", "right_foot"]}


def _stack(robot: str = "talos", task: str = "right_hand", **changes: Any) -> dict[str, Any]:
    """A hand-made stack document: both feet in contact, one exponential task."""
    document = {
        "schema": "sotseq/stack/v1",
        "robot": robot,
        "t_start": 0.0,
        "t_end": 0.245,
        "constraints": [
            {"name": "left_foot", "reason": "contact"},
            {"name": "right_foot", "reason": "contact"},
        ],
        "tasks": [{"name": task, "model": "exponential", "target": [0.4, -0.4, 0.9], "gain": 4.0}],
    }
    return document | changes


def _request(**changes: Any) -> dict[str, Any]:
    return {"motion": _still(TALOS), "on": "g1"} | changes


JSON = "application/json"
BAD_REQUESTS = [
    ("unknown imitator", _request(on="asimo"), 400, "unknown robot 'asimo'"),
    ("imitator as a path", _request(on="/etc/passwd"), 400, "unknown robot '/etc/passwd'"),
    ("no imitator", {"motion": _still(TALOS)}, 422, "on: Field required"),
    (
        "unknown teacher robot",
        _request(motion=_still(TALOS) | {"robot": "asimo"}),
        400,
        "unknown robot 'asimo'",
    ),
    (
        "a stack of another robot",
        _request(stack=_stack(robot="g1")),
        422,
        "recognised on 'g1' but the teacher's motion is of 'talos'",
    ),
    (
        "an imitator without a candidate the stack needs",
        _request(motion=_still(HUMAN), stack=_stack(robot="human", task="head")),
        422,
        "the imitator 'g1' has no candidate 'head'",
    ),
    (
        "a task the teacher has not",
        _request(stack=_stack(task="tail")),
        422,
        "'tail' is not a candidate of the teacher",
    ),
    ("a stack without its window", _request(stack=_stack(t_start=None)), 422, "t_start"),
    (
        "a motion document as the stack",
        _request(stack={"schema": "sotseq/motion/v1", "robot": "talos"}),
        422,
        "unknown document schema",
    ),
    ("a stack that is a list", _request(stack=[1, 2]), 422, "stack: Input should be"),
    ("mode and stack", _request(mode="stack", stack=_stack()), 422, "not both"),
    ("unknown mode", _request(mode="everything"), 422, "mode: Input should be"),
    ("unknown mapping frame", _request(mapping={"frame": "elbow"}), 422, "mapping.frame"),
    ("unknown mapping scale", _request(mapping={"scale": 2.0}), 422, "mapping.scale"),
    ("unknown mapping field", _request(mapping={"rotate": True}), 422, "mapping.rotate"),
]


def _assertstream_opening(response: httpx.Response, status: int, fragment: str) -> None:
    assert response.status_code == status, response.text[:300]
    assert response.headers["content-type"].startswith("application/json")
    answer = response.json()
    line = answer["message"] if isinstance(answer["detail"], list) else answer["detail"]
    assert isinstance(line, str) and "\n" not in line
    assert fragment in line, (fragment, line)


@pytest.mark.parametrize(
    ("body", "status", "fragment"),
    [case[1:] for case in BAD_REQUESTS],
    ids=[case[0] for case in BAD_REQUESTS],
)
def test_a_bad_request_is_refused_with_a_detail(client, body, status, fragment):
    _assertstream_opening(client.post("/v1/imitate", json=body), status, fragment)


@pytest.mark.parametrize(
    ("content", "content_type", "status", "fragment"),
    [
        (b"\x00\xff garbage \x9c", JSON, 400, "request body"),
        (b'{"motion": {"q": [[NaN]]}, "on": "g1"}', JSON, 400, "request body"),
        (json.dumps(_request()).encode(), "text/plain", 415, "request bodies are JSON"),
        (b"", JSON, 422, "body: Field required"),
    ],
    ids=["raw bytes", "NaN", "text/plain", "empty"],
)
def test_a_body_no_route_can_read_isstream_opening(client, content, content_type, status, fragment):
    response = client.post("/v1/imitate", content=content, headers={"Content-Type": content_type})
    _assertstream_opening(response, status, fragment)


@pytest.mark.parametrize("length", [10, 2])
def test_a_target_of_the_wrong_length_isstream_opening(client, length):
    stack = _stack()
    stack["tasks"][0]["target"] = [0.4] * length
    response = client.post("/v1/imitate", json=_request(stack=stack))
    assert 400 <= response.status_code < 500, response.text[:300]


# -- the stream ------------------------------------------------------------------------------


def _ws(service) -> str:
    return service[0].replace("http://", "ws://")


def test_a_stream_imitates_each_decided_segment_in_order(service):
    """Boxing, 3 s, sent at once: the imitation messages cover the ended segments' frames
    from the first, contiguously and in order, with G1's configurations."""
    motion = generate("boxing", seed=0, duration=3.0).motion
    report = stream_motion(_ws(service), motion, realtime=False, imitate="g1")
    assert not report.errors, report.errors
    assert report.ready["imitate"]["robot"] == "g1" and report.ready["imitate"]["nq"] == G1.nq
    ended = [e for e in report.events if e["type"] == "segment_ended"]
    assert len(ended) >= 3
    messages = report.imitations
    assert messages and messages[0]["start"] == 0
    for before, after in itertools.pairwise(messages):
        assert after["start"] == before["start"] + len(before["q"])  # contiguous, in order
    for message in messages:
        assert message["robot"] == "g1"
        assert message["t_start"] == pytest.approx(message["start"] * motion.dt)
        assert message["decision_delay_frames"] >= 0 and message["latency_ms"] > 0
    stops = [round(e["t_end"] / motion.dt) + 1 for e in ended]
    for message in messages:  # the delay of the segment whose frames it carries
        event = next(e for e, stop in zip(ended, stops, strict=True) if message["start"] < stop)
        delay = round((event["t"] - event["t_end"]) / motion.dt)
        assert message["decision_delay_frames"] == delay
    q = report.imitated()
    assert q.shape == (stops[-1], G1.nq)
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(q[0], G1.stance)  # the imitator starts from its stance
    closed = report.closed
    for summary in ("decision_delay_ms", "imitation_latency_ms", "imitation_ms"):
        assert closed[summary]["count"] == len(ended), (summary, closed[summary])
    assert closed["imitation_latency_ms"]["p50"] > 0
    assert closed["imitations_waiting_max"] >= 1
    print(
        f"\nimitation latency p50 {closed['imitation_latency_ms']['p50']:.0f} ms, max "
        f"{closed['imitation_latency_ms']['max']:.0f} ms; imitation p50 "
        f"{closed['imitation_ms']['p50']:.0f} ms; decision delay p50 "
        f"{closed['decision_delay_ms']['p50']:.0f} ms"
    )


def test_a_thread_pool_imitates_as_the_process_pool(service):
    """``SOTSEQ_STREAM_POOL=thread``: each stream keeps its own imitator; the same frames."""
    motion = generate("boxing", seed=0, duration=1.5).motion
    by_process = stream_motion(_ws(service), motion, realtime=False, imitate="g1")
    with serving(stream_pool="thread") as url:
        by_thread = stream_motion(url.replace("http://", "ws://"), motion, False, imitate="g1")
    assert not by_thread.errors and len(by_thread.imitations) >= 2
    np.testing.assert_allclose(by_thread.imitated(), by_process.imitated(), atol=1e-9)


def test_a_stream_without_imitate_reports_no_imitation(service):
    motion = generate("boxing", seed=0, duration=1.2).motion
    report = stream_motion(_ws(service), motion, realtime=False)
    assert "imitate" not in report.ready and not report.imitations
    assert "imitation_latency_ms" not in report.closed


@pytest.mark.parametrize(
    ("query", "fragment"),
    [("?imitate=asimo", "imitate: unknown robot 'asimo'"), ("?imitate=" + "r" * 65, "imitate")],
)
def test_an_unknown_imitator_refuses_the_stream(service, query, fragment):
    answers, code = asyncio.run(stream_opening(_ws(service), query))
    assert code == 1008  # policy violation, before any frame
    assert [a["type"] for a in answers] == ["error"] and fragment in answers[0]["detail"]


def test_segment_stacks_move_onto_the_stream_clock():
    """A stream identifies each segment on its own frames, whose clock starts a filter window
    before the segment: moved by (its first frame in the stream) × dt, a stack's window is the
    segment's on the stream's clock, where the imitation reads its onsets."""
    motion = generate("boxing", seed=0, duration=3.0).motion
    model = load_model(resolve_model("boxing-talos"))
    segmenter = StreamSegmenter(load_robot("talos"), model, motion.dt, contacts=motion.contacts)
    pending = [e for k, q in enumerate(motion.q) for e in segmenter.push_pending(k * motion.dt, q)]
    ended = [e for e in pending + segmenter.close_pending() if e.type == "segment_ended"]
    assert len(ended) >= 3
    onsets = 0
    for event in ended[:2]:
        stack = finite(stack_to_json(segmenter.identify(event).stack))
        first = round(event.t_start / motion.dt) - event.start  # its frames' first, in the stream
        moved = on_stream_clock(stack, first * motion.dt)
        assert moved["t_start"] == pytest.approx(event.t_start, abs=1e-9)
        assert moved["t_end"] == pytest.approx(event.t_end, abs=1e-9)
        for task, original in zip(moved["tasks"], stack["tasks"], strict=True):
            if "t0" in original["parameters"]:
                shifted = task["parameters"]["t0"] - original["parameters"]["t0"]
                assert shifted == pytest.approx(first * motion.dt)
                onsets += 1
    assert onsets, "no minimum-jerk task in the first two segments: choose others"
