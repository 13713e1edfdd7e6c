"""The streaming JSON reader against :func:`json.loads`, chunk by chunk, and its memory bound."""

from __future__ import annotations

import json
import tracemalloc
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sotseq.errors import SotseqError
from sotseq.io.json_stream import (
    MAX_JSON_DEPTH,
    JsonStreamReader,
    load_json_stream,
)

FIXED_BYTES = 2**20  # the parser's events of one piece of text, whatever the text's size


class RefusedError(SotseqError):
    pass


def plain(document: Any) -> Any:
    """``document`` with its numpy arrays as lists (to compare with :func:`json.loads`)."""
    if isinstance(document, np.ndarray):
        return document.tolist()
    if isinstance(document, dict):
        return {key: plain(value) for key, value in document.items()}
    if isinstance(document, list):
        return [plain(value) for value in document]
    return document


def chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({min(max(cut, 0), len(data)) for cut in cuts})
    return [data[a:b] for a, b in zip([0, *points], [*points, len(data)], strict=True)]


finite = st.floats(allow_nan=False, allow_infinity=False)
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**18) + 1, 10**18 - 1),
    finite,
    st.text(max_size=8),
)
documents = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=4)
    ),
    max_leaves=30,
)


@settings(max_examples=300, deadline=None)
@given(documents, st.lists(st.integers(0, 400), max_size=6))
def test_any_document_reads_as_json_loads_reads_it_whatever_the_chunks(document, cuts):
    data = json.dumps(document, ensure_ascii=False).encode()
    read = load_json_stream(chunks(data, cuts), "the document", RefusedError, arrays=frozenset())
    assert read == json.loads(data)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(0, 6),
    st.integers(1, 5),
    st.lists(finite | st.integers(-(10**15), 10**15), min_size=36, max_size=36),
    st.lists(st.integers(0, 2000), max_size=5),
)
def test_numeric_arrays_hold_the_numbers_json_loads_reads(rows, width, values, cuts):
    q = [values[r * width % 30 : r * width % 30 + width] for r in range(rows)]
    stamps = values[:rows]
    data = json.dumps({"robot": "talos", "q": q, "timestamps": stamps, "other": q}).encode()
    read = load_json_stream(chunks(data, cuts), "the motion", RefusedError)
    assert isinstance(read["q"], np.ndarray) and read["q"].dtype == np.float64
    assert read["q"].shape == ((rows, width) if rows else (0,))
    # bit for bit the doubles Python's own parser gives
    assert np.array_equal(read["q"].ravel(), np.array(q, dtype=float).ravel())
    assert np.array_equal(read["timestamps"], np.array(stamps, dtype=float))
    assert read["other"] == json.loads(data)["other"]  # under another key: plain lists


def test_a_key_of_numeric_arrays_keeps_other_values_for_the_schema_to_refuse():
    read = load_json_stream(b'{"q": "0 0 0", "timestamps": {"a": 1}}', "m", RefusedError)
    assert read == {"q": "0 0 0", "timestamps": {"a": 1}}
    nested = load_json_stream(b'{"demos": [{"q": [[1, 2]]}]}', "m", RefusedError)
    assert nested["demos"][0]["q"].tolist() == [[1.0, 2.0]]


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (b'{"q": [[1, 2], [3]]}', "row 1 of 'q' has 1 values; row 0 has 2"),
        (b'{"q": [1, [2]]}', "mixes numbers and rows"),
        (b'{"q": [[1], 2]}', "mixes numbers and rows"),
        (b'{"q": [[[1]]]}', "array of numbers or of rows"),
        (b'{"q": [["0"]]}', "not hold a string"),
        (b'{"q": [true]}', "not hold a boolean"),
        (b'{"q": [null]}', "not hold a null"),
        (b'{"timestamps": [{}]}', "not hold a map"),
        (b'{"q": [1e400]}', "beyond the range of a double"),
        (b'{"q": [NaN]}', "NaN, Infinity"),
        (b'{"n": 1000000000000000000}', "more than 18 digits"),
        (b'{"n": ' + b"9" * 30 + b"}", "more than 18 digits"),
        (b"[" * (MAX_JSON_DEPTH + 1) + b"]" * (MAX_JSON_DEPTH + 1), "nests deeper than 32"),
        (b"[" * 1_000_000, "nests deeper than 32"),
        (b"[" + b"{}," * 200_000 + b"{}]", "more than 100000 values"),
        (b"", "it is empty"),
        (b" \n ", "ends before its document"),
        (b'{"a": 1', "ends before its document"),
        (b'{"a": 1} {}', "text follows its document"),
        (b'{"a": "\xff"}', "not UTF-8 text"),
        (b'{"a": tru}', "no JSON value"),
        (b'{"a": 1,}', "invalid object key"),
        (b"[1,]", "unallowed token"),
    ],
)
def test_what_is_no_plain_json_is_refused_with_its_reason(text: bytes, reason: str) -> None:
    with pytest.raises(RefusedError, match=reason) as refused:
        load_json_stream(text, "the body", RefusedError)
    assert "\n" not in str(refused.value) and str(refused.value).startswith("cannot read the body")


def test_depth_and_values_are_within_bounds_up_to_them():
    deepest = b"[" * MAX_JSON_DEPTH + b"]" * MAX_JSON_DEPTH
    assert load_json_stream(deepest, "d", RefusedError) is not None
    values = b"[" + b",".join([b"1"] * 99_998) + b"]"  # with the array itself: 99 999
    assert len(load_json_stream(values, "d", RefusedError)) == 99_998
    unlimited = JsonStreamReader("d", RefusedError, max_values=None)
    unlimited.feed(b"[" + b"{}," * 200_000 + b"{}]")
    assert len(unlimited.close()) == 200_001


def test_a_byte_order_mark_is_dropped_even_alone_in_its_chunk():
    assert load_json_stream([b"\xef\xbb\xbf", b'{"a": 1}'], "d", RefusedError) == {"a": 1}
    assert load_json_stream(b'\xef\xbb\xbf{"a": 1}', "d", RefusedError) == {"a": 1}


def traced_peak(read: Any) -> tuple[Any, int]:
    """What ``read()`` returns, and the peak bytes it allocated (tracemalloc)."""
    tracemalloc.start()
    try:
        result = read()
        return result, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def motion_text(value: str, frames: int) -> bytes:
    row = "[" + ",".join([value] * 39) + "]"
    return ('{"robot": "talos", "dt": 0.005, "q": [' + ",".join([row] * frames) + "]}").encode()


def test_the_worst_motion_costs_at_most_4x_its_text_plus_fixed_buffers():
    """Issue 15's bar: one-digit numbers are 2 bytes of text for 8 of array."""
    data = motion_text("0", 20_000)
    pieces = chunks(data, list(range(0, len(data), 65536)))  # as uvicorn hands a body over
    document, peak = traced_peak(lambda: load_json_stream(pieces, "m", RefusedError))
    assert document["q"].shape == (20_000, 39)
    # the array, its growth slack (1/16), the parser's events of one piece of text
    assert peak <= 4.3 * len(data) + FIXED_BYTES


def test_a_library_written_motion_costs_less_than_its_text_where_json_loads_costs_more():
    data = motion_text("0.12345678901234567", 5_000)  # as repr writes a double
    document, peak = traced_peak(lambda: load_json_stream(data, "m", RefusedError))
    assert document["q"].shape == (5_000, 39)
    assert peak <= 0.5 * len(data) + FIXED_BYTES
    _, python_peak = traced_peak(lambda: json.loads(data))
    assert python_peak > 1.5 * len(data)  # 24-byte floats and 8-byte list slots
