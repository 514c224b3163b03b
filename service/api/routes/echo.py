"""``POST /v1/echo`` (only with ``enable_echo``): returns the request body unchanged.

The raw-transfer reference of ``benchmarks/service.py``: the same server, middleware and
body handling as the binary charge query, without the physics.
"""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

router = APIRouter(tags=["benchmark"])


@router.post(
    "/v1/echo", summary="Echo the request body (benchmark reference)", response_class=Response
)
async def echo(request: Request) -> Response:
    """The request body, as ``application/octet-stream``."""
    return Response(await request.body(), media_type="application/octet-stream")
