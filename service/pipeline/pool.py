"""The one process pool of surface batches, used by the CLI builder and the service's builds.

:class:`BatchPool` maps :func:`roughcharge.core.ensemble.simulate_batch`-style work onto a
:class:`concurrent.futures.ProcessPoolExecutor` with a single start method everywhere:
``forkserver`` on POSIX (safe inside a multi-threaded server; ``roughcharge.core.ensemble``
and the compiled kernels are preloaded, :mod:`._pool_preload`, so new workers start in
milliseconds), ``spawn`` elsewhere. As with any
``forkserver``/``spawn`` program, a script that builds needs the
``if __name__ == "__main__":`` guard (workers import the main module).

Workers watch the process that created the pool and exit as soon as it is gone, so a
``kill -9`` of a server (or of a CLI) leaves no orphans computing. A worker that dies
(killed, out of memory) fails the current map with :class:`BuildWorkerDied`; the pool is
replaced on the next map. A ``cancelled()`` callback, polled while waiting, aborts a map
with :class:`BuildCancelled` (used by the service on shutdown).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

__all__ = ["START_METHOD", "BatchPool", "BuildCancelled", "BuildWorkerDied", "start_server"]

START_METHOD = (
    "forkserver"
    if sys.platform != "win32" and "forkserver" in multiprocessing.get_all_start_methods()
    else "spawn"
)
"""The start method of every batch pool."""

_POLL_S = 0.2
"""How often a waiting map checks ``cancelled()``."""


PRELOAD = ["roughcharge.service.pipeline._pool_preload"]
"""Modules the fork server imports once for all its workers (:mod:`._pool_preload`)."""


def _context() -> Any:
    """The multiprocessing context of every pool (the fork server's preload set)."""
    ctx = multiprocessing.get_context(START_METHOD)
    if START_METHOD == "forkserver":
        ctx.set_forkserver_preload(PRELOAD)
    return ctx


def start_server() -> None:
    """Start the fork server now, without waiting for it (POSIX; a no-op under ``spawn``).

    It imports the physics and the compiled kernels (:data:`PRELOAD`) while the caller goes on
    (the CLI imports, validates and hashes its spec meanwhile); the first pool's workers are
    forked from it. Without this the server starts at the first worker, and the build waits
    for its imports.
    """
    if START_METHOD != "forkserver":
        return
    _context()
    from multiprocessing import forkserver

    forkserver.ensure_running()


class BuildCancelled(Exception):
    """Raised inside a build when its owner (the service) shuts down."""


class BuildWorkerDied(RuntimeError):
    """A pool worker died during a map (the build fails; the pool is replaced)."""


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


def _watch_owner(owner_pid: int) -> None:
    """Pool-worker initializer: exit as soon as the owning process is gone.

    Watching ``getppid()`` is not enough: under ``forkserver`` the parent is the fork
    server, which itself only exits once every worker has (the workers hold its "alive"
    pipe), so after a ``kill -9`` of the owner both would wait on each other forever.
    The worker therefore polls the owner's pid directly (and its own parent).
    """
    parent_pid = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid or not _process_alive(owner_pid):
                os._exit(0)

    threading.Thread(target=watch, name="roughcharge-owner-watch", daemon=True).start()


class BatchPool:
    """A lazily started process pool of ``workers`` processes (thread-safe).

    Parameters
    ----------
    workers : int
        Number of worker processes (>= 1).
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"a batch pool needs at least one worker, got {workers}")
        self.workers = int(workers)
        self._executor: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return f"BatchPool(workers={self.workers}, start_method={START_METHOD!r})"

    def _get(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._executor is None:
                ctx = _context()
                self._executor = ProcessPoolExecutor(
                    max_workers=self.workers,
                    mp_context=ctx,
                    initializer=_watch_owner,
                    initargs=(os.getpid(),),
                )
            return self._executor

    def _discard(self, executor: ProcessPoolExecutor) -> None:
        """Forget a broken executor so that the next map starts a fresh one."""
        with self._lock:
            if self._executor is executor:
                self._executor = None
        executor.shutdown(wait=False, cancel_futures=True)

    def map(
        self,
        fn: Callable[[Any], Any],
        batches: Sequence[Any],
        *,
        progress: Callable[[int, int], None] | None = None,
        cancelled: Callable[[], bool] | None = None,
    ) -> list[Any]:
        """``[fn(b) for b in batches]`` on the worker processes, in batch order.

        Parameters
        ----------
        fn : callable
            A picklable function of one batch.
        batches : sequence
            The batches (picklable).
        progress : callable, optional
            ``progress(done, total)`` each time batches complete.
        cancelled : callable, optional
            Polled while waiting; when it returns True the map stops with
            :class:`BuildCancelled` (pending batches are cancelled).

        Raises
        ------
        BuildWorkerDied
            A worker process died; the pool is replaced on the next call.
        BuildCancelled
            ``cancelled()`` returned True.
        """
        executor = self._get()
        try:
            futures: list[Future[Any]] = [executor.submit(fn, b) for b in batches]
        except BrokenProcessPool:
            self._discard(executor)
            raise BuildWorkerDied("the build pool was broken; try again") from None
        pending = set(futures)
        total = len(futures)
        try:
            while pending:
                if cancelled is not None and cancelled():
                    raise BuildCancelled("service shutting down")
                done, pending = wait(pending, timeout=_POLL_S, return_when=FIRST_EXCEPTION)
                for fut in done:
                    fut.result()  # re-raise a worker's error now
                if done and progress is not None:
                    progress(total - len(pending), total)
        except BrokenProcessPool:
            self._discard(executor)
            raise BuildWorkerDied(
                "a build worker process died (killed or out of memory); the pool "
                "was restarted, request the table again"
            ) from None
        finally:
            for fut in pending:
                fut.cancel()
        return [f.result() for f in futures]

    def close(self, wait: bool = False) -> None:
        """Stop the workers (a later :meth:`map` starts new ones)."""
        with self._lock:
            executor, self._executor = self._executor, None
        if executor is not None:
            executor.shutdown(wait=wait, cancel_futures=True)
