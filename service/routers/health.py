"""``GET /health``: the liveness check, outside the versioned API."""

from __future__ import annotations

from fastapi import APIRouter

from service.middleware import ParsedBodyRoute
from service.schemas import Health
from sotseq import __version__

router = APIRouter(tags=["service"], route_class=ParsedBodyRoute)


@router.get("/health", response_model=Health)
async def health() -> dict[str, str]:
    return {"status": "ok", "version": __version__}
