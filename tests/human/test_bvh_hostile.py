"""Hostile BVH texts: whatever the bytes, parsing ends in a Recording or a BvhError, quickly.

``bvhio`` loops for ever when a file ends before it expects; the layout check must see the
lines it reads. A SIGALRM deadline turns a hang into a test failure instead of a stuck run.
"""

from __future__ import annotations

import pytest
from conftest import deadline
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_bvh import GOOD

from sotseq.human.bvh import BvhError, bvh_lines, parse_bvh

# Characters str.splitlines() breaks at but universal-newline readline() does not, and others.
SEPARATORS = ["\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029", "\r", "\x00"]


def parse_or_refuse(text: str) -> None:
    with deadline(5.0):
        try:
            parse_bvh(text, units="m")
        except BvhError as exc:
            assert "\n" not in str(exc)


@pytest.mark.parametrize("separator", SEPARATORS)
def test_line_separators_in_place_of_newlines_never_hang(separator: str) -> None:
    lines = GOOD.split("\n")
    for i in range(1, len(lines)):  # every newline, one at a time, becomes the separator
        parse_or_refuse("\n".join(lines[:i]) + separator + "\n".join(lines[i:]))


def test_the_issue_report_text_is_refused_not_looped() -> None:
    """Frame lines joined by U+2028 hold fewer lines for readline() than splitlines() sees."""
    head, _, data = GOOD.partition("Frame Time: 0.04\n")
    text = head + "Frame Time: 0.04\n" + data.strip().replace("\n", "\u2028") + "\n"
    with deadline(5.0), pytest.raises(BvhError, match="declares 3 frames but holds 1"):
        parse_bvh(text)


def test_bvh_lines_split_as_readline_does() -> None:
    assert [line for _, line in bvh_lines("a\r\nb\rc\nd\u2028e\x0cf\n\n g ")] == [
        "a",
        "b",
        "c",
        "d\u2028e\x0cf",
        "g",
    ]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    cuts=st.lists(st.tuples(st.integers(0, len(GOOD)), st.integers(0, 40)), max_size=4),
    inserts=st.lists(
        st.tuples(
            st.integers(0, len(GOOD)),
            st.sampled_from([*SEPARATORS, "{", "}", "\n", " ", "JOINT x\n", "End Site\n", "9"]),
        ),
        max_size=6,
    ),
)
def test_mutated_bvh_parses_or_is_refused(cuts, inserts) -> None:
    text = GOOD
    for start, length in cuts:
        text = text[:start] + text[start + length :]
    for at, piece in inserts:
        text = text[:at] + piece + text[at:]
    parse_or_refuse(text)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=400))
def test_arbitrary_text_is_refused(text: str) -> None:
    parse_or_refuse("HIERARCHY\nROOT a\n" + text)
