"""FastAPI dependencies (``Annotated`` aliases) and the per-app service state.

The state lives on ``app.state.rc`` (created by :func:`roughcharge.service.api.app.create_app`);
nothing is
global at import time, so several apps (tests, replicas) can live in one process.
"""

from __future__ import annotations

import hmac
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from roughcharge.service.api.jobs import BuildManager
from roughcharge.service.api.metrics import Metrics
from roughcharge.service.api.settings import Settings


class LRU:
    """A small thread-safe least-recently-used cache."""

    def __init__(self, size: int) -> None:
        self.size = max(1, size)
        self._data: OrderedDict[Any, Any] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Any) -> Any:
        """The cached value or None."""
        with self._lock:
            value = self._data.get(key)
            if value is not None:
                self._data.move_to_end(key)
            return value

    def put(self, key: Any, value: Any) -> None:
        """Insert, evicting the least recently used entry beyond ``size``."""
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.size:
                self._data.popitem(last=False)

    def pop(self, key: Any) -> None:
        """Forget ``key``."""
        with self._lock:
            self._data.pop(key, None)


NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,63}$"
"""Names of user materials and roughness presets."""

REGISTRY_TTL_S = 2.0
"""Seconds a loaded registry is reused before the store is read again."""


@dataclass
class ServiceState:
    """Everything the routes share within one app.

    Attributes
    ----------
    settings : Settings
        The app's configuration.
    store : roughcharge.service.pipeline.store.TableStore
        Tables and user-defined materials/presets.
    limits : roughcharge.service.pipeline.spec.SpecLimits
        Table-spec limits (ensemble size, grid size, ranges).
    builds : BuildManager
        Single-flight builds.
    metrics : Metrics
        Counters for ``/metrics``.
    tables : LRU
        Loaded (checksum-verified) tables by id, for queries.
    exports : LRU
        Rendered downloads by (id, format, archive).
    specs : dict
        Normalised spec JSON of tables submitted to this process, by id.
    """

    settings: Settings
    store: Any
    limits: Any
    builds: BuildManager
    metrics: Metrics
    tables: LRU
    exports: LRU
    specs: dict[str, str] = field(default_factory=dict)
    _registry: Any = None
    _registry_lock: threading.Lock = field(default_factory=threading.Lock)
    _registry_loaded: float = 0.0

    def registry(self) -> Any:
        """The :class:`roughcharge.service.pipeline.spec.Registry` of user-defined materials and
        presets.

        Cached for ``REGISTRY_TTL_S`` so that entries posted to another replica sharing the
        store are seen within that time; a POST to this process invalidates it at once.
        """
        with self._registry_lock:
            now = time.monotonic()
            if self._registry is None or now - self._registry_loaded > REGISTRY_TTL_S:
                self._registry = load_registry(self.store)
                self._registry_loaded = now
            return self._registry

    def invalidate_registry(self) -> None:
        """Forget the cached registry (after a POST of a material or preset)."""
        with self._registry_lock:
            self._registry = None

    def prepared(self, table: Any) -> Any:
        """:class:`roughcharge.core.interpolation.PreparedTable` of a loaded table (cached by
        id)."""
        from roughcharge.core.interpolation import PreparedTable

        key = ("prepared", table.table_id)
        prepared = self.exports.get(key)
        if prepared is None:
            prepared = PreparedTable(table.arrays)
            self.exports.put(key, prepared)
        return prepared

    def load_table(self, table_id: str) -> Any:
        """The ready table ``table_id`` (memory cache, then the checksum-verified store) or None."""
        table = self.tables.get(table_id)
        if table is None:
            table = self.store.get(table_id)
            if table is not None:
                self.tables.put(table_id, table)
        return table


def load_registry(store: Any) -> Any:
    """The :class:`roughcharge.service.pipeline.spec.Registry` of the materials and presets
    persisted in ``store``.

    Entries that no longer validate (e.g. written by another version) are skipped with a
    warning rather than breaking every spec.
    """
    import logging

    from roughcharge.core.exceptions import RoughChargeError
    from roughcharge.service.pipeline.spec import Registry

    registry = Registry()
    for kind, add in (("materials", registry.add_material), ("roughness", registry.add_roughness)):
        for name in store.list_json(kind):
            data = store.get_json(kind, name)
            if not isinstance(data, dict):
                continue
            try:
                add(name, data)
            except (RoughChargeError, TypeError, ValueError) as exc:
                logging.getLogger("roughcharge.service").warning(
                    "skipping stored %s %r: %s", kind, name, exc
                )
    return registry


async def get_state(request: Request) -> ServiceState:
    """The :class:`ServiceState` of the app serving ``request`` (async: no thread hop)."""
    state: ServiceState = request.app.state.rc
    return state


StateDep = Annotated[ServiceState, Depends(get_state)]

_bearer = HTTPBearer(auto_error=False, description="API key (only when the service has one)")


async def require_write_key(
    state: StateDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Check ``Authorization: Bearer <key>`` when an API key is configured (constant time).

    Raises
    ------
    fastapi.HTTPException
        401 with ``WWW-Authenticate: Bearer`` when the key is missing or wrong.
    """
    check_write_key(state, credentials.credentials if credentials is not None else None)


def check_write_key(state: ServiceState, token: str | None) -> None:
    """Raise 401 unless ``token`` matches the configured key (no key configured: open)."""
    key = state.settings.api_key
    if key is None:
        return
    ok = token is not None and hmac.compare_digest(
        token.encode("utf-8"), key.get_secret_value().encode("utf-8")
    )
    if not ok:
        raise HTTPException(
            status_code=401,
            detail="this write needs 'Authorization: Bearer <API key>'",
            headers={"WWW-Authenticate": "Bearer"},
        )


def bearer_token(request: Request) -> str | None:
    """The bearer token of ``request``'s ``Authorization`` header, if any."""
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    if scheme.lower() != "bearer" or not token:
        return None
    return token.strip()


WriteAuth = Annotated[None, Depends(require_write_key)]
