"""Head-on collision of two rough spheres a and b (docs/model.md §9; paper §2.3 generalised).

Reduction to the particle–wall problem
--------------------------------------
Two elastic spheres pressed together along their line of centres behave, in Hertz theory, as
one sphere of the *reduced* radius R* against a rigid flat (Johnson 1985, *Contact Mechanics*,
§4.2 and §11.4):

- reduced radius 1/R* = 1/R_a + 1/R_b (the gap near the contact is ρ²/(2R*));
- reduced mass 1/m* = 1/m_a + 1/m_b (the relative approach obeys m* δ'' = -F(δ));
- effective modulus 1/E* = (1-ν_a²)/E_a + (1-ν_b²)/E_b (both bodies deform,
  :func:`roughcharge.core.materials.effective_modulus_Pa`).

Smooth PP Hertz is then δ_max = (15 m* u² / (16 E* √R*))^(2/5), a = √(R* δ_max),
t_c = 2.868 (m*² / (R* E*² u))^(1/5) (docs/model.md §9, checked against Johnson eq. 11.23-11.24
with r → R*, m → m*). ``u`` is the normal *relative* velocity of the two centres.

Both bodies rough: two reconstructed caps
-----------------------------------------
Each body keeps its own roughness: :mod:`roughcharge.core.pair_contact` reconstructs both caps
from their own descriptors and solves the contacts of their summed gap (core–core,
asperity–core, asperity–asperity at the reduced tip radius), with the reduced mass and the
two-body E* of this module. An earlier reduction to one equivalent rough body (descriptors
added in quadrature, Greenwood & Tripp 1970) was removed: it is exact for random height fields
but not for discrete reconstructed asperities, whose sizes are drawn from Rq — it made the
asperities √2 larger where the summed gap has the tip curvatures adding, and gave about twice
the real contact area of a boundary-element solution of the summed gap.
"""

from __future__ import annotations

import math


def reduced_radius_m(radius_a_m: float, radius_b_m: float) -> float:
    """Reduced radius R* = R_a R_b / (R_a + R_b) (m); ``inf`` for b gives R_a exactly.

    The product and sum are commutative in IEEE arithmetic, so swapping a and b gives a
    bit-identical R* (Johnson 1985, §4.2).
    """
    if math.isinf(radius_b_m):
        return float(radius_a_m)
    if math.isinf(radius_a_m):
        return float(radius_b_m)
    return float(radius_a_m * radius_b_m / (radius_a_m + radius_b_m))


def reduced_mass_kg(mass_a_kg: float, mass_b_kg: float) -> float:
    """Reduced mass m* = m_a m_b / (m_a + m_b) (kg); ``inf`` for b gives m_a exactly."""
    return reduced_radius_m(mass_a_kg, mass_b_kg)
