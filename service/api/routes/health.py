"""``GET /health``: liveness and versions."""

from __future__ import annotations

import platform
from typing import Any

from fastapi import APIRouter
from roughcharge.core import MODEL_VERSION
from roughcharge.service.api.deps import StateDep

router = APIRouter(tags=["service"])


@router.get("/health", summary="Liveness and versions")
async def health(state: StateDep) -> dict[str, Any]:
    """``{"status": "ok", ...}`` with the model version and the build queue length."""
    return {
        "status": "ok",
        "model_version": MODEL_VERSION,
        "python": platform.python_version(),
        "build_queue": state.builds.queue_length(),
        "auth": state.settings.api_key is not None,
    }
