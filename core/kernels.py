"""Optional compiled kernels (numba) for the hot loops of reconstruction and impact (issue 16).

Why numba, and why the results do not depend on it
--------------------------------------------------
The asperity placement (paper §2.2, :func:`roughcharge.core.reconstruction.reconstruct`) is a
sequential dart-throwing loop and the impact solve (:mod:`roughcharge.core.impact`) sums a few
dozen Hertz terms per surface hundreds of times; in numpy both are bound by the per-call
overhead of many small array operations. numba compiles them to loops from binary wheels
(Linux x86-64/aarch64, macOS, Windows; no compiler needed). It is an optional dependency (the
``fast`` extra): without it, or with ``ROUGHCHARGE_KERNELS=numpy``, the numpy code runs.

The kernels are written to give **the same bits** as the numpy code, so a table does not depend on
whether numba is installed (table ids hash only the spec and ``MODEL_VERSION``):

- they use only IEEE-754 correctly rounded operations (+, -, *, /, sqrt, comparisons) in the
  same order and precision as the numpy code (float32 where the numpy code uses float32);
  numba compiles without fast-math, so no reassociation and no fused multiply-add;
- every transcendental (cos, sin, pow, erf) stays in numpy/scipy, between kernel calls;
- sums over asperities run row after row, as :func:`roughcharge.core.contact._colsum` does.

``tests/test_kernels.py`` asserts bit equality of both paths.

Selection: ``ROUGHCHARGE_KERNELS`` = ``auto`` (default: numba when importable), ``numba``
(required: an error if it is missing) or ``numpy``. It is read at each call, so a process pool
inherits it from its parent.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import lru_cache
from typing import Any

KERNELS_ENV = "ROUGHCHARGE_KERNELS"
"""Environment variable selecting the kernels: ``auto``, ``numba`` or ``numpy``."""


def _mode() -> str:
    mode = os.environ.get(KERNELS_ENV, "auto").strip().lower() or "auto"
    if mode not in ("auto", "numba", "numpy"):
        raise ValueError(f"{KERNELS_ENV} must be auto, numba or numpy, got {mode!r}")
    return mode


@lru_cache(maxsize=1)
def _compiled() -> dict[str, Callable[..., Any]] | None:
    """The compiled kernels, or None when numba is not importable (compiled lazily, cached)."""
    try:
        from . import _numba_kernels as nk
    except (ImportError, RuntimeError, OSError):
        # no numba, or no writable place for its cache: the numpy code (same results)
        return None
    return {
        "place": nk.place_surfaces,
        "load_sums": nk.load_sums,
        "energy_sum": nk.energy_sum,
        "rows_below": nk.rows_below,
        "contact_terms": nk.contact_terms,
        "contact_sums": nk.contact_sums,
        "count_within": nk.count_within,
        "lowest_points": nk.lowest_points,
        "gather_geometry": nk.gather_geometry,
        "newton_update": nk.newton_update,
        "contact_time": nk.contact_time,
    }


def get(name: str) -> Callable[..., Any] | None:
    """The compiled kernel ``name``, or None when the numpy path is to run.

    Raises
    ------
    RuntimeError
        When ``ROUGHCHARGE_KERNELS=numba`` and numba is not installed.
    """
    mode = _mode()
    if mode == "numpy":
        return None
    kernels = _compiled()
    if kernels is None:
        if mode == "numba":
            raise RuntimeError(f"{KERNELS_ENV}=numba but numba is not installed (extra 'fast')")
        return None
    return kernels[name]


def backend() -> str:
    """Name of the kernels that run now: ``numba`` or ``numpy``."""
    return "numpy" if get("place") is None else "numba"
