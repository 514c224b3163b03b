"""roughcharge.core: the rough-particle contact and triboelectric charging model.

Pure physics (numpy/scipy only, no HTTP, no disk). SI units throughout.
Reference: Jantač et al., "Triboelectric Charging Model for Particles with Rough
Surfaces", Advanced Powder Technology; the model as implemented, with its corrections, in
``docs/model.md``.
"""

MODEL_VERSION = "1.2.0"
"""Version of the physics model; part of every table's identity.

Bump it with every change that alters computed results (``tests/test_model_version.py``
pins a reference ensemble to it), so that stores never serve tables of older physics.
"""

__all__ = ["MODEL_VERSION"]
