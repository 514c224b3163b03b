"""Prometheus metrics, exposed by hand in the text format 0.0.4 (no client library).

Series (all prefixed ``roughcharge_``):

- ``http_requests_total{method, route, status}`` — counter of answered requests;
- ``http_request_duration_seconds{route}`` — histogram of request latency (s);
- ``build_queue_length`` — gauge: builds queued or running;
- ``builds_total{outcome}`` — counter: ``ready`` / ``failed``;
- ``build_duration_seconds`` — histogram of table build time (s);
- ``table_cache_hits_total`` / ``table_cache_misses_total`` — ``POST /v1/tables`` answered from
  the store vs. requests that needed a build;
- ``collisions_answered_total{mode}`` — collisions answered by the charge endpoints.

Reference: https://prometheus.io/docs/instrumenting/exposition_formats/ .
"""

from __future__ import annotations

import bisect
import threading
from collections import defaultdict
from collections.abc import Callable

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
CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"


def _escape(value: str) -> str:
    return value.replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _labels(pairs: tuple[tuple[str, str], ...]) -> str:
    if not pairs:
        return ""
    return "{" + ",".join(f'{k}="{_escape(v)}"' for k, v in pairs) + "}"


def _fmt(x: float) -> str:
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(float(x))


class Histogram:
    """A cumulative-bucket histogram (one series per label set)."""

    def __init__(self, buckets: tuple[float, ...]) -> None:
        self.buckets = buckets
        self.counts: dict[tuple[tuple[str, str], ...], list[int]] = {}
        self.sums: dict[tuple[tuple[str, str], ...], float] = defaultdict(float)

    def observe(self, value: float, labels: tuple[tuple[str, str], ...] = ()) -> None:
        """Add one observation."""
        counts = self.counts.get(labels)
        if counts is None:
            counts = self.counts[labels] = [0] * (len(self.buckets) + 1)
        counts[bisect.bisect_left(self.buckets, value)] += 1
        self.sums[labels] += value

    def render(self, name: str) -> list[str]:
        """Exposition lines (buckets cumulative, ``+Inf``, ``_sum``, ``_count``)."""
        out: list[str] = []
        for labels, counts in sorted(self.counts.items()):
            acc = 0
            for bound, c in zip((*self.buckets, float("inf")), counts, strict=True):
                acc += c
                le = "+Inf" if bound == float("inf") else repr(bound)
                out.append(f"{name}_bucket{_labels((*labels, ('le', le)))} {acc}")
            out.append(f"{name}_sum{_labels(labels)} {self.sums[labels]!r}")
            out.append(f"{name}_count{_labels(labels)} {acc}")
        return out


class Metrics:
    """All counters of one app instance (thread-safe; no global state).

    Parameters
    ----------
    queue_length : callable, optional
        Returns the current number of queued or running builds (read at scrape time).
    """

    def __init__(self, queue_length: Callable[[], int] | None = None) -> None:
        self._lock = threading.Lock()
        self.requests: dict[tuple[tuple[str, str], ...], int] = defaultdict(int)
        self.latency = Histogram(LATENCY_BUCKETS_S)
        self.build_seconds = Histogram(BUILD_BUCKETS_S)
        self.builds: dict[str, int] = defaultdict(int)
        self.cache_hits = 0
        self.cache_misses = 0
        self.collisions: dict[str, int] = defaultdict(int)
        self.queue_length = queue_length

    def observe_request(self, method: str, route: str, status: int, seconds: float) -> None:
        """Count one answered request and its latency (s)."""
        with self._lock:
            self.requests[(("method", method), ("route", route), ("status", str(status)))] += 1
            self.latency.observe(seconds, (("route", route),))

    def observe_build(self, outcome: str, seconds: float) -> None:
        """Count one finished build (``ready`` or ``failed``) and its duration (s)."""
        with self._lock:
            self.builds[outcome] += 1
            if outcome == "ready":
                self.build_seconds.observe(seconds)

    def cache(self, hit: bool) -> None:
        """Count a table request answered from the store (hit) or needing a build (miss)."""
        with self._lock:
            if hit:
                self.cache_hits += 1
            else:
                self.cache_misses += 1

    def collisions_answered(self, mode: str, n: int) -> None:
        """Count ``n`` collisions answered in ``mode``."""
        with self._lock:
            self.collisions[mode] += n

    def render(self) -> str:
        """The whole exposition, Prometheus text format 0.0.4."""
        p = "roughcharge_"
        lines: list[str] = []
        with self._lock:
            lines += [
                f"# HELP {p}http_requests_total HTTP requests answered.",
                f"# TYPE {p}http_requests_total counter",
            ]
            for labels, n in sorted(self.requests.items()):
                lines.append(f"{p}http_requests_total{_labels(labels)} {n}")
            lines += [
                f"# HELP {p}http_request_duration_seconds Request latency.",
                f"# TYPE {p}http_request_duration_seconds histogram",
            ]
            lines += self.latency.render(f"{p}http_request_duration_seconds")
            lines += [
                f"# HELP {p}build_queue_length Table builds queued or running.",
                f"# TYPE {p}build_queue_length gauge",
                f"{p}build_queue_length {self.queue_length() if self.queue_length else 0}",
            ]
            lines += [
                f"# HELP {p}builds_total Finished table builds by outcome.",
                f"# TYPE {p}builds_total counter",
            ]
            for outcome in sorted({"ready", "failed", *self.builds}):
                lines.append(f'{p}builds_total{{outcome="{outcome}"}} {self.builds[outcome]}')
            lines += [
                f"# HELP {p}build_duration_seconds Table build time.",
                f"# TYPE {p}build_duration_seconds histogram",
            ]
            lines += self.build_seconds.render(f"{p}build_duration_seconds")
            lines += [
                f"# HELP {p}table_cache_hits_total Table requests answered from the store.",
                f"# TYPE {p}table_cache_hits_total counter",
                f"{p}table_cache_hits_total {self.cache_hits}",
                f"# HELP {p}table_cache_misses_total Table requests that needed a build.",
                f"# TYPE {p}table_cache_misses_total counter",
                f"{p}table_cache_misses_total {self.cache_misses}",
                f"# HELP {p}collisions_answered_total Collisions answered.",
                f"# TYPE {p}collisions_answered_total counter",
            ]
            for mode in sorted({"mean", "sample", *self.collisions}):
                lines.append(
                    f'{p}collisions_answered_total{{mode="{mode}"}} {_fmt(self.collisions[mode])}'
                )
        return "\n".join(lines) + "\n"
