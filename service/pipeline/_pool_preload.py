"""Imported once by the batch pool's fork server (``forkserver`` preload), before any worker.

Every worker is forked from that server, so what is loaded here is loaded once, not once per
worker: the physics (:mod:`roughcharge.core.ensemble`) and the compiled kernels
(:func:`roughcharge.core.kernels.get`: importing numba and its cached machine code took about a
second per worker at each CLI build). The selection ``ROUGHCHARGE_KERNELS`` is the server's
environment, which the workers inherit anyway; with ``numpy`` nothing of numba is loaded.
"""

from __future__ import annotations

from roughcharge.core import ensemble as _ensemble  # noqa: F401  (loaded for the workers)
from roughcharge.core import kernels as _kernels

try:
    _kernels.get("load_sums")
except Exception:  # a worker raises the same error at its first build call
    pass
