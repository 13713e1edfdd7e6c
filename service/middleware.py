"""ASGI middleware of the service: request ids and the last-resort 500, strict request bodies.

:class:`RequestIds` (outermost) gives every HTTP request an id, sent back in the
``X-Request-ID`` header; an exception no handler turned into an answer is logged with that id
and answered as a JSON 500 carrying it. :class:`StrictBody` reads each request body as it
arrives, within the size limit, into its document (:mod:`sotseq.io.json_stream`) — or, on the
upload paths it is given (a ROS bag), into its bytes — and refuses what no route could read:
a body that is not JSON, not UTF-8, has ``NaN``/``Infinity`` or numbers beyond a double,
integers of more than 18 digits, nests too deeply or holds too many values — so validation
errors never carry an unrenderable value, nothing recursive meets a deep document, and a body
costs about its numbers' float64 arrays, not Python objects.
:class:`ParsedBodyRoute` hands that document to FastAPI. With several workers,
:class:`SpreadConnections` has a busy worker's clients reconnect, to be spread again.
"""

from __future__ import annotations

import email.message
import logging
import uuid
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi.routing import APIRoute
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.compute import ComputePool
from service.responses import FiniteJSONResponse
from sotseq.errors import SotseqError
from sotseq.io.json_stream import JsonStreamReader

logger = logging.getLogger(__name__)

REQUEST_ID_HEADER = "X-Request-ID"
DOCUMENT_KEY = "json_document"  # where StrictBody leaves the body's document in the state
UPLOAD_KEY = "uploaded_bytes"  # where it leaves an upload path's bytes
UPLOAD_TYPE = "application/octet-stream"
PARSED_BODY = b"{}"  # what ParsedBodyRequest.body() answers once the document is read


class BodyError(SotseqError):
    """A request body no route can read (not JSON, not UTF-8, non-finite numbers…)."""


def one_line(text: str, limit: int = 500) -> str:
    """``text`` on one line, at most ``limit`` characters (details are read in logs too)."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 1] + "…"


def request_id_of(scope: Scope) -> str | None:
    """The id :class:`RequestIds` gave the request (None outside it)."""
    state = scope.get("state")
    return state.get("request_id") if isinstance(state, dict) else None


def is_json(content_type: str | None) -> bool:
    """Whether a request's Content-Type is JSON (none counts as JSON, as FastAPI reads it)."""
    if not content_type:
        return True
    message = email.message.Message()
    message["content-type"] = content_type
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (
        subtype == "json" or subtype.endswith("+json")
    )


def is_octet_stream(content_type: str | None) -> bool:
    """Whether a request's Content-Type is ``application/octet-stream`` (raw bytes)."""
    if not content_type:
        return False
    message = email.message.Message()
    message["content-type"] = content_type
    return message.get_content_type() == UPLOAD_TYPE


async def _answer(scope: Scope, send: Send, status: int, detail: str, **extra: str) -> None:
    """Send ``{"detail": detail, **extra}`` with ``status`` (the request is not read)."""
    response = FiniteJSONResponse({"detail": detail, **extra}, status_code=status)
    await response(scope, _no_receive, send)


async def _no_receive() -> Message:  # pragma: no cover - a Response does not read
    return {"type": "http.disconnect"}


class StrictBody:
    """Read each body as it arrives (at most ``limit`` bytes: 413 beyond) into its document.

    A body over the limit is refused as soon as it is, whether or not a Content-Length
    announced it (FastAPI's own limit answers in plain text, outside the API's contract). A
    non-empty body must be JSON (415 for another content type) that a
    :class:`~sotseq.io.json_stream.JsonStreamReader` reads, chunk by chunk (400 with the
    reason): the bytes are not kept, the document — its ``q`` and ``timestamps`` as numpy
    arrays — goes to the routes in the request's state (:class:`ParsedBodyRequest`).

    On the ``upload_paths`` (uploads of files, a ROS bag) the body is instead
    ``application/octet-stream`` (415 for another type) and its bytes, within the same limit,
    go to the route in the request's state (``UPLOAD_KEY``).
    """

    def __init__(
        self, app: ASGIApp, limit: int, upload_paths: frozenset[str] = frozenset()
    ) -> None:
        self.app, self.limit, self.upload_paths = app, limit, upload_paths

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers", []))
        declared = headers.get(b"content-length")
        if declared is not None:
            text = declared.decode("latin-1").strip()
            if not (text.isdigit() and len(text) <= 18):
                await _answer(scope, send, 400, "invalid Content-Length header")
                return
            if int(text) > self.limit:
                await _answer(
                    scope, send, 413, f"body of {int(text)} bytes; the limit is {self.limit} bytes"
                )
                return
        raw_type = headers.get(b"content-type")
        content_type = raw_type.decode("latin-1") if raw_type is not None else None
        upload = bytearray() if scope.get("path") in self.upload_paths else None
        reader = JsonStreamReader("the request body", BodyError)
        received = 0
        try:
            while True:
                message = await receive()
                if message["type"] == "http.disconnect":
                    return
                chunk = message.get("body", b"")
                if chunk and not received and upload is not None:
                    if not is_octet_stream(content_type):
                        await _answer(scope, send, 415, _upload_type_error(content_type))
                        return
                elif chunk and not received and not is_json(content_type):
                    await _answer(
                        scope,
                        send,
                        415,
                        one_line(
                            f"request bodies are JSON (Content-Type: application/json), "
                            f"not {content_type!r}"
                        ),
                    )
                    return
                received += len(chunk)
                if received > self.limit:
                    await _answer(scope, send, 413, f"body over the limit of {self.limit} bytes")
                    return
                if chunk and upload is not None:
                    upload.extend(chunk)
                elif chunk:
                    reader.feed(chunk)
                if not message.get("more_body", False):
                    break
            if received and upload is not None:
                scope.setdefault("state", {})[UPLOAD_KEY] = upload  # not copied
            elif received:
                scope.setdefault("state", {})[DOCUMENT_KEY] = reader.close()
        except BodyError as exc:
            await _answer(scope, send, 400, one_line(str(exc)))
            return
        del reader, upload
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": b"", "more_body": False}
            return await receive()  # later calls wait for the disconnect, as before

        await self.app(scope, replay, send)


