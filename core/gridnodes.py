"""Log-spaced grid nodes with the same bits on every CPU.

A table spec may give an axis as ``{min, max, n}``. Its nodes are the ones
:func:`numpy.geomspace` defines — ``10**linspace(log10(min), log10(max), n)`` with both ends
set exactly — but numpy evaluates ``log10`` and ``10**x`` with CPU-specific SIMD code
(AVX-512 machines take other paths than AVX2 ones), so the last bits of the nodes would
depend on the machine that builds the table. :func:`log_nodes` follows numpy's algorithm step
by step with correctly rounded ``log10`` and ``10**x`` (computed in :mod:`decimal`, which is
integer arithmetic and machine-independent) and IEEE-754 double arithmetic for the linear
spacing (basic operations are exactly rounded everywhere). On CPUs whose libm and numpy paths
happen to be correctly rounded for these arguments (AVX2 machines, checked for the grids the
project uses) the nodes equal ``numpy.geomspace`` bit for bit; elsewhere they differ from
numpy's by at most a few units in the last place, and are the same on every machine.
"""

from __future__ import annotations

import decimal

import numpy as np
from numpy.typing import NDArray

__all__ = ["log_nodes"]

_CONTEXT = decimal.Context(prec=50, rounding=decimal.ROUND_HALF_EVEN)
"""50 significant digits: the double rounding to float64 (17 digits) that follows is exact
except within 1e-33 relative of a float64 rounding midpoint, and is deterministic anyway."""


def _log10(x: float) -> float:
    return float(_CONTEXT.log10(decimal.Decimal(x)))


def _pow10(y: float) -> float:
    return float(_CONTEXT.power(decimal.Decimal(10), decimal.Decimal(y)))


def log_nodes(start: float, stop: float, n: int) -> NDArray[np.float64]:
    """Nodes of a log-spaced axis, ``n`` values from ``start`` to ``stop`` (both exact).

    Parameters
    ----------
    start, stop : float
        First and last node (positive, finite; any unit — the nodes carry the same one).
    n : int
        Number of nodes (``n >= 1``; ``n == 1`` gives ``[start]``).

    Returns
    -------
    ndarray
        float64 nodes: ``y_i = log10(start) + i·step`` with
        ``step = (log10(stop) − log10(start)) / (n − 1)`` in double arithmetic, then
        ``10**y_i`` correctly rounded; the first and last node are ``start`` and ``stop``.

    References
    ----------
    NumPy's ``geomspace``/``logspace``/``linspace`` (the algorithm reproduced here);
    IEEE 754-2008 §5.4 (correctly rounded basic operations); Python's :mod:`decimal`
    (General Decimal Arithmetic specification: correctly rounded ``log10`` and ``exp``).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if not (start > 0.0 and stop > 0.0):
        raise ValueError(f"log-spaced nodes need positive ends, got {start} and {stop}")
    out = np.empty(n, dtype=np.float64)
    out[0] = start
    if n == 1:
        return out
    lo, hi = _log10(float(start)), _log10(float(stop))
    step = (hi - lo) / float(n - 1)
    for i in range(1, n - 1):
        out[i] = _pow10(float(i) * step + lo)
    out[-1] = stop
    return out
