"""Build a lookup table from a spec, using every core (issue 3, "Builder speed").

:func:`build_table` validates the spec, runs :func:`roughcharge.core.ensemble.build_ensemble` with
its
surface batches mapped over a process pool (one process per core by default) and wraps the
arrays in a :class:`roughcharge.service.pipeline.tablefile.Table` with identity, versions and
checksum.
Results are byte-identical for any number of workers: the core combines batches in surface
order.

The pool is created on first use and kept for later builds: ``fork`` when the process is
single-threaded (a CLI), else ``forkserver`` with ``roughcharge.core.ensemble`` preloaded (safe
inside a
multi-threaded server; new workers start in milliseconds). :func:`shutdown_pool` stops it.
Callers may pass their own ``map_batches`` (e.g. a Dask client's map) instead. As with any
``forkserver``/``spawn`` program, a script that builds from several threads needs the
``if __name__ == "__main__":`` guard (workers import the main module).
"""

from __future__ import annotations

import atexit
import math
import multiprocessing
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from importlib import metadata
from typing import Any

from roughcharge.core import MODEL_VERSION
from roughcharge.service.pipeline.spec import (
    Registry,
    SpecLimits,
    TableSpec,
    normalized_spec_json,
    spec_labels,
    to_ensemble_spec,
    validate_spec,
)
from roughcharge.service.pipeline.tablefile import FORMAT_VERSION, Table, identity_hash, make_table

__all__ = ["build_table", "pool_map_batches", "shutdown_pool", "table_versions"]

ProgressFn = Callable[[float, str], None]
MapBatches = Callable[[Callable[[tuple[int, int]], Any], list[tuple[int, int]]], Sequence[Any]]

_POOLS: dict[tuple[int, str], ProcessPoolExecutor] = {}
_POOL_LOCK = threading.Lock()


def table_versions() -> dict[str, str]:
    """Versions recorded in every table: model, file format and package."""
    try:
        package = metadata.version("roughcharge")
    except metadata.PackageNotFoundError:
        package = "unknown"
    return {
        "model_version": MODEL_VERSION,
        "format_version": FORMAT_VERSION,
        "roughcharge": package,
    }


def _foreign_threads() -> int:
    """Threads other than the main one and process pools' own helpers.

    A ``ProcessPoolExecutor`` runs a manager thread and a queue feeder thread; they are part
    of how a fork-based pool normally works (Python's default on Linux) and must not make a
    CLI look multi-threaded, else every build after the first would start a new pool.
    """
    n = 0
    for t in threading.enumerate():
        if t is threading.main_thread() or t.name == "QueueFeederThread":
            continue
        if type(t).__name__ == "_ExecutorManagerThread":
            continue
        n += 1
    return n


def _start_method() -> str:
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and _foreign_threads() == 0:
        return "fork"  # single-threaded (a CLI): fork is safe and fastest
    if "forkserver" in methods:
        return "forkserver"
    return "spawn"


def _get_pool(workers: int) -> ProcessPoolExecutor:
    """The shared pool of ``workers`` processes (one per start method; never torn down
    under a running build: a different size or method gets its own pool)."""
    method = _start_method()
    with _POOL_LOCK:
        pool = _POOLS.get((workers, method))
        if pool is None:
            # a fork pool replaces dead workers by forking again, unsafe once threads exist:
            # retire fork pools (their running tasks finish) whenever a new pool is made
            for key in [k for k in _POOLS if k[1] == "fork"]:
                _POOLS.pop(key).shutdown(wait=False)
            ctx = multiprocessing.get_context(method)
            if method == "forkserver":
                ctx.set_forkserver_preload(["roughcharge.core.ensemble"])
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
            _POOLS[(workers, method)] = pool
        return pool


def shutdown_pool() -> None:
    """Stop the builder's worker processes (they are restarted on the next build)."""
    with _POOL_LOCK:
        pools = list(_POOLS.values())
        _POOLS.clear()
    for pool in pools:
        pool.shutdown(wait=True, cancel_futures=True)


atexit.register(shutdown_pool)


def pool_map_batches(workers: int, progress: ProgressFn | None = None) -> MapBatches:
    """A ``map_batches`` running surface batches on ``workers`` processes.

    Reports ``progress(fraction, message)`` as batches finish (fraction < 1; the caller
    reports 1.0 after the reduction). A crashed worker raises :class:`BrokenProcessPool`
    and the pool is recreated on the next call.
    """

    def map_batches(
        fn: Callable[[tuple[int, int]], Any], batches: list[tuple[int, int]]
    ) -> list[Any]:
        pool = _get_pool(workers)
        futures: list[Future[Any]] = [pool.submit(fn, b) for b in batches]
        done_count = 0
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_EXCEPTION, timeout=0.25)
                for fut in done:
                    fut.result()  # re-raise a worker's error now
                if done:
                    done_count += len(done)
                    if progress is not None:
                        progress(
                            0.99 * done_count / len(futures),
                            f"{done_count}/{len(futures)} surface batches",
                        )
        except BaseException:
            for fut in pending:
                fut.cancel()
            if isinstance(_current_error(futures), BrokenProcessPool):
                shutdown_pool()
            raise
        return [f.result() for f in futures]

    return map_batches


def _current_error(futures: list[Future[Any]]) -> BaseException | None:
    for fut in futures:
        if fut.done() and not fut.cancelled():
            exc = fut.exception()
            if exc is not None:
                return exc
    return None


def default_batch_size(surfaces: int, workers: int, cap: int = 200) -> int:
    """Surfaces per batch: about four batches per worker, at most ``cap`` (vectorisation)."""
    return max(1, min(cap, math.ceil(surfaces / (4 * max(1, workers)))))


def build_table(
    spec: TableSpec | dict[str, Any],
    registry: Registry | None = None,
    *,
    progress: ProgressFn | None = None,
    workers: int | None = None,
    map_batches: MapBatches | None = None,
    batch_size: int | None = None,
    limits: SpecLimits | None = None,
) -> Table:
    """Build the table of a spec.

    Parameters
    ----------
    spec : TableSpec or dict
        The table spec (validated here against ``limits``).
    registry : Registry, optional
        User materials and roughness presets.
    progress : callable, optional
        ``progress(fraction, message)``, fraction in [0, 1].
    workers : int, optional
        Worker processes (default ``os.cpu_count()``; 1 runs in this process).
    map_batches : callable, optional
        Use this instead of the process pool (e.g. Dask); ``workers`` is then ignored.
    batch_size : int, optional
        Surfaces per batch (default :func:`default_batch_size`).
    limits : SpecLimits, optional
        Bounds for validation.

    Returns
    -------
    Table
        With ``table_id`` = identity of the normalised spec and model version.
    """
    reg = registry or Registry()
    parsed = validate_spec(spec, limits, reg)
    ensemble = to_ensemble_spec(parsed, reg)
    spec_json = normalized_spec_json(parsed, reg)
    tid = identity_hash(spec_json, MODEL_VERSION)
    n_workers = max(1, int(workers if workers is not None else (os.cpu_count() or 1)))
    mapper = map_batches
    if mapper is None and n_workers > 1 and parsed.model != "smooth":
        mapper = pool_map_batches(n_workers, progress)
    size = batch_size or default_batch_size(parsed.surfaces, n_workers)
    from roughcharge.core.ensemble import build_ensemble

    arrays = build_ensemble(ensemble, progress=progress, map_batches=mapper, batch_size=size)
    return make_table(arrays, spec_json, tid, table_versions(), spec_labels(parsed))
