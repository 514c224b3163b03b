"""Reproduce the paper's figures and check its claims (``roughcharge reproduce``).

Jantač et al., "Triboelectric Charging Model for Particles with Rough Surfaces" (Advanced
Powder Technology); docs/model.md is the model as implemented. Modules:

- :mod:`roughcharge.service.validation.reproduce.experiments`: the numerical experiments behind
each figure (ensembles
  through :func:`roughcharge.core.ensemble.build_ensemble`, plate contacts through
  :func:`roughcharge.core.impact.solve_plane_for_load`), returning plain arrays.
- :mod:`roughcharge.service.validation.reproduce.figures`: one matplotlib (Agg) function per
figure, writing PNGs.
- :mod:`roughcharge.service.validation.reproduce.claims`: the claims of docs/model.md §8 next to
the measured values,
  written as ``claims.md`` and ``claims.json``.
- :func:`roughcharge.service.validation.reproduce.run.reproduce`: the whole pipeline used by the
CLI.
"""
