"""Smooth Hertz sphere-on-flat contact and normal impact: closed forms.

Pure array functions (style of ContactMechanics ``ReferenceSolutions/Hertz.py``).
References: Johnson, *Contact Mechanics* (1985), §4.2 (static contact) and §11.4 (impact);
docs/model.md §3 and §5.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

HERTZ_TIME_CONSTANT = (
    2.0
    * math.sqrt(math.pi)
    * math.gamma(2.0 / 5.0)
    / ((5.0 / 2.0) * math.gamma(9.0 / 10.0))
    * (15.0 / 16.0) ** 0.4
)
"""Dimensionless prefactor of the Hertz contact time, ≈ 2.868 (Johnson 1985, eq. 11.24).

t_c = 2.868 (m² / (r E*² u))^(1/5); it equals 2 ∫_0^1 dx/√(1-x^(5/2)) × (15/16)^(2/5).
"""


def force_N(penetration_m: ArrayLike, radius_m: ArrayLike, e_star_Pa: ArrayLike) -> FloatArray:
    """Hertz normal force F = 4/3 E* √r δ^(3/2) (N); zero for δ ≤ 0 (Johnson 1985, eq. 4.23).

    Parameters
    ----------
    penetration_m : array_like
        Overlap δ (m).
    radius_m : array_like
        Sphere radius r (m).
    e_star_Pa : array_like
        Effective modulus E* (Pa).
    """
    d = np.maximum(np.asarray(penetration_m, dtype=float), 0.0)
    return np.asarray(4.0 / 3.0 * np.asarray(e_star_Pa) * np.sqrt(radius_m) * d * np.sqrt(d))


def energy_J(penetration_m: ArrayLike, radius_m: ArrayLike, e_star_Pa: ArrayLike) -> FloatArray:
    """Elastic energy W = ∫F dδ = 8/15 E* √r δ^(5/2) (J) (Johnson 1985, §11.4)."""
    d = np.maximum(np.asarray(penetration_m, dtype=float), 0.0)
    return np.asarray(8.0 / 15.0 * np.asarray(e_star_Pa) * np.sqrt(radius_m) * d * d * np.sqrt(d))


def contact_area_m2(penetration_m: ArrayLike, radius_m: ArrayLike) -> FloatArray:
    """Hertz contact area A = π a² = π r δ (m²) (Johnson 1985, eq. 4.22)."""
    d = np.maximum(np.asarray(penetration_m, dtype=float), 0.0)
    return np.asarray(math.pi * np.asarray(radius_m) * d)


def mass_kg(radius_m: ArrayLike, density_kg_m3: ArrayLike) -> FloatArray:
    """Mass of a sphere m = 4/3 π r³ ρ (kg); r is the DEM (mean-surface) radius."""
    r = np.asarray(radius_m, dtype=float)
    return np.asarray(4.0 / 3.0 * math.pi * r**3 * np.asarray(density_kg_m3))


def max_compression_m(
    mass_kg: ArrayLike, velocity_m_s: ArrayLike, radius_m: ArrayLike, e_star_Pa: ArrayLike
) -> FloatArray:
    """Maximum compression of an elastic impact δ_max = (15 m u² / (16 E* √r))^(2/5) (m).

    From ½ m u² = 8/15 E* √r δ^(5/2) (Johnson 1985, eq. 11.23; docs/model.md §5).
    """
    m = np.asarray(mass_kg, dtype=float)
    u = np.asarray(velocity_m_s, dtype=float)
    return np.asarray((15.0 * m * u**2 / (16.0 * np.asarray(e_star_Pa) * np.sqrt(radius_m))) ** 0.4)


def contact_time_s(
    mass_kg: ArrayLike, velocity_m_s: ArrayLike, radius_m: ArrayLike, e_star_Pa: ArrayLike
) -> FloatArray:
    """Hertz impact duration t_c = 2.868 (m² / (r E*² u))^(1/5) (s) (Johnson 1985, eq. 11.24)."""
    m = np.asarray(mass_kg, dtype=float)
    return np.asarray(
        HERTZ_TIME_CONSTANT
        * (m**2 / (np.asarray(radius_m) * np.asarray(e_star_Pa) ** 2 * np.asarray(velocity_m_s)))
        ** 0.2
    )
