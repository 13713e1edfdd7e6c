"""Reading input files and documents that may be hostile: bounded, strict, never a loop.

Every reader of user files goes through these: :func:`read_bounded` refuses what is not a
regular file (a device, a FIFO, a directory: reading one has no end) and reads at most
``limit`` bytes, however large the file claims to be or grows while it is read;
:func:`decode_text` decodes UTF-8 strictly; :func:`parse_json` reads JSON without its
extensions (``NaN``, ``Infinity``), with numbers that stay finite and integers of bounded
length, so a document either is plain JSON with finite numbers or is refused with a reason
(large documents: :mod:`sotseq.io.json_stream`).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

from sotseq.errors import SotseqError
from sotseq.io.json_stream import load_json_stream

MAX_DOCUMENT_BYTES = 64 * 2**20  # candidate libraries, sequence models, skeleton maps
MAX_MOTION_FILE_BYTES = 1024 * 2**20  # a 200 Hz Talos motion of ~30 min as JSON


def read_bounded(
    path: str | os.PathLike[str], limit: int, what: str, error: type[SotseqError]
) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them.

    Raises:
        error: the file is missing, not a regular file, unreadable, or over ``limit`` bytes.
    """
    path = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO without a writer would block before fstat could refuse it
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist") from None
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(os.fstat(descriptor).st_mode):
        os.close(descriptor)
        raise error(f"{what} {path} is not a regular file")
    with os.fdopen(descriptor, "rb") as handle:
        try:
            data = handle.read(limit + 1)
        except OSError as exc:
            raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise error(f"{what} {path} is larger than the limit of {limit} bytes")
    return data


def decode_text(data: bytes, source: str, error: type[SotseqError]) -> str:
    """``data`` decoded as strict UTF-8 (a leading byte-order mark is dropped)."""
    try:
        return data.decode("utf-8-sig", errors="strict")
    except UnicodeDecodeError as exc:
        raise error(
            f"{source} is not UTF-8 text (byte {exc.start} is {data[exc.start]:#04x})"
        ) from None


def parse_json(text: str | bytes, source: str, error: type[SotseqError]) -> Any:
    """Plain JSON: no ``NaN``/``Infinity``, finite floats, integers of at most 18 digits.

    Read by :class:`~sotseq.io.json_stream.JsonStreamReader` (the reader of request bodies
    too), with no numeric arrays and no cap on the values beyond the text's own size.

    Raises:
        error: ``source`` is not such a document; the message says why.
    """
    data = text.encode("utf-8", errors="surrogatepass") if isinstance(text, str) else text
    return load_json_stream(data, source, error, arrays=frozenset(), max_values=None)


def read_json(
    path: str | os.PathLike[str],
    what: str,
    error: type[SotseqError],
    limit: int = MAX_DOCUMENT_BYTES,
) -> Any:
    """The plain JSON document (see :func:`parse_json`) in the regular file ``path``.

    Raises:
        error: as :func:`read_bounded` and :func:`parse_json`, with ``limit`` bytes at most.
    """
    return parse_json(read_bounded(path, limit, what, error), f"{what} {path}", error)
