"""Strict JSON answers: the service never sends NaN or infinity, which JSON does not have."""

from __future__ import annotations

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


class FiniteJSONResponse(JSONResponse):
    """Responses are strict JSON: non-finite numbers (e.g. an undefined R²) become null."""

    def render(self, content: Any) -> bytes:
        return super().render(finite(content))
