"""Settings of the REST service (pydantic-settings; environment variables ``ROUGHCHARGE_*``).

Every field can be set by an environment variable with the prefix ``ROUGHCHARGE_``
(e.g. ``ROUGHCHARGE_API_KEY``, ``ROUGHCHARGE_PORT=9000``, ``ROUGHCHARGE_STORE=/data``) and,
for the common ones, by ``roughcharge serve`` flags (``--host --port --store --workers``).
The defaults are embedded: a newcomer starts the service with no configuration at all, on
loopback, with a local ``./store`` directory.

Security rule: without an API key the service must bind to a loopback address;
:func:`check_bind_security` refuses a public bind without a key unless ``insecure`` is set.
"""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path
from typing import Any

from pydantic import Field, SecretStr, ValidationError, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict
from roughcharge.core.exceptions import ParameterError

_LOOPBACK_NAMES = {"localhost", "localhost.localdomain", "ip6-localhost"}


def _default_workers() -> int:
    return max(1, os.cpu_count() or 1)


class Settings(BaseSettings):
    """Configuration of one service process.

    Parameters
    ----------
    host : str
        Interface to bind (default ``127.0.0.1``: loopback only).
    port : int
        TCP port (default 8000).
    store : pathlib.Path
        Directory of the table store and of user-defined materials/roughness presets.
    store_url : str, optional
        An fsspec URL (``s3://bucket/tables``, ``memory://name``; needs fsspec, which the
        ``distributed`` extra brings) used as the table store instead of the directory
        ``store``.
    api_key : pydantic.SecretStr, optional
        When set, every write (POST materials, roughness, tables, builds through
        ``/v1/charge``) needs ``Authorization: Bearer <key>``. Surrounding whitespace is
        removed; an empty or whitespace-only value is no key.
    insecure : bool
        Allow a non-loopback bind without an API key (not recommended).
    workers : int
        Build processes (a process pool shared by all table builds); 0 runs the surface
        batches in a thread of the service process (for tests and tiny machines).
    max_body_bytes : int
        Largest accepted request body in bytes (413 above). A binary
        (``application/octet-stream``) charge request may be larger: up to the size of an
        RCQ2 particle-particle batch of ``max_batch`` collisions with both charges (80 MB at
        the default ``max_batch``), so every batch the service answers fits.
    max_batch : int
        Most collisions in one charge request (422 above).
    charge_wait_s : float
        How long ``POST /v1/charge`` waits for a table build before answering 202.
    max_surfaces, max_n, max_cells, max_surface_cells : int, optional
        Override the table-spec limits of :class:`roughcharge.service.pipeline.spec.SpecLimits`
        (ensemble size,
        points per grid axis, grid cells, surfaces × cells); ``None`` keeps that class's
        defaults.
    max_queued_builds : int
        Most builds queued or running at once; a request for a new build beyond it is
        answered 429 with ``Retry-After``.
    max_queued_cost : int
        Most work queued or running, in surface-cells (surfaces × grid cells, the cost of
        one build reported as ``cost``); 429 beyond it.
    analyze_memory_bytes : int
        Memory (bytes) one ``POST /v1/roughness/analyze`` may use, in a child process that
        gives it back when done (413 above).
    analyze_timeout_s : float
        Wall-clock limit (s) of one analysis (413 above).
    max_concurrent_analyses : int
        Most analyses running at once (each may use ``analyze_memory_bytes``, so together
        they use at most this many times that); one more is answered 429 with
        ``Retry-After``.
    table_cache : int
        Number of loaded tables (and of their prepared interpolators and request
        coalescers, each in its own cache) kept in memory for queries.
    download_cache_bytes : int
        Bytes of rendered downloads (npz, json, csv, OpenFOAM archives) kept in memory.
    max_finished_jobs : int
        Finished builds remembered by the process (oldest forgotten first; queued and
        running builds are always kept).
    dask_scheduler : str, optional
        Address of a Dask scheduler; when set (and the ``distributed`` extra installed)
        surface batches are mapped on that cluster instead of the local process pool.
    enable_echo : bool
        Expose ``POST /v1/echo`` (returns the request body; used by ``benchmarks/service.py``
        as the raw-transfer reference).
    log_level : str
        uvicorn log level.
    header_timeout_s : float
        A connection that has not sent a complete request head this long after it opened (or
        after its previous request began) is closed (``roughcharge serve``): idle and
        half-open connections cannot pile up to the file-descriptor limit.
    body_timeout_s : float
        Longest wait (s) for the next piece of a request body; 408 after it.
    keep_alive_s : int
        Idle keep-alive connections are closed after this many seconds (uvicorn's
        ``timeout_keep_alive``).
    limit_concurrency : int, optional
        Most connections or requests at once; uvicorn answers 503 beyond it (``None``: no
        limit).
    """

    model_config = SettingsConfigDict(env_prefix="ROUGHCHARGE_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    store: Path = Path("./store")
    store_url: str | None = None
    api_key: SecretStr | None = None
    insecure: bool = False
    workers: int = Field(default_factory=_default_workers, ge=0, le=256)
    max_body_bytes: int = Field(default=64 * 1024 * 1024, ge=1024)
    max_batch: int = Field(default=2_000_000, ge=1)
    charge_wait_s: float = Field(default=10.0, ge=0.0, le=3600.0)
    max_surfaces: int | None = Field(default=None, ge=1)
    max_n: int | None = Field(default=None, ge=1)
    max_cells: int | None = Field(default=None, ge=1)
    max_surface_cells: int | None = Field(default=None, ge=1)
    max_queued_builds: int = Field(default=8, ge=1)
    max_queued_cost: int = Field(default=40_000_000, ge=1)
    analyze_memory_bytes: int = Field(default=1 << 30, ge=64 << 20)
    analyze_timeout_s: float = Field(default=60.0, gt=0.0, le=3600.0)
    max_concurrent_analyses: int = Field(default=2, ge=1, le=64)
    table_cache: int = Field(default=16, ge=1)
    download_cache_bytes: int = Field(default=256 * 1024 * 1024, ge=0)
    max_finished_jobs: int = Field(default=1024, ge=0)
    dask_scheduler: str | None = None
    enable_echo: bool = False
    log_level: str = "info"
    header_timeout_s: float = Field(default=10.0, gt=0.0, le=3600.0)
    body_timeout_s: float = Field(default=60.0, gt=0.0, le=3600.0)
    keep_alive_s: int = Field(default=5, ge=1, le=3600)
    limit_concurrency: int | None = Field(default=4096, ge=1)

    @field_validator("api_key")
    @classmethod
    def _empty_key_is_none(cls, v: SecretStr | None) -> SecretStr | None:
        if v is None:
            return None
        key = v.get_secret_value().strip()
        return SecretStr(key) if key else None

    def spec_limit_overrides(self) -> dict[str, int]:
        """The spec limits set in these settings (field name → value), ``None`` ones left out."""
        out: dict[str, int] = {}
        for name in ("max_surfaces", "max_n", "max_cells", "max_surface_cells"):
            value = getattr(self, name)
            if value is not None:
                out[name] = int(value)
        return out


def get_settings(**overrides: Any) -> Settings:
    """Build :class:`Settings` from the environment, then apply explicit ``overrides``.

    ``None`` overrides are ignored so that unset command-line flags keep the environment's
    or the default value.

    Raises
    ------
    roughcharge.core.exceptions.ParameterError
        Naming the first invalid setting.
    """
    given = {k: v for k, v in overrides.items() if v is not None}
    try:
        return Settings(**given)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err.get("loc", ())) or "settings"
        raise ParameterError(field, str(err.get("msg", "invalid"))) from None


def is_loopback(host: str) -> bool:
    """True when ``host`` is a loopback address or name (127.0.0.0/8, ::1, localhost)."""
    h = host.strip().strip("[]").lower()
    if h in _LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def check_bind_security(settings: Settings) -> None:
    """Refuse a non-loopback bind without an API key (unless ``insecure``).

    Raises
    ------
    roughcharge.core.exceptions.ParameterError
        For ``host``, with the remedy in the message.
    """
    if settings.api_key is None and not settings.insecure and not is_loopback(settings.host):
        raise ParameterError(
            "host",
            f"refusing to bind {settings.host!r} without an API key: set ROUGHCHARGE_API_KEY "
            "(or --api-key-env VAR), bind 127.0.0.1, or pass --insecure",
        )
