"""Condenser-model charging of rough particles (paper §2.4 and §3; PHYSICS.md §6).

- Impact charge (Matsusaka et al. 2010, condenser model): Δq = β V ε A_r / z_c = σ_q A_r, with
  σ_q a signed charge density (C/m²) of the material pair; PE on steel charges negatively.
- Saturation charge: q_∞ = σ_q A_r,tot with A_r,tot = 4π R² · A_r / A_app, the real contact
  area extrapolated to the whole particle surface. **Apparent area** A_app: the disk, centred on
  the contact axis, that encloses every contact patch of the impact (π ρ_out², see
  :func:`roughcharge.core.contact.contact_state`); for a smooth sphere A_app = A_r = π r δ, so a
  smooth
  particle's q_∞ = σ_q 4π R² does not depend on velocity (the paper's horizontal line).
- Calibration: one reference experiment (u_ref, r_ref, q_∞,ref) fixes σ_q so that the ensemble
  mean of q_∞ at the reference equals the measurement.
- Charge relaxation over repeated impacts: Δq = σ_q A_r (1 - q/q_∞), so q_n → q_∞
  geometrically.
- Guardrail: air breakdown (≈ 3 MV/m at the surface) bounds |q| ≤ ε₀ E_b 4π R².
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import ParameterError, check_positive

FloatArray = NDArray[np.float64]

VACUUM_PERMITTIVITY_F_m = 8.8541878128e-12
"""ε₀ (F/m), CODATA 2018."""

AIR_BREAKDOWN_FIELD_V_m = 3.0e6
"""Dielectric strength of air at ambient conditions (V/m)."""


@dataclass(frozen=True)
class ChargingCalibration:
    """Either a direct charge density or a reference experiment to calibrate it from.

    Parameters
    ----------
    charge_density_C_m2 : float, optional
        σ_q (C/m²), signed.
    reference_velocity_m_s, reference_radius_m, reference_saturation_charge_C : float, optional
        A measured saturation charge q_∞,ref (C, signed) of particles of radius r_ref impacting at
        u_ref (paper §3.1: 0.91 m/s).
    """

    charge_density_C_m2: float | None = None
    reference_velocity_m_s: float | None = None
    reference_radius_m: float | None = None
    reference_saturation_charge_C: float | None = None

    def __post_init__(self) -> None:
        ref = (
            self.reference_velocity_m_s,
            self.reference_radius_m,
            self.reference_saturation_charge_C,
        )
        if self.charge_density_C_m2 is not None:
            if any(v is not None for v in ref):
                raise ParameterError(
                    "charging", "give charge_density_C_m2 or a reference, not both"
                )
            if not math.isfinite(self.charge_density_C_m2) or self.charge_density_C_m2 == 0:
                raise ParameterError("charging.charge_density_C_m2", "must be finite and non-zero")
            return
        if any(v is None for v in ref):
            raise ParameterError(
                "charging.reference", "needs velocity_m_s, radius_m and saturation_charge_C"
            )
        check_positive("charging.reference.velocity_m_s", self.reference_velocity_m_s)
        check_positive("charging.reference.radius_m", self.reference_radius_m)
        q = float(self.reference_saturation_charge_C)  # type: ignore[arg-type]
        if not math.isfinite(q) or q == 0:
            raise ParameterError(
                "charging.reference.saturation_charge_C", "must be finite and non-zero"
            )
        limit = breakdown_limit_C(float(self.reference_radius_m))  # type: ignore[arg-type]
        if abs(q) > limit:
            raise ParameterError(
                "charging.reference.saturation_charge_C",
                f"|q| = {abs(q):.3g} C exceeds the air-breakdown limit {limit:.3g} C",
            )

    @property
    def is_reference(self) -> bool:
        """True when σ_q must be calibrated from a reference experiment."""
        return self.charge_density_C_m2 is None


def breakdown_limit_C(radius_m: ArrayLike) -> FloatArray:
    """Largest |q| (C) a sphere can hold in air: ε₀ E_b 4π R² (PHYSICS.md §6)."""
    r = np.asarray(radius_m, dtype=float)
    return np.asarray(VACUUM_PERMITTIVITY_F_m * AIR_BREAKDOWN_FIELD_V_m * 4.0 * math.pi * r * r)


#: The paper's shaker calibration point is 0.91 m/s; the charge value is illustrative.
DEFAULT_CALIBRATION = ChargingCalibration(
    reference_velocity_m_s=0.91, reference_radius_m=4.5e-4, reference_saturation_charge_C=-1.0e-11
)


def impact_charge_C(
    charge_density_C_m2: float,
    real_area_m2: ArrayLike,
    charge_C: ArrayLike = 0.0,
    saturation_charge_C: ArrayLike | None = None,
) -> FloatArray:
    """Charge transferred in one impact, Δq = σ_q A_r (1 - q/q_∞) (C) (condenser model).

    Parameters
    ----------
    charge_density_C_m2 : float
        σ_q (C/m²).
    real_area_m2 : array_like
        Real contact area A_r of the impact (m²).
    charge_C : array_like
        Charge q carried before the impact (C); ignored if ``saturation_charge_C`` is None.
    saturation_charge_C : array_like, optional
        q_∞ (C); None for the uncharged-particle charge σ_q A_r.
    """
    dq = charge_density_C_m2 * np.asarray(real_area_m2, dtype=float)
    if saturation_charge_C is None:
        return np.asarray(dq)
    return np.asarray(dq * (1.0 - np.asarray(charge_C) / np.asarray(saturation_charge_C)))


def saturation_charge_C(
    charge_density_C_m2: float,
    real_area_m2: ArrayLike,
    apparent_area_m2: ArrayLike,
    radius_m: ArrayLike,
    *,
    limit: bool = True,
) -> FloatArray:
    """Saturation charge q_∞ = σ_q 4π R² A_r / A_app (C), capped at air breakdown if ``limit``."""
    r = np.asarray(radius_m, dtype=float)
    ratio = np.asarray(real_area_m2) / np.asarray(apparent_area_m2)
    q = charge_density_C_m2 * 4.0 * math.pi * r * r * ratio
    if limit:
        cap = breakdown_limit_C(r)
        q = np.clip(q, -cap, cap)
    return np.asarray(q)


def calibrate_charge_density(
    reference_saturation_charge_C: float, reference_radius_m: float, mean_area_ratio: float
) -> float:
    """σ_q (C/m²) such that σ_q 4π r_ref² ⟨A_r/A_app⟩_ref = q_∞,ref (paper eq. totCondenser)."""
    check_positive("mean_area_ratio", mean_area_ratio)
    return reference_saturation_charge_C / (4.0 * math.pi * reference_radius_m**2 * mean_area_ratio)


def charge_after_impacts(
    n_impacts: ArrayLike,
    impact_charge_uncharged_C: float,
    saturation_C: float,
    charge0_C: float = 0.0,
) -> FloatArray:
    """Charge after n identical impacts with relaxation toward saturation (C).

    From q_{n+1} = q_n + Δq₀ (1 - q_n/q_∞): q_n = q_∞ - (q_∞ - q_0)(1 - Δq₀/q_∞)^n.
    """
    n = np.asarray(n_impacts, dtype=float)
    return np.asarray(
        saturation_C
        - (saturation_C - charge0_C) * (1.0 - impact_charge_uncharged_C / saturation_C) ** n
    )
