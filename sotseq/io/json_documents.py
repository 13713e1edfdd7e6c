"""Reading the library's JSON documents (candidate libraries, models, skeleton maps)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from sotseq.errors import SotseqError


def read_json(path: str | os.PathLike[str], what: str, error: type[SotseqError]) -> Any:
    """The JSON document in ``path``; ``error`` names ``what`` is missing or unreadable."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"cannot read {what} {path}: {exc}") from None
