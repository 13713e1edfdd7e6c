"""``GET /health``: the liveness check, outside the versioned API.

It names the worker process that answered (``worker``: its process id), so a client can see
that ``sotseq serve --workers N`` spreads connections over the workers.
"""

from __future__ import annotations

import os

from fastapi import APIRouter

from service.middleware import ParsedBodyRoute
from service.schemas import Health
from sotseq import __version__

router = APIRouter(tags=["service"], route_class=ParsedBodyRoute)


@router.get("/health", response_model=Health)
async def health() -> dict[str, str | int]:
    return {"status": "ok", "version": __version__, "worker": os.getpid()}
