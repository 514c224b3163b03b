"""Prometheus metrics of one app, on its own ``prometheus_client.CollectorRegistry``.

Series (all prefixed ``roughcharge_``):

- ``http_requests_total{method, route, status}`` — counter of answered requests;
- ``http_request_duration_seconds{route}`` — histogram of request latency (s);
- ``build_queue_length`` — gauge: builds queued or running;
- ``builds_total{outcome}`` — counter: ``ready`` / ``failed``;
- ``build_duration_seconds`` — histogram of table build time (s);
- ``table_cache_hits_total`` / ``table_cache_misses_total`` — ``POST /v1/tables`` answered from
  the store vs. requests that needed a build;
- ``collisions_answered_total{mode}`` — collisions answered by the charge endpoints.

Every :class:`Metrics` has its own registry (nothing is registered in the library's global
one), so several apps live in one process. Reference:
https://prometheus.io/docs/instrumenting/exposition_formats/ .
"""

from __future__ import annotations

from collections.abc import Callable

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

__all__ = ["CONTENT_TYPE", "Metrics"]

LATENCY_BUCKETS_S = (
    0.0005,
    0.001,
    0.002,
    0.005,
    0.01,
    0.025,
    0.05,
    0.1,
    0.25,
    0.5,
    1.0,
    2.5,
    5.0,
    10.0,
)
BUILD_BUCKETS_S = (0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0, 60.0, 300.0)
CONTENT_TYPE = CONTENT_TYPE_LATEST
"""Media type of the text exposition."""

_P = "roughcharge_"


class Metrics:
    """All series of one app instance (thread-safe; no global state).

    Parameters
    ----------
    queue_length : callable, optional
        Returns the current number of queued or running builds (read at scrape time).
    """

    def __init__(self, queue_length: Callable[[], int] | None = None) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.queue_length = queue_length
        self._requests = Counter(
            f"{_P}http_requests",
            "HTTP requests answered.",
            ("method", "route", "status"),
            registry=r,
        )
        self._latency = Histogram(
            f"{_P}http_request_duration_seconds",
            "Request latency.",
            ("route",),
            buckets=LATENCY_BUCKETS_S,
            registry=r,
        )
        queue = Gauge(f"{_P}build_queue_length", "Table builds queued or running.", registry=r)
        queue.set_function(lambda: float(self.queue_length()) if self.queue_length else 0.0)
        self._builds = Counter(
            f"{_P}builds", "Finished table builds by outcome.", ("outcome",), registry=r
        )
        for outcome in ("ready", "failed"):
            self._builds.labels(outcome)
        self._build_seconds = Histogram(
            f"{_P}build_duration_seconds", "Table build time.", buckets=BUILD_BUCKETS_S, registry=r
        )
        self._hits = Counter(
            f"{_P}table_cache_hits", "Table requests answered from the store.", registry=r
        )
        self._misses = Counter(
            f"{_P}table_cache_misses", "Table requests that needed a build.", registry=r
        )
        self._collisions = Counter(
            f"{_P}collisions_answered", "Collisions answered.", ("mode",), registry=r
        )
        for mode in ("mean", "sample"):
            self._collisions.labels(mode)
        self._admitted_cost = Counter(
            f"{_P}build_cost_surface_cells",
            "Work of the builds admitted to the queue (surfaces x grid cells).",
            registry=r,
        )
        self._refused = Counter(
            f"{_P}builds_refused",
            "Builds refused with 429 (queue full or its cost limit reached).",
            ("reason",),
            registry=r,
        )
        for reason in ("queue", "cost"):
            self._refused.labels(reason)

    def observe_request(self, method: str, route: str, status: int, seconds: float) -> None:
        """Count one answered request and its latency (s)."""
        self._requests.labels(method, route, str(status)).inc()
        self._latency.labels(route).observe(seconds)

    def observe_build(self, outcome: str, seconds: float) -> None:
        """Count one finished build (``ready`` or ``failed``) and its duration (s)."""
        self._builds.labels(outcome).inc()
        if outcome == "ready":
            self._build_seconds.observe(seconds)

    def cache(self, hit: bool) -> None:
        """Count a table request answered from the store (hit) or needing a build (miss)."""
        (self._hits if hit else self._misses).inc()

    def collisions_answered(self, mode: str, n: int) -> None:
        """Count ``n`` collisions answered in ``mode``."""
        self._collisions.labels(mode).inc(n)

    def build_admitted(self, cost_surface_cells: int) -> None:
        """Count a build admitted to the queue and its cost (surface-cells)."""
        self._admitted_cost.inc(cost_surface_cells)

    def build_refused(self, reason: str) -> None:
        """Count a build refused with 429 (``reason``: ``queue`` or ``cost``)."""
        self._refused.labels(reason).inc()

    def render(self) -> str:
        """The whole exposition (Prometheus text format 0.0.4)."""
        return generate_latest(self.registry).decode("utf-8")