def _upload_type_error(content_type: str | None) -> str:
    return one_line(
        f"uploads are {UPLOAD_TYPE} (curl: -H 'Content-Type: {UPLOAD_TYPE}' --data-binary "
        f"@FILE), not {content_type!r}"
    )


class ParsedBodyRequest(Request):
    """The request the API's routes get: its body is the document :class:`StrictBody` read.

    FastAPI asks a request for its ``body()`` (is there one?), then for its ``json()``. The
    bytes were read once, into the document, and not kept: ``body()`` says there was one,
    ``json()`` gives the document.
    """

    async def body(self) -> bytes:
        return PARSED_BODY if DOCUMENT_KEY in self.scope.get("state", {}) else await super().body()

    async def json(self) -> Any:
        state = self.scope.get("state", {})
        return state[DOCUMENT_KEY] if DOCUMENT_KEY in state else await super().json()


class ParsedBodyRoute(APIRoute):
    """An API route whose handler gets a :class:`ParsedBodyRequest` (every router's class)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def parsed_body_handler(request: Request) -> Response:
            return await handler(ParsedBodyRequest(request.scope, request.receive))

        return parsed_body_handler


class RequestIds:
    """Give each HTTP request an id (``X-Request-ID``); answer what escaped as a JSON 500.

    The id is generated here (a client's own header is not trusted into logs) and kept in
    ``scope["state"]["request_id"]`` for the handlers. An exception that reaches this layer is
    logged with the id and its traceback; the client gets ``{"detail", "request_id"}`` with
    status 500, or, if the answer had already begun, the connection is closed.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request_id = uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = request_id
        started = False

        async def send_with_id(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
                message = {
                    **message,
                    "headers": [
                        *message.get("headers", []),
                        (REQUEST_ID_HEADER.lower().encode(), request_id.encode()),
                    ],
                }
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except Exception:
            logger.exception(
                "request %s (%s %s) failed", request_id, scope.get("method"), scope.get("path")
            )
            if started:
                raise
            await _answer(
                scope,
                send_with_id,
                500,
                f"internal error; quote request id {request_id} to the operator",
                request_id=request_id,
            )


class SpreadConnections:
    """With several workers: answer ``Connection: close`` while this worker's computations
    queue, so that a busy worker's clients reconnect and the kernel spreads them again.

    Each worker listens on its own ``SO_REUSEPORT`` socket and the kernel hands each new
    connection to one of them at random; a keep-alive connection then stays with its worker
    for as long as it lives, however busy that worker is (16 clients split 12/4 measured).
    A worker that answers while requests wait for its compute slots (``ComputePool.waiting``)
    closes that connection after the answer; the client's next request opens a new one,
    which may land on an idler worker. An idle worker keeps its connections alive.
    """

    def __init__(self, app: ASGIApp, compute: ComputePool) -> None:
        self.app, self.compute = app, compute

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_closing_when_busy(message: Message) -> None:
            if message["type"] == "http.response.start" and self.compute.waiting > 0:
                headers = [
                    (name, value)
                    for name, value in message.get("headers", [])
                    if name.lower() != b"connection"
                ]
                message = {**message, "headers": [*headers, (b"connection", b"close")]}
            await send(message)

        await self.app(scope, receive, send_closing_when_busy)
