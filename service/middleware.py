"""ASGI middleware of the service: the request-body size limit."""

from __future__ import annotations

from fastapi import HTTPException
from fastapi.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send


class BodyLimit:
    """Reject request bodies over ``limit`` bytes with a 413 and a JSON ``detail``.

    (FastAPI's own ``max_body_size`` answers in plain text, outside the API's error contract.)
    Bodies are counted as they stream in, whether or not a Content-Length announced them.
    """

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def reject(status: int, detail: str) -> None:
            await JSONResponse({"detail": detail}, status_code=status)(scope, receive, send)

        declared = dict(scope.get("headers", [])).get(b"content-length")
        if declared is not None:
            try:
                size = int(declared)
            except ValueError:
                await reject(400, "invalid Content-Length header")
                return
            if size > self.limit:
                await reject(413, f"body of {size} bytes; the limit is {self.limit} bytes")
                return
        received = 0

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.limit:  # FastAPI re-raises this to its error handler
                    raise HTTPException(413, f"body over the limit of {self.limit} bytes")
            return message

        await self.app(scope, counted, send)
