"""``WS /v1/stream`` over a real socket: a boxing motion replayed at 200 Hz, malformed messages."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import websockets
from conftest import serving

from service.client import percentile_ms, stream_motion
from service.responses import render_json
from sotseq.robots.model import load_robot
from sotseq.sequences.sequence_model import load_model, resolve_model
from sotseq.sequences.streaming import StreamSegmenter
from sotseq.simulation.scenarios import generate


def _ws(service) -> str:
    return service[0].replace("http://", "ws://")


@pytest.mark.slow
def test_streamed_boxing_matches_offline_segmentation(service, record_property):
    """30 s at 200 Hz, paced in real time; the online labels agree with the offline ones."""
    motion = generate("boxing", seed=11, noise=1e-3, duration=30.0).motion
    report = stream_motion(_ws(service), motion)
    assert not report.errors
    assert report.closed["frames"] == motion.n_frames
    online = report.frame_labels(motion.n_frames, motion.dt)
    model = load_model(resolve_model("boxing-talos"))
    offline = model.segment(motion).frame_labels()
    agreement = float(np.mean([a == b for a, b in zip(online, offline, strict=True)]))
    timing = report.closed["processing_ms"]
    print(
        f"\nstream: {motion.n_frames} frames, agreement {agreement:.3f}, server processing "
        f"p50 {timing['p50']:.2f} ms p99 {timing['p99']:.2f} ms max {timing['max']:.1f} ms, "
        f"event lag p50 {percentile_ms(report.lags, 50):.1f} ms "
        f"p99 {percentile_ms(report.lags, 99):.1f} ms"
    )
    record_property("stream_processing_p99_ms", timing["p99"])
    assert agreement >= 0.95
    kinds = {e["type"] for e in report.events}
    assert kinds == {"segment_started", "label", "segment_ended"}
    ended = [e for e in report.events if e["type"] == "segment_ended"]
    assert all(e["stack"]["schema"] == "sotseq/stack/v1" for e in ended)
    assert len(ended) >= 20


def _segmented_in_line(motion):
    """The events of the shipped boxing model's segmenter fed ``motion`` frame by frame,
    identifying in line."""
    model = load_model(resolve_model("boxing-talos"))
    segmenter = StreamSegmenter(load_robot("talos"), model, motion.dt, contacts=motion.contacts)
    events = []
    for k, q in enumerate(motion.q):
        events += segmenter.push(k * motion.dt, q)
    return events + segmenter.close()


def test_segmenter_equals_the_offline_causal_decisions():
    """Pushing frames one by one decides exactly what online_decisions decides on the file."""
    from sotseq.sequences.segmentation import online_decisions

    motion = generate("boxing", seed=4, noise=1e-3, duration=6.0).motion
    model = load_model(resolve_model("boxing-talos"))
    events = _segmented_in_line(motion)
    labels = [(e.t_start, e.label) for e in events if e.type == "label"]
    expected = [(d.t_start, d.label) for d in online_decisions(model, motion)]
    assert len(labels) == len(expected) >= 4
    for (t, label), (t_expected, label_expected) in zip(labels, expected, strict=True):
        assert t == pytest.approx(t_expected, abs=1e-9)
        assert label == label_expected


async def _exchange(url: str, messages: list, query: str = "") -> list[dict]:
    async with websockets.connect(f"{url}/v1/stream{query}") as ws:
        answers = [json.loads(await ws.recv())]
        for message in messages:
            await ws.send(message)
        async for text in ws:
            answers.append(json.loads(text))
            if answers[-1]["type"] == "closed":
                break
        return answers


def test_malformed_messages_get_error_events_and_the_stream_goes_on(service, talos):
    posture = talos.reference_posture.tolist()
    bad_nan = list(posture)
    bad_nan[10] = float("nan")
    messages = [
        "not json",
        "[1, 2]",
        json.dumps({"t": 0.0}),
        json.dumps({"t": 0.0, "q": [0.0, 1.0]}),
        json.dumps({"t": 0.0, "q": bad_nan}),
        json.dumps({"t": "soon", "q": posture}),
        b"\x00\x01",
        json.dumps({"t": 0.0, "q": posture}),
        json.dumps({"t": 0.5, "q": posture}),  # off the 5 ms period
        json.dumps({"t": 0.005, "q": posture}),
        json.dumps({"type": "end"}),
    ]
    answers = asyncio.run(_exchange(_ws(service), messages))
    assert answers[0]["type"] == "ready"
    errors = [a["detail"] for a in answers if a["type"] == "error"]
    expected = ["is no JSON value", "JSON object", '"t"', "39 values", "NaN", "t must be a number"]
    expected += ["binary", "period"]
    assert len(errors) == len(expected)
    for detail, fragment in zip(errors, expected, strict=True):
        assert fragment in detail, (detail, fragment)
    assert answers[-1]["type"] == "closed" and answers[-1]["frames"] == 2


@pytest.mark.parametrize(
    ("query", "fragment"),
    [
        ("?model=nothing", "unknown model"),
        ("?robot=asimo", "unknown robot"),
        ("?dt=0", "dt must be"),
        ("?contacts=tail", "unknown task 'tail'"),
    ],
)
def test_a_refused_stream_says_why(service, query, fragment):
    answers = asyncio.run(_refused(_ws(service), query))
    assert answers[0]["type"] == "error" and fragment in answers[0]["detail"]


async def _refused(url: str, query: str) -> list[dict]:
    answers = []
    async with websockets.connect(f"{url}/v1/stream{query}") as ws:
        try:
            async for text in ws:
                answers.append(json.loads(text))
        except websockets.ConnectionClosedError as closed:
            assert closed.rcvd is not None and closed.rcvd.code == 1008  # policy violation
    return answers


def test_streamed_events_are_the_synchronous_segmenters_in_order(service):
    """Identified off the frame path, the events are still those the segmenter decides when
    it identifies in line, in the same order, with the same labels and stacks."""
    motion = generate("boxing", seed=4, noise=1e-3, duration=6.0).motion
    report = stream_motion(_ws(service), motion, realtime=False)
    assert not report.errors
    expected = _segmented_in_line(motion)
    streamed = [{k: v for k, v in e.items() if k != "received"} for e in report.events]
    assert [e["type"] for e in streamed].count("label") >= 4
    assert streamed == [json.loads(render_json(e.to_json())) for e in expected]
    closed = report.closed
    assert closed["frames"] == motion.n_frames
    assert closed["frame_ms"]["count"] == closed["processing_ms"]["count"] == motion.n_frames
    assert closed["event_latency_ms"]["count"] == len(expected)
    assert closed["identification_ms"]["count"] == sum(e.stack is not None for e in expected)
    assert closed["identifications_waiting_max"] >= 1


async def _until_closed(url: str, motion) -> tuple[list[dict], int | None]:
    """Send ``motion``'s frames at once; the answers until the server closes, and its code."""
    answers: list[dict] = []
    async with websockets.connect(f"{url}/v1/stream?contacts=left_foot,right_foot") as ws:
        assert json.loads(await ws.recv())["type"] == "ready"
        try:
            for k, q in enumerate(motion.q):
                await ws.send(json.dumps({"t": k * motion.dt, "q": q.tolist()}))
            await ws.send(json.dumps({"type": "end"}))
            async for text in ws:
                answers.append(json.loads(text))
        except websockets.ConnectionClosed:
            pass
        return answers, ws.close_code


