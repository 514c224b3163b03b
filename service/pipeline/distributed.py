"""Table builds on a Dask cluster.

:func:`dask_map_batches` turns a scheduler address (``tcp://scheduler:8786``) or an existing
:class:`distributed.Client` into the ``map_batches(fn, batches)`` hook of
:func:`roughcharge.core.ensemble.build_ensemble` (and of
:func:`roughcharge.service.pipeline.builder.build_table` and
:class:`roughcharge.service.api.jobs.BuildManager`). Each surface batch ``(start, stop)`` becomes
one Dask
task running the picklable :func:`roughcharge.core.ensemble.batch_runner`; results are gathered **in
batch order**, so the table is byte-identical to a local build of the same spec and seed
(the core reduces batches in surface order; docs/model.md §7).

Dask is imported lazily: without the ``distributed`` extra (``pip install
'roughcharge[distributed]'``) the first use raises
:class:`roughcharge.core.exceptions.MissingExtraError`. The workers need the same ``roughcharge``
version installed (the compose file runs them from the service image).

Configuration: setting ``dask_scheduler`` (environment ``ROUGHCHARGE_DASK_SCHEDULER``), the
``--dask-scheduler`` flag of ``roughcharge serve`` and ``roughcharge build-table``.
"""

from __future__ import annotations

import re
import threading
import uuid
from collections.abc import Callable, Sequence
from typing import Any

from roughcharge.core.exceptions import MissingExtraError, ParameterError

__all__ = ["DaskMapBatches", "check_scheduler_address", "dask_map_batches"]

ProgressFn = Callable[[float, str], None]

_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss|ucx|inproc)://)?[^\s/]+(?::\d{1,5})?$")


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise MissingExtraError("Dask builds", "distributed", "dask[distributed]") from None
    return distributed


def check_scheduler_address(address: str, parameter: str = "dask_scheduler") -> str:
    """Validate the form of a scheduler address (``[tcp://]host[:port]``).

    Parameters
    ----------
    address : str
        E.g. ``tcp://scheduler:8786`` or ``10.0.0.5:8786``.
    parameter : str
        Name reported in the error (setting or flag).

    Returns
    -------
    str
        The address, stripped of surrounding white space.

    Raises
    ------
    roughcharge.core.exceptions.ParameterError
        For an empty or malformed address.
    """
    text = str(address).strip()
    if not text or not _ADDRESS.match(text):
        raise ParameterError(
            parameter, f"not a Dask scheduler address: {address!r} (expected tcp://host:port)"
        )
    return text


