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

PAIR_MODEL_VERSION = "2.0.0"
"""Version of the particle–particle model; part of every particle–particle table's identity.

2.0.0: two reconstructed rough caps (summed gap) instead of one equivalent rough body, and the
``pp-condenser`` law screening with the charge on the contactable fraction A_r/A_app. A
separate version, so that particle–wall table ids (which hash :data:`MODEL_VERSION`) stay
unchanged while no old particle–particle id serves the new numbers.
"""

__all__ = ["MODEL_VERSION", "PAIR_MODEL_VERSION"]
