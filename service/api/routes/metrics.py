"""``GET /metrics``: Prometheus text exposition (see :mod:`roughcharge.service.api.metrics`)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import PlainTextResponse
from roughcharge.service.api.deps import StateDep
from roughcharge.service.api.metrics import CONTENT_TYPE

router = APIRouter(tags=["service"])


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=PlainTextResponse,
    responses={200: {"content": {CONTENT_TYPE: {}}}},
)
async def metrics(state: StateDep) -> PlainTextResponse:
    """Requests by route and status, latency histograms, build queue, cache hits/misses,
    collisions answered."""
    return PlainTextResponse(state.metrics.render(), media_type=CONTENT_TYPE)
