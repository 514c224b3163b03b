"""Roughness descriptors and the built-in presets (docs/model.md §1).

PSD convention used everywhere in roughcharge: the **2D isotropic** spectrum C(q) of
Persson (2006), with q the wavevector magnitude in rad/m and

    h_rms² = 2π ∫ q C(q) dq,    h'_rms² = 2π ∫ q³ C(q) dq   (h'_rms: 2D gradient rms).

A power law C(q) = C0 q^(-2(H+1)) over a band [q_min, q_max] is stored with its
exponent H; the amplitude C0 is *calibrated* from Rq (or from the micro rms slope)
over the stated band, never taken from a printed k whose convention is unknown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .exceptions import ParameterError, UnknownNameError, check_positive, check_range

ROUGHNESS_RANGE_M = (1e-9, 1e-3)
"""Accepted Ra, Rq (m): atomically smooth (nm) to 1 mm."""
WAVEVECTOR_RANGE_M_INV = (1.0, 1e12)
"""Accepted PSD band ends (rad/m): wavelengths from 6 m down to 6 pm."""
ASPERITY_SIZE_RANGE_M = (1e-9, 1e-2)
"""Accepted measured asperity widths and heights (m)."""
NUMBER_DENSITY_RANGE_M2 = (1.0, 1e18)
"""Accepted asperity number density (1/m²): up to one per nm²."""


def _check_lengths(name: str, values: object, low: float, high: float) -> None:
    """Every value finite, > 0 and in [low, high] (the first bad index named)."""
    arr = check_positive(name, values).reshape(-1)
    bad = (arr < low) | (arr > high)
    if bad.any():
        i = int(np.argmax(bad))
        raise ParameterError(name, f"must be in [{low}, {high}], got {arr[i]}", i)


@dataclass(frozen=True)
class PowerSpectrum:
    """Self-affine power law C(q) = C0 q^(-2(H+1)) (2D isotropic, Persson convention).

    Parameters
    ----------
    hurst : float
        Exponent H of the fit (dimensionless). The paper's PE value 1.13 is kept as
        reported although H > 1 is outside the self-affine range.
    q_min_m_inv, q_max_m_inv : float
        Band (rad/m) over which the power law holds, e.g. 2π/L_scan to π/pixel.
    micro_q_min_m_inv : float, optional
        q_l, the smallest wavevector of the *micro*-roughness riding on the
        macro-asperities (Persson's lower integration limit). Default: the band's lower end.
    magnification : float, optional
        ξ, so that the micro band is [q_l, ξ q_l]; default q_max/q_l.
    reported_k : float, optional
        The fit prefactor as printed in a source, kept for provenance only (unused).
    micro_q_max_m_inv : float, optional
        The micro band's upper end ξ q_l (rad/m) given directly instead of ``magnification``
        (the canonical spec form states the band's ends).
    """

    hurst: float
    q_min_m_inv: float
    q_max_m_inv: float
    micro_q_min_m_inv: float | None = None
    magnification: float | None = None
    reported_k: float | None = None
    micro_q_max_m_inv: float | None = None

    def __post_init__(self) -> None:
        check_range("psd.hurst", self.hurst, 0.0, 3.0, low_inclusive=False)
        check_range("psd.q_min_m_inv", self.q_min_m_inv, *WAVEVECTOR_RANGE_M_INV)
        check_range("psd.q_max_m_inv", self.q_max_m_inv, *WAVEVECTOR_RANGE_M_INV)
        if self.q_max_m_inv <= self.q_min_m_inv:
            raise ParameterError("psd.q_max_m_inv", "must be > psd.q_min_m_inv")
        if self.micro_q_min_m_inv is not None:
            check_range("psd.micro_q_min_m_inv", self.micro_q_min_m_inv, *WAVEVECTOR_RANGE_M_INV)
        if self.magnification is not None:
            check_range("psd.magnification", self.magnification, 1.0, 1e6, low_inclusive=False)
        if self.micro_q_max_m_inv is not None:
            if self.magnification is not None:
                raise ParameterError(
                    "psd.micro_q_max_m_inv", "give either magnification or micro_q_max_m_inv"
                )
            check_range("psd.micro_q_max_m_inv", self.micro_q_max_m_inv, *WAVEVECTOR_RANGE_M_INV)
            ql = self.micro_band_m_inv[0]
            if not ql < self.micro_q_max_m_inv <= 1e6 * ql:
                raise ParameterError(
                    "psd.micro_q_max_m_inv",
                    f"must be in (q_l, 1e6 q_l] with q_l = {ql}, got {self.micro_q_max_m_inv}",
                )

    @property
    def micro_band_m_inv(self) -> tuple[float, float]:
        """(q_l, ξ q_l) in rad/m: the micro-roughness band of Persson's integral."""
        ql = self.micro_q_min_m_inv if self.micro_q_min_m_inv is not None else self.q_min_m_inv
        if self.micro_q_max_m_inv is not None:
            return ql, self.micro_q_max_m_inv
        xi = self.magnification if self.magnification is not None else self.q_max_m_inv / ql
        return ql, ql * xi


def _power_integral(exponent: float, q0: float, q1: float) -> float:
    """∫_{q0}^{q1} q^exponent dq, stable at exponent = -1."""
    if abs(exponent + 1.0) < 1e-12:
        return math.log(q1 / q0)
    e1 = exponent + 1.0
    return float((q1**e1 - q0**e1) / e1)


def psd_amplitude_from_rq(psd: PowerSpectrum, rq_m: float) -> float:
    """C0 (m^(2-2(H+1)+2)) such that 2π ∫_{q_min}^{q_max} q C(q) dq = Rq² (Persson 2006, eq. 2.x).

    Parameters
    ----------
    psd : PowerSpectrum
        Exponent and band.
    rq_m : float
        Target rms height (m) over the band.
    """
    integral = _power_integral(1.0 - 2.0 * (psd.hurst + 1.0), psd.q_min_m_inv, psd.q_max_m_inv)
    return rq_m**2 / (2.0 * math.pi * integral)


def persson_slope_integral(psd: PowerSpectrum, amplitude: float) -> float:
    """∫_{q_l}^{ξ q_l} q³ C(q) dq (1/m² · m² = dimensionless·…), Persson's G integral.

    With this convention h'_rms,micro² = 2π × this integral (docs/model.md §4).
    """
    ql, qh = psd.micro_band_m_inv
    return amplitude * _power_integral(3.0 - 2.0 * (psd.hurst + 1.0), ql, qh)


def paper_literal_rms_slope(psd: PowerSpectrum, k: float) -> float:
    """h'_rms (2D) with the printed fit prefactor k inserted as C0 (SI) into Persson's integral.

    Reading (b) of docs/model.md §1: h'_rms² = 2π k ∫_{q_l}^{ξ q_l} q^(3-2(H+1)) dq over the micro
    band; for the paper's PE values (k = 28.9, H = 1.13, 2π/10 µm … π/691 nm) the integral is
    ≈ 1.4 and h'_rms ≈ 2.9 (against ≈ 0.03 when C0 is calibrated from Rq, reading (a)).

    Parameters
    ----------
    psd : PowerSpectrum
        Exponent and micro band.
    k : float
        The printed prefactor, taken as C0 in SI units (m^(2H+4) · m^-2 …, as printed).
    """
    check_positive("k", k)
    return math.sqrt(2.0 * math.pi * persson_slope_integral(psd, k))


@dataclass(frozen=True)
class AsperityStatistics:
    """Measured macro-asperity statistics (from mean-line crossings, docs/model.md §1).

    Parameters
    ----------
    widths_m : tuple of float
        Base widths (crossing distances, m) of the measured excursions; the
        reconstruction uses half of each as the base radius b_i.
    heights_m : tuple of float, optional
        Heights of the same excursions above the mean line (m); for spheroids.
    number_density_m2 : float, optional
        Asperities per m² (1D→2D: n_2D = n_1D², see ``roughcharge.core.topography``).
    """

    widths_m: tuple[float, ...]
    heights_m: tuple[float, ...] | None = None
    number_density_m2: float | None = None

    def __post_init__(self) -> None:
        if len(self.widths_m) < 2:
            raise ParameterError("asperities.widths_m", "needs at least 2 values")
        _check_lengths("asperities.widths_m", self.widths_m, *ASPERITY_SIZE_RANGE_M)
        if self.heights_m is not None:
            if len(self.heights_m) != len(self.widths_m):
                raise ParameterError("asperities.heights_m", "must have the length of widths_m")
            _check_lengths("asperities.heights_m", self.heights_m, *ASPERITY_SIZE_RANGE_M)
        if self.number_density_m2 is not None:
            check_range(
                "asperities.number_density_m2", self.number_density_m2, *NUMBER_DENSITY_RANGE_M2
            )


SHAPES = ("hemisphere", "spheroid")


@dataclass(frozen=True)
class Roughness:
    """What the reconstruction needs to know about a rough surface.

    Parameters
    ----------
    ra_m, rq_m : float
        Target average and rms roughness (m); Rq > Ra is required (Rq ≥ Ra always
        holds, and equality means a square wave that hemispheres cannot make).
    name : str
        Preset name or ``""`` for inline descriptors.
    shape : {"hemisphere", "spheroid"}
        Asperity shape (paper §2.2 and appendix).
    asperities : AsperityStatistics, optional
        Measured sizes; without them sizes are Gaussian, calibrated from Ra/Rq.
    coverage : float, optional
        Fraction of the surface covered by asperity footprints. Default None: calibrated so that
        the layer's Ra/Rq matches the target at the size spread ``size_cv``.
    size_cv : float, optional
        Coefficient of variation of Gaussian asperity sizes (default 0.3; calibrated from Ra/Rq
        when ``coverage`` is given instead).
    aspect_ratio : float
        Height/base-radius a/b of spheroids when no measured heights are given.
    rms_slope : float, optional
        Micro-roughness rms gradient h'_rms (2D) used by the Pastewka & Robbins
        correction; default: derived from ``psd`` over its micro band.
    psd : PowerSpectrum, optional
        Power law for the Persson correction and the default rms slope.
    """

    ra_m: float
    rq_m: float
    name: str = ""
    shape: str = "hemisphere"
    asperities: AsperityStatistics | None = None
    coverage: float | None = None
    size_cv: float | None = None
    aspect_ratio: float = 1.0
    rms_slope: float | None = None
    psd: PowerSpectrum | None = None
    notes: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        check_range("ra_m", self.ra_m, *ROUGHNESS_RANGE_M)
        check_range("rq_m", self.rq_m, *ROUGHNESS_RANGE_M)
        if not self.rq_m > self.ra_m:
            raise ParameterError("rq_m", f"must be > ra_m ({self.ra_m}), got {self.rq_m}")
        if self.shape not in SHAPES:
            raise ParameterError("shape", f"must be one of {SHAPES}, got {self.shape!r}")
        if self.coverage is not None:
            check_range("coverage", self.coverage, 0.05, 0.7)
        if self.size_cv is not None:
            check_range("size_cv", self.size_cv, 0.0, 0.8)
        check_range("aspect_ratio", self.aspect_ratio, 0.05, 20.0)
        if self.rms_slope is not None:
            check_range("rms_slope", self.rms_slope, 0.0, 10.0, low_inclusive=False)

    def micro_rms_slope(self) -> float | None:
        """h'_rms of the micro-roughness (2D gradient rms, dimensionless), or None if unknown.

        Explicit ``rms_slope`` wins; else 2π ∫ q³ C dq over the PSD's micro band with
        C0 calibrated from Rq over the PSD's full band (docs/model.md §1, §4).
        """
        if self.rms_slope is not None:
            return self.rms_slope
        if self.psd is None:
            return None
        c0 = psd_amplitude_from_rq(self.psd, self.rq_m)
        return math.sqrt(2.0 * math.pi * persson_slope_integral(self.psd, c0))

    def with_updates(self, **changes: object) -> Roughness:
        """A copy with fields replaced (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


PE_REPORTED_K = 28.9
"""The paper's printed PSD prefactor for nascent PE (§2.1), convention not stated."""

PE_PSD = PowerSpectrum(
    hurst=1.13,
    q_min_m_inv=2 * math.pi / 500e-6,
    q_max_m_inv=math.pi / 0.691e-6,
    micro_q_min_m_inv=2 * math.pi / 10e-6,
    reported_k=PE_REPORTED_K,
)
"""The paper's PE PSD fit (H = 1.13) over the scan band, micro band from 2π/10 µm."""

PE_NASCENT = Roughness(
    ra_m=1.8e-6,
    rq_m=2.1e-6,
    name="pe-nascent",
    shape="hemisphere",
    psd=PE_PSD,
    notes=(
        "Nascent PE reactor powder, paper §2.1: Ra 1.8 µm, Rq 2.1 µm (Keyence VK-X3000, "
        "10x, 691 nm pixels), PSD fit H = 1.13, k = 28.9 (k's convention unknown: unused). "
        "C0 is calibrated from Rq over 2π/500 µm … π/691 nm; the micro band for Persson "
        "starts at 2π/10 µm (≈ one macro-asperity diameter). Sizes Gaussian from Ra/Rq."
    ),
)

PE_PAPER_LITERAL = PE_NASCENT.with_updates(
    name="pe-paper-literal",
    rms_slope=paper_literal_rms_slope(PE_PSD, PE_REPORTED_K),
    notes=(
        "Nascent PE as pe-nascent (same Ra, Rq, sizes, PSD band), but the micro-roughness read "
        "paper-literally (docs/model.md §1, reading b): the printed k = 28.9 inserted as C0 in "
        "SI into Persson's integral over the micro band 2π/10 µm … π/691 nm with H = 1.13, giving "
        "∫q³C dq ≈ 1.4 and h'_rms ≈ 2.9; stored as rms_slope, so Pastewka uses h'_rms and "
        "Persson h'_rms²/(2π) = that integral."
    ),
)
"""Reading (b) of the paper's PSD (docs/model.md §1), next to the Rq-calibrated ``pe-nascent``."""

BUILTIN_ROUGHNESS: dict[str, Roughness] = {
    PE_NASCENT.name: PE_NASCENT,
    PE_PAPER_LITERAL.name: PE_PAPER_LITERAL,
}
"""Built-in roughness presets by name."""


def get_roughness(name: str, extra: dict[str, Roughness] | None = None) -> Roughness:
    """Look up a roughness preset by name.

    Raises
    ------
    UnknownNameError
        Listing the known presets.
    """
    table = {**BUILTIN_ROUGHNESS, **(extra or {})}
    if name in table:
        return table[name]
    raise UnknownNameError("roughness preset", name, table)
