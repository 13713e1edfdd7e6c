"""Large JSON documents read in one streaming pass, their numeric arrays straight into numpy.

A motion document is mostly numbers: read by :func:`json.loads`, each becomes a Python float
(32 bytes with its list slot) for the 2 to 20 characters of its text, and a 64 MB request
costs a gigabyte before anything checks it. :class:`JsonStreamReader` takes the text in
chunks, as it arrives, through ijson's yajl parser (strict JSON: no ``NaN``/``Infinity``, no
trailing text, UTF-8 only, numbers within a double) and builds the document itself: the
arrays under the keys named in ``arrays`` (a motion's ``q`` and ``timestamps``) go into
float64 buffers — 8 bytes a number, never more than 4× their text — and everything else is a
plain Python value, of which a document may hold at most ``max_values`` (so no ``[{}, {}, …]``
grows the reader 20× its text). Nesting is bounded by ``max_depth``; integers have at most
:data:`MAX_INTEGER_DIGITS` digits. :func:`~sotseq.io.files.parse_json` reads smaller
documents with it too. The reader keeps no copy of the text.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterable
from typing import Any

import ijson
import numpy as np

from sotseq.errors import SotseqError

MAX_INTEGER_DIGITS = 18  # integers beyond ±1e18 are no count, index or size of ours
MAX_JSON_DEPTH = 32  # nesting of documents (motions with truth nest 5 deep)
MAX_JSON_VALUES = 100_000  # values outside numeric arrays: keys, strings, small lists…
PIECE_BYTES = 8192  # text parsed at once: its events (~70 bytes each) are the fixed cost
NUMERIC_ARRAYS = frozenset({"q", "timestamps"})  # a motion document's big arrays
_INTEGER_BOUND = 10**MAX_INTEGER_DIGITS


class _Numbers:
    """The numeric array being read: a flat float64 buffer, and its rows when it has them."""

    def __init__(self, key: str) -> None:
        self.key, self.values, self.rows, self.width, self.in_row = key, array("d"), 0, -1, False

    def number(self, value: float) -> None:
        if self.rows and not self.in_row:
            raise ValueError(f"'{self.key}' mixes numbers and rows")
        self.values.append(value)

    def start_row(self) -> None:
        if self.in_row:
            raise ValueError(f"'{self.key}' must be an array of numbers or of rows of numbers")
        if self.values and not self.rows:
            raise ValueError(f"'{self.key}' mixes numbers and rows")
        self.in_row, self.row_start = True, len(self.values)

    def end_row(self) -> None:
        length = len(self.values) - self.row_start
        if self.rows and length != self.width:
            raise ValueError(
                f"row {self.rows} of '{self.key}' has {length} values; row 0 has {self.width}"
            )
        self.in_row, self.width, self.rows = False, length, self.rows + 1

    def result(self) -> np.ndarray:
        flat = np.frombuffer(self.values, dtype=float) if self.values else np.empty(0)
        return flat.reshape(self.rows, self.width) if self.rows else flat


class JsonStreamReader:
    """Feed the text in chunks (:meth:`feed`), then :meth:`close` gives the document.

    Raises (from :meth:`feed` and :meth:`close`):
        error: the text is no plain JSON, nests deeper than ``max_depth``, holds more than
            ``max_values`` values (None: no cap) outside the numeric arrays, or has an array
            under a key of ``arrays`` that is not an array of numbers or of equal rows of
            numbers (any other value under such a key is kept as it is, for the schema to
            refuse).
    """

    def __init__(
        self,
        source: str,
        error: type[SotseqError],
        arrays: frozenset[str] = NUMERIC_ARRAYS,
        max_depth: int = MAX_JSON_DEPTH,
        max_values: int | None = MAX_JSON_VALUES,
    ) -> None:
        self.source, self.error, self.arrays = source, error, arrays
        self.max_depth, self.max_values = max_depth, max_values
        self._events = ijson.sendable_list()
        self._parser = ijson.basic_parse_coro(self._events, use_float=True)
        self._stack: list[Any] = []  # open containers: dict, list or _Numbers
        self._keys: list[str | None] = []  # the key each open container's next value goes to
        self._values = 0
        self._done, self._document, self._started = False, None, False

    def feed(self, chunk: bytes) -> None:
        """Parse ``chunk``, the next bytes of the text (a leading byte-order mark is dropped)."""
        if not chunk:
            return  # the parser reads an empty chunk as the end of the text
        if not self._started:
            self._started = True
            chunk = chunk.removeprefix(b"\xef\xbb\xbf")
            if not chunk:
                return
        for start in range(0, len(chunk), PIECE_BYTES):
            piece = chunk[start : start + PIECE_BYTES]
            self._run(self._parser.send, piece)

    def close(self) -> Any:
        """The document, once the whole text was fed."""
        if not self._started:
            raise self.error(f"cannot read {self.source}: it is empty")
        self._run(self._parser.close)
        if not self._done:
            raise self.error(f"cannot read {self.source}: it is empty")
        return self._document

    def _run(self, step: Any, *arguments: Any) -> None:
        """``step(*arguments)`` of the parser, then its events into the document."""
        try:
            step(*arguments)
            for event, value in self._events:
                self._event(event, value)
        except ijson.JSONError as exc:
            raise self.error(f"cannot read {self.source}: {_reason(exc)}") from None
        except ValueError as exc:
            raise self.error(f"cannot read {self.source}: {exc}") from None
        finally:
            del self._events[:]

    def _event(self, event: str, value: Any) -> None:
        top = self._stack[-1] if self._stack else None
        if isinstance(top, _Numbers):
            self._numeric_event(top, event, value)
            return
        self._values += 1
        if self.max_values is not None and self._values > self.max_values:
            raise ValueError(
                f"it holds more than {self.max_values} values outside the arrays "
                f"{', '.join(sorted(self.arrays))}"
            )
        if event == "map_key":
            self._keys[-1] = value
        elif event in ("start_map", "start_array"):
            self._open(event)
        elif event in ("end_map", "end_array"):
            self._close()
        else:
            if event == "number" and isinstance(value, int) and abs(value) >= _INTEGER_BOUND:
                raise ValueError(f"an integer has more than {MAX_INTEGER_DIGITS} digits")
            self._add(value)

    def _numeric_event(self, numbers: _Numbers, event: str, value: Any) -> None:
        if event == "number":
            numbers.number(float(value))
        elif event == "start_array":
            numbers.start_row()
        elif event == "end_array" and numbers.in_row:
            numbers.end_row()
        elif event == "end_array":
            self._stack.pop()
            self._keys.pop()
            self._add(numbers.result())
        else:
            raise ValueError(
                f"'{numbers.key}' must be an array of numbers or of rows of numbers, "
                f"not hold a {'string' if event == 'string' else event.split('_')[-1]}"
            )

    def _open(self, event: str) -> None:
        if len(self._stack) >= self.max_depth:
            raise ValueError(f"it nests deeper than {self.max_depth} levels")
        key = self._keys[-1] if self._keys else None
        if event == "start_array" and key in self.arrays and isinstance(self._stack[-1], dict):
            container: Any = _Numbers(key)
        else:
            container = {} if event == "start_map" else []
        self._stack.append(container)
        self._keys.append(None)

    def _close(self) -> None:
        container = self._stack.pop()
        self._keys.pop()
        self._add(container)

    def _add(self, value: Any) -> None:
        if not self._stack:
            self._done, self._document = True, value
            return
        top = self._stack[-1]
        if isinstance(top, dict):
            top[self._keys[-1]] = value
        else:
            top.append(value)


# yajl's reasons, said as a user of the API would ask for them
_REASONS = {
    "invalid char in json text": "a character no JSON value starts with "
    "(NaN, Infinity and comments are not JSON)",
    "invalid string in json text": "a word that is no JSON value (true, false, null are)",
    "invalid bytes in UTF8 string": "it is not UTF-8 text",
    "numeric (floating point) overflow": "a number is beyond the range of a double",
    "integer overflow": f"an integer has more than {MAX_INTEGER_DIGITS} digits",
    "premature EOF": "it ends before its document does",
    "trailing garbage": "text follows its document",
}


def _reason(exc: Exception) -> str:
    """yajl's message, on one line: the reason, and the excerpt of the text it points into."""
    message = exc.args[0] if exc.args else str(exc)
    if isinstance(message, bytes):
        message = message.decode("utf-8", errors="replace")
    lines = [line.strip() for line in str(message).splitlines()]
    if not lines or not lines[0]:
        return type(exc).__name__
    kind, _, detail = lines[0].rstrip(".").partition(": ")
    reason = _REASONS.get(detail, detail or kind)
    excerpt = lines[1] if len(lines) > 2 and lines[1] else ""
    return f"{reason}, at {excerpt[:40]!r}" if excerpt else reason


def load_json_stream(
    data: bytes | Iterable[bytes],
    source: str,
    error: type[SotseqError],
    arrays: frozenset[str] = NUMERIC_ARRAYS,
    max_values: int | None = MAX_JSON_VALUES,
) -> Any:
    """The document in ``data`` (bytes, or chunks of them), read by :class:`JsonStreamReader`."""
    reader = JsonStreamReader(source, error, arrays, max_values=max_values)
    for chunk in [data] if isinstance(data, bytes) else data:
        reader.feed(chunk)
    return reader.close()
