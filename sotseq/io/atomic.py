"""Atomic file writes: write to a temporary file beside the target, then rename over it.

A reader never sees a half-written file, and a crash mid-write leaves the old file intact (or
no file): what a crash can leave is a temporary ``.<name>.<random>.tmp`` beside the target,
which :func:`remove_temporaries` clears (hidden, and never ``*.json``, so no listing of
documents shows it meanwhile).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

TEMPORARY_SUFFIX = ".tmp"


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike[str], mode: str = "wb", exclusive: bool = False
) -> Iterator[IO[Any]]:
    """Open a temporary file for writing; on success it replaces ``path`` atomically.

    ``exclusive``: never replace an existing ``path``; :class:`FileExistsError` instead (the
    temporary is linked to ``path``, which fails if ``path`` exists, so two writers cannot both
    win).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.name}.", suffix=TEMPORARY_SUFFIX
    )
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        if exclusive:
            _link_exclusive(temporary, target)
        else:
            os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise


def _link_exclusive(temporary: str, target: Path) -> None:
    try:
        os.link(temporary, target)  # FileExistsError if target exists: atomic test-and-set
    except FileExistsError:
        raise
    except OSError:  # a file system without hard links: test, then rename (not atomic)
        if target.exists():
            raise FileExistsError(target.name) from None
        os.replace(temporary, target)
        return
    os.unlink(temporary)


def remove_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporaries that interrupted writes left in ``folder``; returns them.

    Only for a folder no one writes to at the moment (at start-up): a temporary being written
    is indistinguishable from a stale one.
    """
    removed = []
    for candidate in Path(folder).glob(f".*{TEMPORARY_SUFFIX}"):
        with contextlib.suppress(FileNotFoundError):
            if candidate.is_file():
                candidate.unlink()
                removed.append(candidate)
    return removed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
