"""The API's error contract: every refusal is JSON with a one-line ``detail``.

- :class:`~sotseq.errors.SotseqError` (the library's) is a 400 (bad input), a 413 for a
  too-long motion, or a 422 for a stack that cannot be imitated on the robot asked for (an
  :class:`~sotseq.errors.ImitationError`: a candidate the imitator lacks, another robot's
  document); its ``detail`` is the library's message.
- A request that fails validation is a 422 whose ``detail`` lists the errors as FastAPI does
  (``loc``, ``msg``, ``type``), with ``message`` summing them up on one line. The ``input``
  of an error is echoed only when it is a short, renderable scalar: FastAPI's own handler
  echoes whatever failed, and a NaN, an infinity or bytes in it made the answer a 500.
- An :class:`~fastapi.HTTPException` keeps its status; its detail is put on one line, and a
  5xx carries the request id (:mod:`service.middleware`).

The 413 of a request too big to compute (its estimated memory) and the 503 of the deadline
come from :mod:`service.compute`. :data:`ERRORS`, :data:`COMPUTE_ERRORS` and
:data:`IMITATION_ERRORS` document these in the OpenAPI responses of the routes that can give
them.
"""

from __future__ import annotations

import math
from typing import Any

from fastapi import HTTPException, Request
from fastapi.exceptions import RequestValidationError, WebSocketRequestValidationError
from fastapi.responses import JSONResponse
from fastapi.websockets import WebSocket
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.middleware import one_line, request_id_of
from service.responses import FiniteJSONResponse, render_json
from service.schemas import Problem
from sotseq.errors import ImitationError, MotionTooLongError, SotseqError

MAX_ECHO_CHARS = 80  # a string input longer than this is not echoed in a validation error
MAX_LISTED_ERRORS = 20  # validation errors listed in one answer (the rest are counted)


class ValidationProblem(BaseModel):
    """A 422: the validation errors (``loc``, ``msg``, ``type``) and a one-line summary."""

    detail: list[dict[str, Any]]
    message: str


ERRORS: dict[int | str, dict[str, Any]] = {
    400: {"model": Problem, "description": "bad input (the detail says which check failed)"},
    413: {"model": Problem, "description": "motion, body or memory beyond the configured limits"},
    422: {"model": ValidationProblem, "description": "the request does not fit the schema"},
}
COMPUTE_ERRORS: dict[int | str, dict[str, Any]] = {
    **ERRORS,
    503: {"model": Problem, "description": "no compute slot, or no answer, within the deadline"},
}
IMITATION_ERRORS: dict[int | str, dict[str, Any]] = {
    **COMPUTE_ERRORS,
    422: {
        "model": ValidationProblem | Problem,
        "description": "the request does not fit the schema (a list of errors), or its stack "
        "cannot be imitated on the robot asked for (one line)",
    },
}


def status_of(error: SotseqError) -> int:
    """The HTTP status of a library error: 413 for a too-long motion, 422 for a stack that
    cannot be imitated as asked, else 400."""
    if isinstance(error, MotionTooLongError):
        return 413
    return 422 if isinstance(error, ImitationError) else 400


async def library_error(request: Request, exc: SotseqError) -> JSONResponse:
    """A :class:`SotseqError` as ``{"detail": message}`` (400, 413 or 422)."""
    return FiniteJSONResponse({"detail": one_line(str(exc))}, status_code=status_of(exc))


def _echo(value: Any) -> Any:
    """``value`` if it is safe and short to send back, else a marker of what it was."""
    if value is None or isinstance(value, bool | int):
        return value if not isinstance(value, int) or abs(value) < 10**18 else "<integer>"
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, str):
        return value if len(value) <= MAX_ECHO_CHARS else f"<text of {len(value)} characters>"
    return f"<{type(value).__name__}>"


def _location(loc: Any) -> str:
    return ".".join(str(part) for part in loc) if isinstance(loc, list | tuple) else str(loc)


def validation_errors(errors: Any) -> tuple[list[dict[str, Any]], str]:
    """The sanitised errors (renderable, short) and their one-line summary."""
    listed = []
    for error in list(errors)[:MAX_LISTED_ERRORS]:
        loc = error.get("loc", ()) if isinstance(error, dict) else ()
        entry: dict[str, Any] = {
            "loc": [part if isinstance(part, int) else str(part) for part in loc],
            "msg": one_line(str(error.get("msg", "invalid")), 200),
            "type": str(error.get("type", "value_error")),
        }
        if "input" in error:
            entry["input"] = _echo(error["input"])
        listed.append(entry)
    summary = "; ".join(f"{_location(e['loc'])}: {e['msg']}" for e in listed[:3])
    hidden = len(errors) - min(len(listed), 3)
    if hidden > 0:
        summary += f" (and {hidden} more)"
    return listed, one_line(summary or "invalid request")


async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    """A 422 that never echoes an unrenderable value (see the module doc)."""
    listed, summary = validation_errors(exc.errors())
    return FiniteJSONResponse({"detail": listed, "message": summary}, status_code=422)


async def websocket_validation_error(
    websocket: WebSocket, exc: WebSocketRequestValidationError
) -> None:
    """A stream whose query does not validate: an ``error`` event, then close 1008."""
    _, summary = validation_errors(exc.errors())
    await websocket.accept()
    await websocket.send_text(render_json({"type": "error", "detail": summary}))
    await websocket.close(code=1008)


async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    """An :class:`HTTPException` as JSON with a one-line detail; a 5xx with the request id."""
    detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
    content: dict[str, Any] = {"detail": one_line(detail)}
    if exc.status_code >= 500:
        content["request_id"] = request_id_of(request.scope)
    headers = getattr(exc, "headers", None)
    if exc.status_code in (204, 304):  # no body allowed
        return JSONResponse(None, status_code=exc.status_code, headers=headers)
    return FiniteJSONResponse(content, status_code=exc.status_code, headers=headers)


def install_error_handlers(app: Any) -> None:
    """Register the handlers of this module on a FastAPI ``app``."""
    app.exception_handler(SotseqError)(library_error)
    app.exception_handler(RequestValidationError)(validation_error)
    app.exception_handler(WebSocketRequestValidationError)(websocket_validation_error)
    app.exception_handler(StarletteHTTPException)(http_error)


__all__ = [
    "COMPUTE_ERRORS",
    "ERRORS",
    "IMITATION_ERRORS",
    "HTTPException",
    "install_error_handlers",
    "status_of",
]
