"""Strict JSON answers: never NaN or infinity (JSON has neither), always encodable.

Non-finite floats become null; text is sent ASCII-escaped, so a lone surrogate a client put
in a name (valid in JSON as ``\\ud800``, not encodable as UTF-8) comes back escaped instead
of failing the answer.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from fastapi.responses import JSONResponse


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def render_json(content: Any) -> str:
    """``content`` as strict JSON text: finite numbers, ASCII (escaped) text."""
    return json.dumps(finite(content), ensure_ascii=True, allow_nan=False, separators=(",", ":"))


class FiniteJSONResponse(JSONResponse):
    """Responses are strict JSON: non-finite numbers (e.g. an undefined R²) become null."""

    def render(self, content: Any) -> bytes:
        return render_json(content).encode("ascii")
