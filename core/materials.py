"""Built-in material library (elastic constants and density), with sources.

All values are SI: Young's modulus in Pa, density in kg/m³. ``rigid`` is a wall of
infinite stiffness: its compliance term drops out of the effective modulus
(docs/model.md §3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .exceptions import ParameterError, UnknownNameError, check_range


@dataclass(frozen=True)
class Material:
    """An isotropic linear-elastic material.

    Parameters
    ----------
    name : str
        Identifier (case-sensitive, e.g. ``"PE"``).
    youngs_modulus_Pa : float
        Young's modulus E (Pa); ``math.inf`` for a rigid body.
    poisson_ratio : float
        Poisson's ratio ν, -1 < ν < 0.5.
    density_kg_m3 : float
        Mass density ρ (kg/m³); ``math.inf`` allowed only for a rigid wall.
    source : str
        Where the numbers come from.
    """

    name: str
    youngs_modulus_Pa: float
    poisson_ratio: float
    density_kg_m3: float
    source: str = ""

    def __post_init__(self) -> None:
        validate_material(self)

    @property
    def rigid(self) -> bool:
        """True for a body of infinite Young's modulus."""
        return math.isinf(self.youngs_modulus_Pa)

    @property
    def compliance_per_Pa(self) -> float:
        """(1 - ν²)/E (1/Pa), this body's term of 1/E* (Johnson 1985, eq. 4.22)."""
        if self.rigid:
            return 0.0
        return (1.0 - self.poisson_ratio**2) / self.youngs_modulus_Pa


YOUNGS_MODULUS_RANGE_PA = (1e3, 1e13)
"""Accepted Young's modulus of a deformable body (Pa): soft gels (kPa) to above diamond
(1.2e12 Pa, Callister & Rethwisch App. B). Subnormal or absurd moduli make E* = 0 or NaN."""

DENSITY_RANGE_KG_M3 = (0.1, 1e5)
"""Accepted density (kg/m³): aerogels (~1 kg/m³) to above osmium (22 590 kg/m³)."""


def validate_material(m: Material) -> None:
    """Raise :class:`ParameterError` naming the field when a material is unphysical.

    A deformable body needs E in :data:`YOUNGS_MODULUS_RANGE_PA`, -1 < ν < 0.5 and ρ in
    :data:`DENSITY_RANGE_KG_M3`; a rigid body has E = ρ = inf.
    """
    if not m.name or not isinstance(m.name, str):
        raise ParameterError("name", "must be a non-empty string")
    e = m.youngs_modulus_Pa
    if not (isinstance(e, int | float)) or math.isnan(e) or e <= 0:
        raise ParameterError("youngs_modulus_Pa", f"must be > 0 (inf for rigid), got {e}")
    if not math.isinf(e):
        check_range("youngs_modulus_Pa", e, *YOUNGS_MODULUS_RANGE_PA)
    check_range(
        "poisson_ratio", m.poisson_ratio, -1.0, 0.5, low_inclusive=False, high_inclusive=False
    )
    rho = m.density_kg_m3
    if not isinstance(rho, int | float) or math.isnan(rho) or rho <= 0:
        raise ParameterError("density_kg_m3", f"must be > 0, got {rho}")
    if math.isinf(rho) and not math.isinf(e):
        raise ParameterError("density_kg_m3", "may be inf only for a rigid body")
    if not math.isinf(rho):
        check_range("density_kg_m3", rho, *DENSITY_RANGE_KG_M3)


def effective_modulus_Pa(particle: Material, wall: Material) -> float:
    """Effective contact modulus E* (Pa) of a particle on a wall.

    1/E* = (1-ν_p²)/E_p + (1-ν_w²)/E_w; a rigid wall drops its term
    (Johnson 1985, *Contact Mechanics*, eq. 4.22; docs/model.md §3).

    Parameters
    ----------
    particle, wall : Material
        The two bodies; at most one may be rigid.

    Returns
    -------
    float
        E* in Pa.
    """
    c = particle.compliance_per_Pa + wall.compliance_per_Pa
    if c <= 0:
        raise ParameterError("wall", "particle and wall cannot both be rigid")
    return 1.0 / c


_HB = "ASM Handbook / Callister & Rethwisch, Materials Science and Engineering (10th ed.), App. B"

BUILTIN_MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        Material(
            "PE",
            500e6,
            0.40,
            970.0,
            "Jantač et al. (paper §3.1): E = 500 MPa, ρ = 970 kg/m³; ν not given in the paper, "
            "0.40 chosen (polyethylene 0.40-0.46, Mark, Polymer Data Handbook 1999)",
        ),
        Material("PTFE", 500e6, 0.46, 2200.0, f"{_HB}; PTFE E 0.40-0.55 GPa"),
        Material("nylon", 2.7e9, 0.39, 1140.0, f"{_HB}; nylon 6,6"),
        Material("aluminium", 70e9, 0.33, 2700.0, f"{_HB}; pure Al"),
        Material("glass", 70e9, 0.22, 2500.0, f"{_HB}; soda-lime glass"),
        Material("stainless-steel", 193e9, 0.29, 8000.0, f"{_HB}; AISI 304"),
        Material("rigid", math.inf, 0.0, math.inf, "idealised rigid wall (no compliance)"),
    )
}
"""Built-in materials by name."""

ALIASES = {
    "steel": "stainless-steel",
    "aluminum": "aluminium",
    "polyethylene": "PE",
    "teflon": "PTFE",
}


def get_material(name: str, extra: dict[str, Material] | None = None) -> Material:
    """Look up a material by name (built-ins, their aliases, then ``extra``).

    Raises
    ------
    UnknownNameError
        Listing the known names.
    """
    table = {**BUILTIN_MATERIALS, **(extra or {})}
    key = ALIASES.get(name, name)
    if key in table:
        return table[key]
    raise UnknownNameError("material", name, table)
