"""Hostile messages on ``WS /v1/stream`` over a real socket: the stream must stay up.

Every malformed message gets an ``error`` event and the stream goes on (never a dropped
connection); a stream that cannot start says why and closes 1008; the limits (streams at
once, idle time, backlog under a burst) close with a reason; then Hypothesis fuzzes
messages, raw text and bytes, on one live stream.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

import pytest
import websockets
from conftest import serving, stream_opening
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_hostile_requests import deep, nested_object

from sotseq.robots.model import load_robot

TALOS = load_robot("talos")
POSTURE = TALOS.reference_posture.tolist()
TIMEOUT = 5.0  # [s] every answer comes within this


def _ws(url: str) -> str:
    return url.replace("http://", "ws://")


def frame(t: float, **changes: Any) -> str:
    return json.dumps({"t": t, "q": POSTURE, **changes}, allow_nan=True)


def with_value(column: int, value: Any) -> list[Any]:
    q: list[Any] = list(POSTURE)
    q[column] = value
    return q


# (kind, message, fragment of the error event's detail)
MESSAGES: list[tuple[str, str | bytes, str]] = [
    ("binary frame", b"\x00\x01\x02", "binary"),
    ("binary JSON", b'{"t": 0, "q": []}', "binary"),
    ("not JSON", "hello", "no JSON value starts with"),
    ("empty text", "", "it is empty"),
    ("truncated JSON", '{"t": 0.0, "q": [', "cannot read"),
    ("deep list 20 000", deep(20_000), "nests"),
    ("deep list 40", deep(40), "nests"),
    ("deep object 200", json.dumps(nested_object(200)), "nests"),
    ("array", "[1, 2]", "JSON object"),
    ("number", "1e400", "beyond the range"),
    ("null", "null", "JSON object"),
    ("NaN in q", json.dumps({"t": 0.0, "q": with_value(10, float("nan"))}), "NaN"),
    ("Infinity in q", json.dumps({"t": 0.0, "q": with_value(10, float("inf"))}), "Infinity"),
    ("1e400 in q", frame(0.0).replace(str(POSTURE[0]), "1e400", 1), "beyond the range"),
    ("40-digit integer t", '{"t": ' + "9" * 40 + ', "q": []}', "digits"),
    ("NaN t", frame(float("nan")), "NaN"),
    ("1e308 t", frame(1e308), "within"),
    ("string t", frame(0.0).replace("0.0", '"soon"', 1), "t must be a number"),
    ("numeric string t", json.dumps({"t": "0.0", "q": POSTURE}), "t must be a number"),
    ("boolean t", json.dumps({"t": True, "q": POSTURE}), "t must be a number"),
    ("null t", json.dumps({"t": None, "q": POSTURE}), "t must be a number"),
    ("no q", json.dumps({"t": 0.0}), '"t"'),
    ("q as text", json.dumps({"t": 0.0, "q": "0 0 0"}), "list of numbers"),
    ("q as object", json.dumps({"t": 0.0, "q": {"a": 1}}), "list of numbers"),
    ("q of strings", json.dumps({"t": 0.0, "q": ["0"] * len(POSTURE)}), "list of numbers"),
    ("q of booleans", json.dumps({"t": 0.0, "q": [True] * len(POSTURE)}), "list of numbers"),
    ("q nested", json.dumps({"t": 0.0, "q": [POSTURE]}), "list of numbers"),
    ("q too short", json.dumps({"t": 0.0, "q": [0.0, 1.0]}), "39 values"),
    ("q 5 000 values", json.dumps({"t": 0.0, "q": [0.0] * 5_000}), "39 values"),
    ("q 1e308 joint", json.dumps({"t": 0.0, "q": with_value(10, 1e308)}), "joint"),
    ("root 1e9 m away", json.dumps({"t": 0.0, "q": with_value(0, 1e9)}), "position"),
    ("message of 1 MiB", json.dumps({"t": 0.0, "q": [0.0] * 300_000}), "limit"),
    ("unknown type", json.dumps({"type": "start"}), "unknown message type"),
    ("type of 10 kB", json.dumps({"type": "x" * 10_000}), "unknown message type"),
    ("type as object", json.dumps({"type": {"end": True}}), "unknown message type"),
    ("lone surrogate type", '{"type": "\\ud800"}', "unknown message type"),
]


async def _hostile_exchange(url: str) -> tuple[list[dict[str, Any]], int]:
    async with websockets.connect(f"{url}/v1/stream", max_size=None) as ws:
        ready = json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT))
        assert ready["type"] == "ready", ready
        answers = []
        for kind, message, _ in MESSAGES:
            await ws.send(message)
            answer = json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT))
            answers.append({"kind": kind, **answer})
        await ws.send(frame(0.0))  # the stream goes on: valid frames are taken
        await ws.send(frame(0.005))
        await ws.send(json.dumps({"type": "end"}))
        async for text in ws:
            answer = json.loads(text)
            if answer["type"] == "closed":
                return answers, answer["frames"]
        raise AssertionError("no closed event")


def test_the_catalogue_is_large_and_distinct():
    kinds = [kind for kind, _, _ in MESSAGES]
    assert len(kinds) == len(set(kinds)) >= 30


def test_malformed_messages_are_error_events_on_a_live_stream(service):
    answers, frames = asyncio.run(_hostile_exchange(_ws(service[0])))
    for answer, (kind, _, fragment) in zip(answers, MESSAGES, strict=True):
        assert answer["type"] == "error", answer
        detail = answer["detail"]
        assert "\n" not in detail and len(detail) <= 600, (kind, detail)
        assert fragment in detail, (kind, detail, fragment)
    assert frames == 2


@pytest.mark.parametrize(
    ("query", "fragment"),
    [
        ("?robot=romeo", "trained for robot 'talos'"),
        ("?robot=human&model=boxing-talos", "trained for robot 'talos'"),
        ("?robot=" + "r" * 60, "unknown robot"),
        ("?robot=%00", "unknown robot"),
        ("?dt=nan", "dt must be"),
        ("?dt=inf", "dt must be"),
        ("?dt=1e400", "dt must be"),
        ("?dt=-0.005", "dt must be"),
        ("?dt=fast", "dt"),
        ("?model=..%2F..%2Fetc", "model"),
        ("?model=" + "m" * 100, "model"),
        ("?contacts=" + ",".join(["tail"] * 500), "unknown task 'tail'"),
        ("?contacts=%ED%A0%80", "unknown task"),
    ],
)
def test_a_stream_that_cannot_start_says_why(service, query, fragment):
    answers, code = asyncio.run(stream_opening(_ws(service[0]), query))
    assert answers and answers[0]["type"] == "error", answers
    assert fragment in answers[0]["detail"], answers[0]
    assert "\n" not in answers[0]["detail"]
    assert code == 1008


@pytest.fixture(scope="module")
def limited():
    """A service with 2 streams at once, 1 s idle time, a backlog of 20, 4 kB messages."""
    with serving(
        max_streams=2,
        stream_idle_timeout=1.0,
        stream_max_backlog=20,
        stream_max_message_bytes=4096,
    ) as url:
        yield _ws(url)


async def _too_many(url: str) -> tuple[dict[str, Any], int | None]:
    async with (
        websockets.connect(f"{url}/v1/stream") as first,
        websockets.connect(f"{url}/v1/stream") as second,
    ):
        for ws in (first, second):
            assert json.loads(await ws.recv())["type"] == "ready"
        async with websockets.connect(f"{url}/v1/stream") as third:
            answer = json.loads(await asyncio.wait_for(third.recv(), TIMEOUT))
            with pytest.raises(websockets.ConnectionClosed):
                await asyncio.wait_for(third.recv(), TIMEOUT)
            return answer, third.close_code


async def _released(url: str) -> None:
    """Open streams until one is accepted: closed streams give their slots back."""
    while True:
        async with websockets.connect(f"{url}/v1/stream") as ws:
            if json.loads(await ws.recv())["type"] == "ready":
                return
        await asyncio.sleep(0.05)


def test_streams_beyond_the_limit_are_refused(limited):
    answer, code = asyncio.run(_too_many(limited))
    assert answer["type"] == "error" and "too many streams" in answer["detail"]
    assert code == 1013
    # the server frees a slot after the close handshake the client waited for
    asyncio.run(asyncio.wait_for(_released(limited), TIMEOUT))


def test_an_idle_stream_is_closed_with_a_reason(limited):
    answers, code = asyncio.run(asyncio.wait_for(stream_opening(limited, ""), TIMEOUT))
    assert [a["type"] for a in answers] == ["ready", "error"]
    assert "stream_idle_timeout" in answers[1]["detail"] and code == 1008


async def _burst(url: str, frames: int) -> tuple[list[dict[str, Any]], int | None]:
    async with websockets.connect(f"{url}/v1/stream") as ws:
        assert json.loads(await ws.recv())["type"] == "ready"
        answers = []

        async def send() -> None:
            try:
                for k in range(frames):
                    await ws.send(frame(k * 0.005))
            except websockets.ConnectionClosed:
                pass

        async def receive() -> None:
            try:
                async for text in ws:
                    answers.append(json.loads(text))
            except websockets.ConnectionClosed:
                pass

        await asyncio.wait_for(asyncio.gather(send(), receive()), 20)
        return answers, ws.close_code


def test_a_burst_gets_a_too_fast_error_not_a_keepalive_timeout(limited):
    answers, code = asyncio.run(_burst(limited, 20_000))
    errors = [a for a in answers if a["type"] == "error"]
    assert errors and "too fast" in errors[-1]["detail"], answers[-3:]
    assert code == 1013


def test_a_long_message_is_an_error_event_within_the_limit(limited):
    async def exchange() -> dict[str, Any]:
        async with websockets.connect(f"{limited}/v1/stream") as ws:
            await ws.recv()
            await ws.send(json.dumps({"t": 0.0, "q": [0.0] * 2_000}))  # 10 kB > 4 kB
            return json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT))

    answer = asyncio.run(exchange())
    assert answer["type"] == "error" and "the limit is 4096 bytes" in answer["detail"]


# -- fuzzing -----------------------------------------------------------------------------------

JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20),
    lambda children: (
        st.lists(children, max_size=5)
        | st.dictionaries(st.sampled_from(["t", "q", "type", "x"]) | st.text(max_size=5), children)
    ),
    max_leaves=30,
)
FRAMES = st.fixed_dictionaries(
    {
        "t": st.floats(allow_nan=True, allow_infinity=True) | st.integers() | st.text(max_size=5),
        "q": st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=60)
        | st.just(POSTURE),
    }
)
MESSAGE_TEXT = st.one_of(
    st.text(max_size=200),
    JSON_VALUES.map(lambda v: json.dumps(v, allow_nan=True)),
    FRAMES.map(lambda v: json.dumps(v, allow_nan=True)),
)
MESSAGE = st.one_of(MESSAGE_TEXT, st.binary(max_size=200))
SENTINEL = "[]"  # always answered with an error event: marks where one message's answers end


def _is_end(message: str | bytes) -> bool:
    try:
        value = json.loads(message)
    except (ValueError, UnicodeDecodeError, RecursionError):
        return False
    return isinstance(value, dict) and value.get("type") == "end"


def test_fuzzed_messages_never_drop_the_stream(service, record_property):
    """Any text or bytes sent on a live stream: answered (events or an error), never a close."""
    loop = asyncio.new_event_loop()
    ws = loop.run_until_complete(websockets.connect(f"{_ws(service[0])}/v1/stream"))
    loop.run_until_complete(ws.recv())
    sent = 0

    async def exchange(message: str | bytes) -> None:
        await ws.send(message)
        await ws.send(SENTINEL)
        while True:
            answer = json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT))
            if answer["type"] == "error" and "JSON object" in answer["detail"]:
                return  # the sentinel's: every answer to the message came before it
            assert answer["type"] in ("error", "segment_started", "label", "segment_ended")

    @settings(
        max_examples=700,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(message=MESSAGE)
    def send(message: str | bytes) -> None:
        nonlocal sent
        if _is_end(message):
            return
        loop.run_until_complete(exchange(message))
        sent += 1

    try:
        send()
        assert ws.close_code is None  # still open
    finally:
        loop.run_until_complete(ws.close())
        loop.close()
    print(f"\nstream fuzzing: {sent} messages on one stream, no close")
    record_property("stream_fuzz_cases", sent)
    assert sent >= 650
