"""Single-flight table build manager of the REST service.

One :class:`BuildManager` per app. ``submit(spec, registry)`` returns the job of the table's
id: an existing one when the same table is already queued or building (identical
concurrent requests share one build), a ``ready`` answer when the store holds it, or a new
job otherwise.

Where the work runs
-------------------
Each build is coordinated by a thread of the service process (never the event loop). The
surface batches of the ensemble — all the heavy numerics — are mapped onto one
:class:`concurrent.futures.ProcessPoolExecutor` (``forkserver`` context on POSIX,
``spawn`` elsewhere) shared by all builds, through the ``map_batches`` hook of
:func:`roughcharge.core.ensemble.build_ensemble` (a Dask mapper can be passed instead). Progress
arrives through the builder's callback in the coordinating thread, so the app reads it
directly. With ``workers=0`` the batches run in the coordinating thread (tests).

Crash safety
------------
A build holds the store's per-id ``build_lock`` (``fcntl.flock``: released by the kernel
when a process dies, shared by several replicas on one volume) and publishes its table
with the store's atomic ``put`` (temporary file, fsync, rename). A build killed at any
point leaves no ``<id>.npz``; the next request builds it again. Pool workers watch their
parent and exit when it disappears (``kill -9`` of the server leaves no orphans computing).
"""

from __future__ import annotations

import functools
import logging
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FuturesTimeout
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from roughcharge.service.api.metrics import Metrics

log = logging.getLogger("roughcharge.jobs")


def _log_progress(job: Job, progress: float) -> None:
    """Set a job's progress and log each 10 % step (the terminal side of build progress)."""
    before = int(job.progress * 10)
    job.progress = progress
    if int(progress * 10) > before:
        log.info("table %s: %3.0f %% %s", job.id, 100 * progress, job.message)


MapBatches = Callable[[Callable[..., Any], Sequence[Any]], list[Any]]
"""``map_batches(fn, batches) -> results`` as :func:`roughcharge.core.ensemble.build_ensemble`
expects."""

STATES = ("queued", "building", "ready", "failed")


class BuildCancelled(Exception):
    """Raised inside a build when the manager shuts down."""


class BuildWorkerDied(RuntimeError):
    """A pool worker died during a build (the build fails; the pool is replaced)."""


