"""The stream segmenter's deferred identification: the frame path identifies nothing, and the
events completed from it are the synchronous segmenter's, in the same order."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import pytest

import sotseq.sequences.streaming as streaming
from sotseq.robots.model import load_robot
from sotseq.sequences.sequence_model import load_model, resolve_model
from sotseq.sequences.streaming import StreamSegmenter
from sotseq.simulation.scenarios import generate

SEED = 4


@pytest.fixture(scope="module")
def boxing():
    print(f"boxing seed {SEED}")
    return generate("boxing", seed=SEED, noise=1e-3, duration=6.0).motion


def _segmenter(motion) -> StreamSegmenter:
    model = load_model(resolve_model("boxing-talos"))
    return StreamSegmenter(load_robot("talos"), model, motion.dt, contacts=motion.contacts)


def _documents(events) -> list[str]:
    return [json.dumps(event.to_json(), sort_keys=True) for event in events]


def test_deferred_events_equal_the_synchronous_ones_and_push_identifies_nothing(
    boxing, monkeypatch
):
    synchronous = _segmenter(boxing)
    expected = []
    for k, q in enumerate(boxing.q):
        expected += synchronous.push(k * boxing.dt, q)
    expected += synchronous.close()

    identifications = 0
    identify_window = streaming.identify_window

    def counted(*args, **kwargs):
        nonlocal identifications
        identifications += 1
        return identify_window(*args, **kwargs)

    monkeypatch.setattr(streaming, "identify_window", counted)
    deferred = _segmenter(boxing)
    pending = []
    for k, q in enumerate(boxing.q):
        pending += deferred.push_pending(k * boxing.dt, q)
    pending += deferred.close_pending()
    assert identifications == 0  # the frame path decided every event and identified none
    assert [p.index for p in pending] == list(range(len(pending)))

    # identified on two threads, last first: the order of identification does not matter
    with ThreadPoolExecutor(2) as pool:
        jobs = {
            p.index: pool.submit(deferred.identify, p)
            for p in reversed(pending)
            if p.needs_identification
        }
        events = [
            deferred.complete(p, jobs[p.index].result() if p.index in jobs else None)
            for p in pending
        ]
    assert identifications == len(jobs) > 0
    assert [e.type for e in events].count("label") >= 4
    assert _documents(events) == _documents(expected)


def test_events_complete_in_decision_order_only(boxing):
    segmenter = _segmenter(boxing)
    pending = []
    for k, q in enumerate(boxing.q):
        pending += segmenter.push_pending(k * boxing.dt, q)
        if len(pending) >= 2 and any(not p.needs_identification for p in pending):
            break
    with pytest.raises(ValueError, match="out of order"):
        segmenter.complete(pending[1])
    started = next(p for p in pending if not p.needs_identification)
    with pytest.raises(ValueError, match="nothing to identify"):
        segmenter.identify(started)
    segmenter.skip(pending[0])  # an identification that failed: the next one can complete
    assert segmenter.completed == 1


def test_a_label_is_fitted_up_to_its_last_frame_a_segment_short_of_the_next(boxing):
    """A label's window is the start of a segment whose stack goes on: every frame of it is
    fitted. An ended segment's last half filter window blends the next stack in: not fitted."""
    segmenter = _segmenter(boxing)
    pending = []
    for k, q in enumerate(boxing.q):
        pending += segmenter.push_pending(k * boxing.dt, q)
    pending += segmenter.close_pending()
    half = segmenter.half
    checked = set()
    for p in pending:
        if not p.needs_identification or p.type in checked:
            continue
        times = segmenter.identify(p).stack.times
        last = round(times[-1] / boxing.dt)
        ends_motion = p.stop == len(p.frames)
        if p.type == "label" or ends_motion:
            assert last == p.stop - 1, (p.type, last, p.stop)
        else:
            assert last == p.stop - 1 - half, (p.type, last, p.stop, half)
        checked.add(p.type)
    assert checked == {"label", "segment_ended"}
