"""``GET /health``: the liveness check, outside the versioned API."""

from __future__ import annotations

from fastapi import APIRouter

from service.schemas import Health
from sotseq import __version__

router = APIRouter(tags=["service"])


@router.get("/health", response_model=Health)
async def health() -> dict[str, str]:
    return {"status": "ok", "version": __version__}
