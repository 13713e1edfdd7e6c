"""Reading input files and documents that may be hostile: bounded, strict, never a loop.

Every reader of user files goes through these: :func:`read_bounded` refuses what is not a
regular file (a device, a FIFO, a directory: reading one has no end) and reads at most
``limit`` bytes, however large the file claims to be or grows while it is read;
:func:`decode_text` decodes UTF-8 strictly; :func:`parse_json` reads JSON without its
extensions (``NaN``, ``Infinity``), with numbers that stay finite and integers of bounded
length, so a document either is plain JSON with finite numbers or is refused with a reason.
"""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path
from typing import Any

from sotseq.errors import SotseqError

MAX_DOCUMENT_BYTES = 64 * 2**20  # candidate libraries, sequence models, skeleton maps
MAX_MOTION_FILE_BYTES = 1024 * 2**20  # a 200 Hz Talos motion of ~30 min as JSON
MAX_INTEGER_DIGITS = 18  # integers beyond ±1e18 are no count, index or size of ours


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


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"the number {text[:40]} is beyond the range of a double")
    return value


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        raise ValueError(f"the integer {text[:24]}… has more than {MAX_INTEGER_DIGITS} digits")
    return int(text)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def parse_json(text: str | bytes, source: str, error: type[SotseqError]) -> Any:
    """Plain JSON: no ``NaN``/``Infinity``, finite floats, integers of at most 18 digits.

    Raises:
        error: ``source`` is not such a document; the message says where and why.
    """
    if isinstance(text, bytes):
        text = decode_text(text, source, error)
    try:
        return json.loads(
            text,
            parse_float=_finite_float,
            parse_int=_bounded_int,
            parse_constant=_no_constant,
        )
    except json.JSONDecodeError as exc:
        raise error(f"cannot read {source}: {exc}") from None
    except (ValueError, RecursionError) as exc:
        reason = "it nests too deeply" if isinstance(exc, RecursionError) else str(exc)
        raise error(f"cannot read {source}: {reason}") from None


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
