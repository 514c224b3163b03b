"""Selection of the optional compiled kernels of the charge rules.

``core/interpolation.py`` is dependency-free and copied next to clients, so it imports no kernels
itself: callers that run inside the installed package (the Python client's local mode) pass
``kernels=get()`` to :func:`roughcharge.core.interpolation.charge_collisions` (and to
``charge_pair_collisions``: the particle-particle rule, mean mode). The kernels
(:mod:`._interp_numba`) give the numpy code's bits (``tests/test_interp_kernels.py``), so the
choice changes speed only.
"""

from __future__ import annotations

from types import ModuleType

from . import kernels


def get() -> ModuleType | None:
    """The numba kernels of the charge rule, or None when the numpy code is to run.

    Follows ``ROUGHCHARGE_KERNELS`` (:func:`roughcharge.core.kernels.mode`, read at each call)
    like the table-build kernels, without loading those: None for ``numpy`` or without numba.

    Raises
    ------
    RuntimeError
        When ``ROUGHCHARGE_KERNELS=numba`` and numba is not installed.
    """
    wanted = kernels.mode()
    if wanted == "numpy":
        return None
    try:
        from . import _interp_numba
    except (ImportError, RuntimeError, OSError):  # no numba, or no writable place for its cache
        if wanted == "numba":
            raise RuntimeError(
                f"{kernels.KERNELS_ENV}=numba but numba is not installed (pip install -e .)"
            ) from None
        return None
    return _interp_numba
