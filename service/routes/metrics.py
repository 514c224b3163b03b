"""``GET /metrics``: Prometheus text exposition (see :mod:`service.metrics`)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import PlainTextResponse

from service.deps import StateDep
from service.metrics import CONTENT_TYPE

router = APIRouter(tags=["service"])


@router.get("/metrics", summary="Prometheus metrics", response_class=PlainTextResponse,
            responses={200: {"content": {CONTENT_TYPE: {}}}})
async def metrics(state: StateDep) -> PlainTextResponse:
    """Requests by route and status, latency histograms, build queue, cache hits/misses,
    collisions answered."""
    return PlainTextResponse(state.metrics.render(), media_type=CONTENT_TYPE)
