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

Both bodies rough: one equivalent rough body against a smooth one
-----------------------------------------------------------------
We choose the Greenwood–Tripp route (Greenwood & Tripp 1970, Proc. IMechE 185, 625; Johnson
1985 §13.4; Persson 2006 §3 "two rough surfaces: add the power spectra"): the contact of two
rough surfaces with independent heights depends only on the *sum* of their height fields (the
local gap), so it is replaced by one rough surface carrying that sum against a smooth one. For
independent heights the variances and the squared gradients add:

- Rq² = Rq_a² + Rq_b², h'_rms² = h'_a² + h'_b² (sum of PSDs: ∫q³(C_a + C_b) dq adds),
- Ra² = Ra_a² + Ra_b² (exact for Gaussian heights, where Ra = √(2/π) Rq; for two surfaces of
  the same Ra/Rq ratio it keeps that ratio, so the reconstruction's size dispersion is unchanged).

The equivalent surface is reconstructed (:func:`roughcharge.core.reconstruction.reconstruct`)
from these combined descriptors (Gaussian sizes, coverage calibrated: measured asperity
statistics of either body are not combined, their convolution is not defined by the paper) and
wrapped on a core of mean-surface radius R* (:func:`roughcharge.core.contact.wrap_on_core`). The
micro correction uses the two-body E* and the combined slope. Both bodies' roughness then enter
symmetrically and ``roughness_b = None`` (a smooth b) returns roughness a unchanged, so R_b → ∞
with b = the wall material reproduces the particle–wall model (tests/test_pair.py).

The alternative, asperities on both caps, would need the pairing of two independent patterns
of discrete hemispheres; Hertz between two spherical asperities is again Hertz at their reduced
radius, but the pairing statistics are not in the paper and the summed-height route is the
standard one in rough-contact theory. See :func:`combined_roughness` for the numbers.
"""

from __future__ import annotations

import math

from .exceptions import ParameterError
from .roughness import Roughness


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


def combined_roughness(a: Roughness | None, b: Roughness | None) -> Roughness | None:
    """The equivalent rough surface of a pair: descriptors added in quadrature (Greenwood–Tripp).

    Parameters
    ----------
    a, b : Roughness or None
        The two bodies' roughness; ``None`` is a smooth body.

    Returns
    -------
    Roughness or None
        ``a`` (the same object) when b is smooth, ``b`` when a is smooth, ``None`` when both
        are; otherwise a new inline roughness with Ra = √(Ra_a² + Ra_b²),
        Rq = √(Rq_a² + Rq_b²) and h'_rms = √(h'_a² + h'_b²) when both slopes are known
        (from ``rms_slope`` or a PSD; the Persson integral ∫q³C dq = h'²/(2π) then also adds).
        Shapes must agree (hemisphere/hemisphere or spheroid/spheroid with one aspect ratio).

    Notes
    -----
    Numbers (PE pair, both ``pe-nascent``): Rq 2.1 µm → 2.97 µm, Ra 1.8 → 2.55 µm, h'_rms
    0.030 → 0.042. For independent Gaussian height fields the sum's Rq is exactly
    √(Rq_a²+Rq_b²); tests/test_pair.py checks on two seeded random profiles that the measured
    Rq, Ra and slope of the summed profile agree with these rules to sampling error.

    Raises
    ------
    ParameterError
        When the two shapes (or spheroid aspect ratios) differ, or only one slope is known.
    """
    if b is None:
        return a
    if a is None:
        return b
    if a.shape != b.shape:
        raise ParameterError(
            "roughness_b.shape", f"must match the particle's shape {a.shape!r}, got {b.shape!r}"
        )
    if a.shape == "spheroid" and a.aspect_ratio != b.aspect_ratio:
        raise ParameterError("roughness_b.aspect_ratio", "must match the particle's aspect ratio")
    sa, sb = a.micro_rms_slope(), b.micro_rms_slope()
    if (sa is None) != (sb is None):
        raise ParameterError(
            "roughness_b.rms_slope",
            "give an rms_slope (or psd) for both bodies or for neither",
        )
    slope = None if sa is None or sb is None else math.hypot(sa, sb)
    return Roughness(
        ra_m=math.hypot(a.ra_m, b.ra_m),
        rq_m=math.hypot(a.rq_m, b.rq_m),
        name=f"{a.name or 'inline'}+{b.name or 'inline'}",
        shape=a.shape,
        aspect_ratio=a.aspect_ratio,
        rms_slope=slope,
        notes="equivalent surface of two rough bodies (Greenwood-Tripp, roughcharge.core.pair)",
    )
