"""The API's error contract: library errors become 4xx answers whose ``detail`` is the message.

:class:`~sotseq.errors.SotseqError` is a 400 (bad input), or a 413 for a too-long motion;
:data:`ERRORS` documents both in the OpenAPI responses of the routes that can give them.
"""

from __future__ import annotations

from typing import Any

from fastapi import Request
from fastapi.responses import JSONResponse

from service.responses import FiniteJSONResponse
from service.schemas import Problem
from sotseq.errors import MotionTooLongError, SotseqError

ERRORS: dict[int | str, dict[str, Any]] = {
    400: {"model": Problem, "description": "bad input (the detail says which check failed)"},
    413: {"model": Problem, "description": "motion or body beyond the configured limits"},
}


def status_of(error: SotseqError) -> int:
    """The HTTP status of a library error: 413 for a too-long motion, else 400."""
    return 413 if isinstance(error, MotionTooLongError) else 400


async def library_error(request: Request, exc: SotseqError) -> JSONResponse:
    """The one exception handler: a :class:`SotseqError` as ``{"detail": message}``."""
    return FiniteJSONResponse({"detail": str(exc)}, status_code=status_of(exc))
