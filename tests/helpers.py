"""Small helpers shared by several test modules."""

from __future__ import annotations

import time
from typing import Any

import httpx


def wait_ready(
    client: httpx.Client, table_id: str, timeout_s: float = 120.0, poll_s: float = 0.05
) -> dict[str, Any]:
    """Poll ``GET /v1/tables/{id}`` (TestClient or real server) until ready or failed."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        doc: dict[str, Any] = client.get(f"/v1/tables/{table_id}").json()
        if doc["status"] in ("ready", "failed"):
            return doc
        time.sleep(poll_s)
    raise AssertionError(f"table {table_id} not ready after {timeout_s} s")
