"""HTTP routes of the service, one module per area (each exposes ``router``)."""

from __future__ import annotations

from roughcharge.service.api.routes import (
    calibrations,
    charge,
    echo,
    health,
    materials,
    metrics,
    roughness,
    tables,
    ui,
)

ALL = (charge, tables, health, metrics, materials, roughness, calibrations, ui)
"""Routers always mounted, hottest first (routes are matched in order); ``echo`` only when
``enable_echo`` is set."""

__all__ = [
    "ALL",
    "calibrations",
    "charge",
    "echo",
    "health",
    "materials",
    "metrics",
    "roughness",
    "tables",
    "ui",
]
