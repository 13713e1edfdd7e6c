"""What every command prints and writes: the shared rich console, tables, vectors, JSON files.

The console is 150 columns wide when stdout is not a terminal, so piped or captured output
(tests, logs) wraps the same way on every machine.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from sotseq.io.atomic import atomic_write

console = Console(width=None if sys.stdout.isatty() else 150)


def format_vector(values: np.ndarray, unknown: Iterable[int] = ()) -> str:
    """``values: (n,)`` as ``(+0.450, -0.453, +0.866)``, ``?`` at the indices ``unknown``."""
    hidden = set(unknown)
    return "(" + ", ".join("?" if i in hidden else f"{v:+.3f}" for i, v in enumerate(values)) + ")"


def new_table(title: str, columns: Iterable[str]) -> Table:
    """An empty table with these column headings, left-aligned."""
    table = Table(title=title)
    for column in columns:
        table.add_column(column)
    return table


def print_written(path: str | Path) -> None:
    """Tell the user a file was written: ``wrote PATH``."""
    console.print(f"wrote {path}", highlight=False)


def write_json(path: str | Path, document: Any, *, indent: int = 2, announce: bool = True) -> None:
    """Write ``document`` to ``path`` atomically (all of it or nothing), then say so unless
    ``announce`` is false."""
    with atomic_write(path, "w") as handle:
        json.dump(document, handle, indent=indent)
    if announce:
        print_written(path)


@contextlib.contextmanager
def progress_bar(description: str, total: int) -> Iterator[Callable[[int], None]]:
    """A transient progress bar for work a person waits on; yields ``update(done)``."""
    from rich.progress import Progress

    with Progress(console=console, transient=True) as progress:
        bar = progress.add_task(description, total=total)
        yield lambda done: progress.update(bar, completed=done)
