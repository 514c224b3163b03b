"""HTTP routes of the service, one module per area (each exposes ``router``)."""

from __future__ import annotations

from service.routes import charge, echo, health, materials, metrics, roughness, tables

ALL = (health, metrics, materials, roughness, tables, charge)
"""Routers always mounted (``echo`` only when ``enable_echo`` is set)."""

__all__ = ["ALL", "charge", "echo", "health", "materials", "metrics", "roughness", "tables"]
