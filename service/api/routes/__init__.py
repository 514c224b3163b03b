"""HTTP routes of the service, one module per area (each exposes ``router``)."""

from __future__ import annotations

from roughcharge.service.api.routes import (
    charge,
    echo,
    health,
    materials,
    metrics,
    roughness,
    tables,
)

ALL = (charge, tables, health, metrics, materials, roughness)
"""Routers always mounted, hottest first (routes are matched in order); ``echo`` only when
``enable_echo`` is set."""

__all__ = ["ALL", "charge", "echo", "health", "materials", "metrics", "roughness", "tables"]