def test_a_stream_whose_identifications_cannot_keep_up_is_closed_with_a_reason():
    """The stream pool busy (a job holds its one thread): the stream's identifications wait,
    and the one beyond ``stream_max_identifications`` closes the stream, 1013."""
    gate = threading.Event()

    def stalled_pool(app):
        app.state.stream_pool.shutdown()
        app.state.stream_pool = ThreadPoolExecutor(1)
        app.state.stream_pool.submit(gate.wait)

    motion = generate("boxing", seed=4, noise=1e-3, duration=6.0).motion
    try:
        with serving(extra_routes=stalled_pool, stream_max_identifications=2) as url:
            ws_url = url.replace("http://", "ws://")
            answers, code = asyncio.run(asyncio.wait_for(_until_closed(ws_url, motion), 60))
    finally:
        gate.set()
    assert code == 1013
    assert answers[-1]["type"] == "error"
    assert (
        "falls behind" in answers[-1]["detail"]
        and "stream_max_identifications" in (answers[-1]["detail"])
    )
    assert not any(a["type"] in ("label", "segment_ended") for a in answers)  # none identified


def test_a_killed_pool_process_is_replaced_for_the_next_streams():
    """kill -9 of the stream pool's process: the stream that met it ends (1011, with a stream
    id), and the worker's next stream is identified on a new pool."""
    apps = []
    motion = generate("boxing", seed=4, noise=1e-3, duration=3.0).motion
    with serving(extra_routes=apps.append) as url:
        pool = apps[0].state.stream_pool
        pool.submit(int).result(timeout=60)  # started
        for pid in list(pool._processes):
            os.kill(pid, signal.SIGKILL)
        ws_url = url.replace("http://", "ws://")
        answers, code = asyncio.run(asyncio.wait_for(_until_closed(ws_url, motion), 60))
        assert code == 1011 and "internal error" in answers[-1]["detail"], answers[-1:]
        assert apps[0].state.stream_pool is not pool
        report = stream_motion(ws_url, motion, realtime=False)
        assert not report.errors
        assert any(e["type"] == "segment_ended" for e in report.events)