@dataclass
class Job:
    """State of one table build.

    Attributes
    ----------
    id : str
        Table id.
    status : {"queued", "building", "ready", "failed"}
        Current state.
    progress : float
        Fraction done, 0..1.
    message : str
        Last progress message of the builder.
    error : str or None
        Reason of a failure.
    created, started, finished : float or None
        Wall-clock times (s since the epoch).
    build_seconds : float or None
        Duration of a successful build (s).
    """

    id: str
    status: str = "queued"
    progress: float = 0.0
    message: str = ""
    error: str | None = None
    created: float = field(default_factory=time.time)
    started: float | None = None
    finished: float | None = None
    build_seconds: float | None = None
    done: threading.Event = field(default_factory=threading.Event, repr=False)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready view (``id``, ``status``, ``progress``, ``message``, times, ``error``)."""
        out: dict[str, Any] = {
            "id": self.id,
            "status": self.status,
            "progress": round(float(self.progress), 6),
            "message": self.message,
            "created": self.created,
            "started": self.started,
            "finished": self.finished,
            "build_seconds": self.build_seconds,
        }
        if self.error is not None:
            out["error"] = self.error
        return out


def _process_alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, killed but not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _watch_parent(server_pid: int) -> None:
    """Pool-worker initializer: exit as soon as the server process is gone.

    Watching ``getppid()`` is not enough: under ``forkserver`` the parent is the fork
    server, which itself only exits once every worker has (the workers hold its "alive"
    pipe), so after a ``kill -9`` of the server both would wait on each other forever.
    The worker therefore polls the server's pid directly (and its own parent).
    """
    parent_pid = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid or not _process_alive(server_pid):
                os._exit(0)

    threading.Thread(target=watch, name="roughcharge-parent-watch", daemon=True).start()


def _mp_context() -> multiprocessing.context.BaseContext:
    if sys.platform != "win32" and "forkserver" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("forkserver")
    return multiprocessing.get_context("spawn")


class BuildManager:
    """Queue, run and track table builds; one build per table id at a time.

    Parameters
    ----------
    store : roughcharge.service.pipeline.store.TableStore
        Where finished tables are published (atomically) and looked up.
    workers : int
        Processes of the batch pool; 0 runs batches in the coordinating thread.
    metrics : roughcharge.service.api.metrics.Metrics, optional
        Receives build outcomes and durations.
    map_batches : callable, optional
        Replaces the process pool (e.g. a Dask mapper); ``map_batches(fn, batches)``.
    concurrent_builds : int
        Builds coordinated at the same time (their batches share the pool).
    """

    def __init__(
        self,
        store: Any,
        *,
        workers: int,
        metrics: Metrics | None = None,
        map_batches: MapBatches | None = None,
        concurrent_builds: int = 2,
    ) -> None:
        self.store = store
        self.workers = workers
        self.metrics = metrics
        self._external_map = map_batches
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._threads = ThreadPoolExecutor(
            max_workers=max(1, concurrent_builds), thread_name_prefix="roughcharge-build"
        )
        self._pool: ProcessPoolExecutor | None = None
        self._pool_lock = threading.Lock()

    # -- pool --------------------------------------------------------------------------

    def _get_pool(self) -> ProcessPoolExecutor:
        with self._pool_lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(
                    max_workers=self.workers,
                    mp_context=_mp_context(),
                    initializer=_watch_parent,
                    initargs=(os.getpid(),),
                )
            return self._pool

    def map_batches(
        self, fn: Callable[..., Any], batches: Sequence[Any], job: Job | None = None
    ) -> list[Any]:
        """Map surface batches: external mapper, the process pool, or inline (workers=0).

        With ``job``, its progress advances as batches complete (the reduction after the
        last batch is the remaining 5 %).
        """
        if self._closed.is_set():
            raise BuildCancelled("service shutting down")
        if self._external_map is not None:
            if job is not None and getattr(self._external_map, "reports_progress", False):
                return self._external_map(
                    fn,
                    batches,  # type: ignore[call-arg]
                    progress=self._batch_progress(job),
                )
            return self._external_map(fn, batches)
        n = max(1, len(batches))
        results: list[Any] = []
        if self.workers <= 0 or len(batches) <= 1:
            for i, b in enumerate(batches):
                if self._closed.is_set():
                    raise BuildCancelled("service shutting down")
                results.append(fn(b))
                if job is not None:
                    _log_progress(job, max(job.progress, 0.95 * (i + 1) / n))
            return results
        pool = self._get_pool()
        try:
            futures = [pool.submit(fn, b) for b in batches]
        except BrokenProcessPool:
            self._discard_pool(pool)
            raise BuildWorkerDied("the build pool was broken; try again") from None
        try:
            for i, f in enumerate(futures):
                while True:
                    try:
                        results.append(f.result(timeout=0.2))
                        break
                    except FuturesTimeout:
                        if self._closed.is_set():
                            raise BuildCancelled("service shutting down") from None
                    except BrokenProcessPool:
                        self._discard_pool(pool)
                        raise BuildWorkerDied(
                            "a build worker process died (killed or out of memory); the pool "
                            "was restarted, request the table again"
                        ) from None
                if job is not None:
                    _log_progress(job, max(job.progress, 0.95 * (i + 1) / n))
        finally:
            for f in futures:
                f.cancel()
        return results

    def _record(self, job: Job) -> None:
        """Keep the build's duration next to the table (the table file itself is
        deterministic, so it cannot hold a timing); best effort."""
        try:
            self.store.put_json(
                "builds",
                job.id,
                {
                    "build_seconds": job.build_seconds,
                    "started": job.started,
                    "finished": time.time(),
                },
            )
        except Exception as exc:  # a metadata write must not fail the build
            log.warning("could not record build metadata of %s: %s", job.id, exc)

    def _discard_pool(self, pool: ProcessPoolExecutor) -> None:
        """Forget a broken pool so that the next build starts a fresh one."""
        with self._pool_lock:
            if self._pool is pool:
                self._pool = None
        pool.shutdown(wait=False, cancel_futures=True)

    # -- jobs --------------------------------------------------------------------------

    def get(self, table_id: str) -> Job | None:
        """The job of ``table_id`` in this process, if any."""
        with self._lock:
            return self._jobs.get(table_id)

    def queue_length(self) -> int:
        """Builds queued or running."""
        with self._lock:
            return sum(1 for j in self._jobs.values() if j.status in ("queued", "building"))

    def jobs(self) -> Iterable[Job]:
        """Snapshot of all jobs known to this process."""
        with self._lock:
            return list(self._jobs.values())

    def submit(
        self, table_id: str, build: Callable[[Callable[[float, str], None], MapBatches], Any]
    ) -> tuple[Job, bool]:
        """Start (or join) the build of ``table_id``.

        Parameters
        ----------
        table_id : str
            Identity of the table.
        build : callable
            ``build(progress, map_batches) -> Table``; called in a build thread.

        Returns
        -------
        (Job, bool)
            The job and whether this call created it (False: joined a running build, or
            the table is already in the store and the job is ``ready``).
        """
        with self._lock:
            job = self._jobs.get(table_id)
            if job is not None and job.status in ("queued", "building"):
                return job, False
            if self.store.exists(table_id):
                if job is None or job.status != "ready":
                    job = Job(id=table_id, status="ready", progress=1.0, message="cached")
                    job.done.set()
                    self._jobs[table_id] = job
                return job, False
            if self._closed.is_set():
                raise BuildCancelled("service shutting down")
            job = Job(id=table_id)
            self._jobs[table_id] = job
        fut: Future[None] = self._threads.submit(self._run, job, build)
        fut.add_done_callback(lambda f: f.exception())  # errors are recorded on the job
        return job, True

    def _batch_progress(self, job: Job) -> Callable[[float, str], None]:
        """Progress of an external mapper's batches (0..0.95 of the job; cancels on close)."""

        def progress(fraction: float, message: str = "") -> None:
            if self._closed.is_set():
                raise BuildCancelled("service shutting down")
            _log_progress(job, max(job.progress, 0.95 * min(1.0, float(fraction))))
            job.message = str(message)

        return progress

    def _progress(self, job: Job) -> Callable[[float, str], None]:
        def progress(fraction: float, message: str = "") -> None:
            if self._closed.is_set():
                raise BuildCancelled("service shutting down")
            _log_progress(job, min(1.0, max(job.progress, float(fraction))))
            job.message = str(message)

        return progress

    def _run(
        self, job: Job, build: Callable[[Callable[[float, str], None], MapBatches], Any]
    ) -> None:
        t0 = time.perf_counter()
        try:
            with self.store.build_lock(job.id):
                if self._closed.is_set():
                    raise BuildCancelled("service shutting down")
                if self.store.exists(job.id) and self.store.get(job.id) is not None:
                    job.message = "built by another process"
                else:
                    job.status = "building"
                    job.started = time.time()
                    log.info("building table %s", job.id)
                    table = build(self._progress(job), functools.partial(self.map_batches, job=job))
                    self.store.put(table)
                    job.build_seconds = time.perf_counter() - t0
                    self._record(job)
                    log.info("table %s ready: built in %.1f s", job.id, job.build_seconds)
            job.progress = 1.0
            job.status = "ready"
            if self.metrics is not None:
                self.metrics.observe_build("ready", time.perf_counter() - t0)
        except BaseException as exc:  # recorded, never raised into the app
            job.status = "failed"
            job.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            log.warning("build of table %s failed: %s", job.id, job.error)
            if self.metrics is not None:
                self.metrics.observe_build("failed", time.perf_counter() - t0)
        finally:
            job.finished = time.time()
            job.done.set()

    def wait(self, table_id: str, timeout_s: float) -> Job | None:
        """Block (in a thread) up to ``timeout_s`` for the job of ``table_id`` to finish."""
        job = self.get(table_id)
        if job is not None:
            job.done.wait(max(0.0, timeout_s))
        return job

    def close(self) -> None:
        """Stop accepting builds, abort running ones at their next progress report; stop
        the pool."""
        self._closed.set()
        self._threads.shutdown(wait=False, cancel_futures=True)
        with self._pool_lock:
            if self._pool is not None:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
