"""Topography uploads analysed in a child process with a memory and a time limit.

:func:`analyze_upload` runs :func:`roughcharge.service.pipeline.topography_io.analyze_bytes`
in a process forked from a ``forkserver`` (which has the readers imported already, so a
task starts in milliseconds). The child's address space is capped at its starting size
plus ``memory_bytes`` (``RLIMIT_AS``), the parent waits at most ``timeout_s`` and kills it
after, and every byte the analysis took goes back to the system when the child exits: the
service's own memory does not grow with what an upload decompresses to.
"""

from __future__ import annotations

import multiprocessing
import resource
from multiprocessing.connection import Connection
from typing import Any

from roughcharge.core.exceptions import MissingExtraError, ParameterError, RoughChargeError
from roughcharge.service.pipeline.topography_io import UploadTooLargeError

_PRELOAD = [
    "roughcharge.core.ensemble",  # what the build pool preloads: the forkserver is shared
    "roughcharge.service.pipeline.topography_io",
    "SurfaceTopography.IO",
]
"""Imported once by the process's forkserver (a missing optional one is skipped); when the
build pool started it first, a worker imports the readers itself (slower, still bounded)."""


def _reason(exc: ParameterError) -> tuple[str, str, int | None]:
    """(parameter, reason without the ``parameter: `` prefix, index) of an error."""
    where = exc.parameter if exc.index is None else f"{exc.parameter}[{exc.index}]"
    return exc.parameter, exc.message.removeprefix(f"{where}: "), exc.index


def _vm_size_bytes() -> int:
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _child(conn: Connection, memory_bytes: int, args: tuple[Any, ...], kwargs: Any) -> None:
    """Body of the worker process: cap the address space, analyse, send the outcome."""
    limit = _vm_size_bytes() + memory_bytes
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from roughcharge.service.pipeline import topography_io

    outcome: tuple[str, Any]
    try:
        outcome = ("ok", topography_io.analyze_bytes(*args, **kwargs))
    except MemoryError:
        outcome = ("too_large", ("file", f"needs more than {memory_bytes >> 20} MiB to analyse"))
    except UploadTooLargeError as exc:
        outcome = ("too_large", _reason(exc))
    except ParameterError as exc:
        outcome = ("parameter", _reason(exc))
    except MissingExtraError as exc:
        outcome = ("missing_extra", (exc.feature, exc.extra, exc.package))
    except RoughChargeError as exc:
        outcome = ("topography", str(exc))
    except Exception as exc:  # a reader failing on a foreign file in an unforeseen way
        outcome = ("topography", f"file: cannot be analysed ({type(exc).__name__})")
    try:
        conn.send(outcome)
    except MemoryError:
        conn.send(("too_large", ("file", "result too large")))
    conn.close()


def _context() -> Any:
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


def analyze_upload(
    data: bytes,
    filename: str,
    spacing_m: float | None,
    *,
    memory_bytes: int,
    timeout_s: float,
    **kwargs: Any,
) -> dict[str, Any]:
    """:func:`~roughcharge.service.pipeline.topography_io.analyze_bytes` in a bounded child.

    Parameters
    ----------
    data, filename, spacing_m, **kwargs
        As :func:`~roughcharge.service.pipeline.topography_io.analyze_bytes`.
    memory_bytes : int
        Address space the child may add to its starting size (bytes).
    timeout_s : float
        Wall-clock limit (s); the child is killed after it.

    Raises
    ------
    UploadTooLargeError
        Beyond the size, point, memory or time limits (``parameter`` names the cause).
    ParameterError
        As the analysis raises them; its topography errors name ``file``.
    MissingExtraError
        The server lacks the ``topography`` extra an instrument file needs.
    """
    from roughcharge.service.pipeline import topography_io

    topography_io.check_upload(data, filename)  # cheap bounds before any process starts
    ctx = _context()
    receive, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(
        target=_child, args=(send, memory_bytes, (data, filename, spacing_m), kwargs), daemon=True
    )
    proc.start()
    send.close()
    try:
        if not receive.poll(timeout_s):
            if proc.is_alive():
                raise UploadTooLargeError("file", f"analysis took longer than {timeout_s:g} s")
            raise ParameterError(
                "file",
                f"cannot be analysed: the worker died (exit code {proc.exitcode}); "
                "the file is too large or malformed",
            )
        kind, payload = receive.recv()
    except EOFError:
        raise ParameterError("file", "cannot be analysed: the worker died") from None
    finally:
        receive.close()
        if proc.is_alive():
            proc.kill()
        proc.join(5)
    if kind == "ok":
        result: dict[str, Any] = payload
        return result
    if kind == "too_large":
        raise UploadTooLargeError(*payload)
    if kind == "parameter":
        raise ParameterError(*payload)
    if kind == "missing_extra":
        raise MissingExtraError(*payload)
    raise ParameterError("file", str(payload).removeprefix("file: "))