class DaskMapBatches:
    """``map_batches(fn, batches, progress=None)`` running each batch as one Dask task.

    Parameters
    ----------
    address_or_client : str or distributed.Client
        Scheduler address (a client is connected on first use, owned and closed by
        :meth:`close`) or a connected client (borrowed, never closed here).
    progress : callable, optional
        Default ``progress(fraction, message)`` reported as batches finish, with fraction
        in [0, 0.99] (the caller reports 1.0 after the reduction).
    connect_timeout_s : float, optional
        Time allowed to reach the scheduler (s); default: Dask's
        ``distributed.comm.timeouts.connect`` (30 s; environment
        ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT``).
    parameter : str
        Name of the setting or flag reported in errors (default ``dask_scheduler``).

    Notes
    -----
    Every call submits fresh tasks (keys ``roughcharge-batch-<uuid>-<i>``: nothing is
    reused from an earlier computation) and gathers them in submission order. On the first failed
    batch the remaining tasks are cancelled and the batch's exception is raised.
    """

    reports_progress = True
    """Marker for :class:`roughcharge.service.api.jobs.BuildManager`: ``__call__`` accepts
    ``progress=``."""

    def __init__(
        self,
        address_or_client: Any,
        *,
        progress: ProgressFn | None = None,
        connect_timeout_s: float | None = None,
        parameter: str = "dask_scheduler",
    ) -> None:
        self.parameter = parameter
        if isinstance(address_or_client, str):
            self.address: str | None = check_scheduler_address(address_or_client, parameter)
            self._client: Any = None
            self._owned = True
        else:
            if not hasattr(address_or_client, "map") or not hasattr(address_or_client, "gather"):
                raise ParameterError(
                    parameter, "expected a scheduler address or a distributed.Client"
                )
            self.address = getattr(getattr(address_or_client, "scheduler", None), "address", None)
            self._client = address_or_client
            self._owned = False
        self.progress = progress
        self.connect_timeout_s = None if connect_timeout_s is None else float(connect_timeout_s)
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return f"DaskMapBatches({self.address!r})"

    @property
    def client(self) -> Any:
        """The :class:`distributed.Client` (connected on first access).

        Raises
        ------
        roughcharge.core.exceptions.MissingExtraError
            Without the ``distributed`` extra.
        roughcharge.core.exceptions.ParameterError
            For :attr:`parameter` when the scheduler cannot be reached in time.
        """
        with self._lock:
            if self._client is None:
                distributed = _import_distributed()
                options: dict[str, Any] = {"set_as_default": False}
                if self.connect_timeout_s is not None:
                    options["timeout"] = self.connect_timeout_s
                try:
                    self._client = distributed.Client(self.address, **options)
                except (OSError, TimeoutError, ValueError) as exc:
                    raise ParameterError(
                        self.parameter,
                        f"cannot reach the Dask scheduler {self.address}: "
                        f"{type(exc).__name__}: {exc}",
                    ) from None
            return self._client

    def total_threads(self) -> int:
        """Worker threads on the cluster now (at least 1): a batch-size hint."""
        try:
            counts = self.client.nthreads()
        except (OSError, TimeoutError):
            return 1
        return max(1, sum(int(n) for n in counts.values()))

    def __call__(
        self,
        fn: Callable[[Any], Any],
        batches: Sequence[Any],
        progress: ProgressFn | None = None,
    ) -> list[Any]:
        """Run ``fn(batch)`` for every batch on the cluster; results in batch order.

        Parameters
        ----------
        fn : callable
            Picklable ``fn(batch) -> result`` (e.g. :func:`roughcharge.core.ensemble.batch_runner`).
        batches : sequence
            The arguments, one task each (e.g. ``(start, stop)`` surface ranges).
        progress : callable, optional
            Overrides the default progress callback for this call; it may raise (e.g. to
            cancel a build), which cancels the outstanding tasks.

        Returns
        -------
        list
            ``[fn(b) for b in batches]``, computed on the workers.
        """
        items = list(batches)
        if not items:
            return []
        report = progress if progress is not None else self.progress
        distributed = _import_distributed()
        client = self.client
        run_id = uuid.uuid4().hex
        keys = [f"roughcharge-batch-{run_id}-{i}" for i in range(len(items))]
        futures = client.map(fn, items, key=keys)
        total = len(futures)
        try:
            done = 0
            for fut in distributed.as_completed(futures, loop=client.loop):
                if fut.status == "error":
                    fut.result()  # raises the batch's own exception
                done += 1
                if report is not None:
                    report(0.99 * done / total, f"{done}/{total} surface batches (dask)")
            results: list[Any] = client.gather(futures)
        except BaseException:
            client.cancel(futures)
            raise
        return results

    def close(self) -> None:
        """Close the client if this object opened it (a borrowed client stays open)."""
        with self._lock:
            if self._owned and self._client is not None:
                self._client.close()
                self._client = None


def dask_map_batches(
    address_or_client: Any,
    *,
    progress: ProgressFn | None = None,
    connect_timeout_s: float | None = None,
    parameter: str = "dask_scheduler",
) -> DaskMapBatches:
    """A ``map_batches`` for :func:`roughcharge.core.ensemble.build_ensemble` that runs on Dask.

    Parameters
    ----------
    address_or_client : str or distributed.Client
        Scheduler address (``tcp://host:8786``) or a connected client.
    progress : callable, optional
        ``progress(fraction, message)`` as batches complete.
    connect_timeout_s : float, optional
        Time allowed to reach the scheduler (s); default: Dask's configured connect timeout.
    parameter : str
        Name of the setting or flag reported in errors.

    Returns
    -------
    DaskMapBatches
        Callable ``(fn, batches) -> list``; connects lazily on first use.

    Raises
    ------
    roughcharge.core.exceptions.MissingExtraError
        Without the ``distributed`` extra (raised here, before any build starts).
    roughcharge.core.exceptions.ParameterError
        For a malformed address.

    Examples
    --------
    >>> from roughcharge.service.pipeline.builder import build_table                     # doctest:
    +SKIP
    >>> mapper = dask_map_batches("tcp://scheduler:8786")            # doctest: +SKIP
    >>> table = build_table(spec, map_batches=mapper)                # doctest: +SKIP
    """
    _import_distributed()
    return DaskMapBatches(
        address_or_client,
        progress=progress,
        connect_timeout_s=connect_timeout_s,
        parameter=parameter,
    )
