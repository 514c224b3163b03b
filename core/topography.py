"""Topography descriptors of measured profiles and height maps (PHYSICS.md §1, paper §2.1).

Pure functions on numpy arrays (no disk, no HTTP): file readers live in
``service/pipeline/topography_io.py``.

What is computed
----------------
Every input is first *detrended*: ``detrend="mean"`` (default) subtracts the mean height
only; ``"linear"`` subtracts the least-squares line (profile) or plane (map), i.e. removes a
tilt; ``"quadratic"`` also removes a second-order form (e.g. the curvature of a particle
scan). The mean line of the detrended data is z = 0.

* ``ra_m`` = mean |z|, ``rq_m`` = rms z (m), over all points.
* ``rms_slope``: the **1D profile slope** rms of dz/dx along x (dimensionless), from
  forward differences over all neighbouring pairs along x (for maps: along every row).
* ``rms_gradient``: the **2D gradient** rms, sqrt(<|∇h|²>). For maps it is measured
  (forward differences on the (ny-1, nx-1) cell grid, the stencil of SurfaceTopography's
  ``rms_gradient``); for profiles it is *estimated* as √2 × ``rms_slope``, which holds for
  isotropic surfaces, and flagged ``rms_gradient_measured = False``.
* ``psd``: power spectrum and a least-squares power-law fit in log-log over a stated band
  (see :class:`PowerSpectrumFit` for the conventions). Reported ``c0`` and ``hurst`` are
  always in the **2D isotropic Persson convention** of :mod:`roughcharge.core.roughness`,
  h_rms² = 2π ∫ q C(q) dq with C(q) = C0 q^(-2(H+1)).
* ``asperities``: macro-asperity statistics from mean-line crossings
  (:class:`AsperityDescriptors`).

References
----------
T. D. B. Jacobs, T. Junge, L. Pastewka, "Quantitative characterization of surface
topography using spectral analysis", Surf. Topogr. Metrol. Prop. 5, 013001 (2017).
B. N. J. Persson, "Contact mechanics for randomly rough surfaces", Surf. Sci. Rep. 61,
201 (2006).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

from .exceptions import ParameterError, TopographyError, check_positive
from .roughness import AsperityStatistics, PowerSpectrum, Roughness

FloatArray = NDArray[np.float64]

DETREND_MODES = ("mean", "linear", "quadratic")
"""Allowed ``detrend`` values (polynomial degree 0, 1, 2)."""

WINDOWS = ("hann", "none")
"""Allowed ``window`` values for the PSD (``"none"`` only for periodic data)."""

MIN_POINTS = 32
"""Minimum number of points of a profile, and per side of a map."""

BAND_LOW_FACTOR = 4.0
"""Default lower fit bound: ``BAND_LOW_FACTOR`` × 2π/L (the window smears the lowest bins)."""

BAND_HIGH_FRACTION = 0.5
"""Default upper fit bound: ``BAND_HIGH_FRACTION`` × π/Δx (half the Nyquist wavevector)."""

BINS_PER_DECADE = 10
"""Log-spaced bins per decade used to average the periodogram before the fit."""

MIN_FIT_BINS = 3
"""Minimum number of non-empty bins inside the fit band."""

PERSSON_CONVENTION = (
    "persson-2d-isotropic: C(q) = C0 q^(-2(H+1)), h_rms^2 = 2*pi*int q C(q) dq, "
    "q in rad/m, C0 in m^(2-2H)"
)
"""Convention of the reported ``c0`` and ``hurst`` (identical to
:mod:`roughcharge.core.roughness`)."""

SPECTRUM_1D_CONVENTION = (
    "1d-profile (Jacobs 2017): C1D(q) = |h~(q)|^2 / L, h~ = dx sum h_i exp(-i q x_i), "
    "h_rms^2 = (1/pi) int_0^inf C1D dq, m^3; profiles of maps are not used"
)
SPECTRUM_2D_CONVENTION = (
    "2d-isotropic Persson: radial average of |h~(q)|^2 / (4 pi^2 A), "
    "h~ = dx dy sum h exp(-i q.r), h_rms^2 = 2*pi*int q C dq, m^4"
)

ASPERITY_DEFINITION = (
    "asperity = upward excursion between two consecutive mean-line crossings (crossings "
    "linearly interpolated): width = crossing distance, height = max z between them, centre "
    "= midpoint; excursions cut by the scan ends are dropped; downward excursions are "
    "reported separately as valleys"
)


# ---------------------------------------------------------------------------
# result types
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PowerSpectrumFit:
    """Binned power spectrum and its power-law fit.

    Parameters
    ----------
    q_m_inv : ndarray
        Wavevector magnitudes (rad/m) of the log-binned spectrum (bin means).
    spectrum : ndarray
        Bin-averaged spectrum at ``q_m_inv``; its convention is ``spectrum_convention``:
        the 1D profile PSD C1D (m³, Jacobs et al. 2017) for profiles, the 2D isotropic
        Persson C(q) (m⁴) for maps.
    spectrum_convention : str
        What ``spectrum`` is, with its normalisation.
    fit_prefactor, fit_exponent : float
        The straight-line fit ``spectrum ≈ fit_prefactor · q^fit_exponent`` over the band,
        in the convention of ``spectrum`` (profiles: exponent = -(1 + 2H); maps:
        exponent = -2(1 + H)).
    hurst : float
        Hurst exponent H from the fitted exponent.
    c0 : float
        Persson 2D isotropic amplitude C0 (m^(2-2H)) with C(q) = C0 q^(-2(H+1)). For
        profiles it is converted from the 1D fit assuming isotropy (Jacobs et al. 2017,
        self-affine case): C1D(q) = q C_J(q) Γ(H+½) / (2√π Γ(H+1)) with the Jacobs 2D
        spectrum C_J = 4π² C_Persson, hence
        C0 = fit_prefactor · 2√π Γ(H+1) / (Γ(H+½) 4π²).
    q_min_m_inv, q_max_m_inv : float
        Fit band (rad/m).
    n_fit_points : int
        Number of bins inside the band used in the fit.
    fit_rms_residual : float
        Rms residual of the fit in log10(spectrum) (decades).
    window : str
        Window applied before the FFT (``"hann"`` normalised to mean square 1, or ``"none"``).
    convention : str
        Convention of ``c0`` and ``hurst`` (:data:`PERSSON_CONVENTION`).
    """

    q_m_inv: FloatArray
    spectrum: FloatArray
    spectrum_convention: str
    fit_prefactor: float
    fit_exponent: float
    hurst: float
    c0: float
    q_min_m_inv: float
    q_max_m_inv: float
    n_fit_points: int
    fit_rms_residual: float
    window: str
    convention: str = PERSSON_CONVENTION

    @property
    def hurst_if_read_as_2d(self) -> float:
        """H obtained by reading ``fit_exponent`` as -2(H+1), whatever the spectrum is.

        For a 1D profile spectrum this is H − ½: what fitting the paper's 2D form
        S(w) = k w^(-2(H+1)) to a profile spectrum would report. Kept to compare with
        sources whose convention is unknown; for maps it equals ``hurst``.
        """
        return -0.5 * self.fit_exponent - 1.0

    def persson_spectrum(self, q_m_inv: ArrayLike) -> FloatArray:
        """C(q) = C0 q^(-2(H+1)) in the Persson convention (m⁴) at ``q_m_inv`` (rad/m)."""
        q = np.asarray(q_m_inv, dtype=float)
        return np.asarray(self.c0 * q ** (-2.0 * (self.hurst + 1.0)), dtype=float)

    def rq_from_fit_m(self) -> float:
        """Rq (m) of the fitted power law over the fit band, 2π ∫ q C dq (Persson)."""
        e = -2.0 * self.hurst  # exponent of q · q^(-2(H+1)) after integration: q^(-2H)
        q0, q1 = self.q_min_m_inv, self.q_max_m_inv
        integral = math.log(q1 / q0) if abs(e) < 1e-12 else (q1**e - q0**e) / e
        return math.sqrt(2.0 * math.pi * self.c0 * integral)


@dataclass(frozen=True, eq=False)
class AsperityDescriptors:
    """Macro-asperity statistics from mean-line crossings (PHYSICS.md §1).

    See :data:`ASPERITY_DEFINITION`. For maps, crossings are taken along every row (x)
    and every column (y) and the excursions of both directions are pooled.

    Parameters
    ----------
    widths_m, heights_m : ndarray
        Width (crossing distance, m) and height (max z above the mean line, m) of each
        upward excursion (the asperities).
    centres_m : ndarray, shape (n, 2)
        (x, y) of each asperity centre (m); y = 0 for profiles.
    valley_widths_m, valley_depths_m : ndarray
        Width and depth (|min z|, m) of the downward excursions (not asperities).
    scan_length_m : float
        Total length over which excursions were counted (sum over lines of the distance
        between the first and the last crossing, m).
    number_density_m : float
        Asperities per metre of scan line, (number of complete excursions of both signs)
        / (2 · scan_length_m), which is exact for a sine (1/λ). For maps: the geometric
        mean √(n_x n_y) of the row and column densities.
    number_density_m2 : float
        Asperities per m². Profiles: n_2D = n_1D² (assumption: isotropic surface whose
        asperities sit on a square lattice of the 1D spacing). Maps: n_2D = n_x n_y.
    density_assumption : str
        The 1D→2D assumption in words.
    fraction_above_mean : float
        Fraction of points above the mean line (a measured coverage estimate).
    """

    widths_m: FloatArray
    heights_m: FloatArray
    centres_m: FloatArray
    valley_widths_m: FloatArray
    valley_depths_m: FloatArray
    scan_length_m: float
    number_density_m: float
    number_density_m2: float
    density_assumption: str
    fraction_above_mean: float
    definition: str = ASPERITY_DEFINITION

    @property
    def count(self) -> int:
        """Number of (complete, upward) asperities."""
        return int(self.widths_m.size)


@dataclass(frozen=True, eq=False)
class TopographyDescriptors:
    """Descriptors of one profile or height map (see the module docstring).

    Parameters
    ----------
    kind : {"profile", "map"}
        Input kind.
    shape : tuple of int
        ``(n,)`` for profiles, ``(ny, nx)`` for maps.
    spacing_m : tuple of float
        ``(dx,)`` or ``(dy, dx)`` (m).
    detrend : str
        Detrending applied (:data:`DETREND_MODES`).
    ra_m, rq_m : float
        Average and rms roughness (m) about the mean line.
    rms_slope : float
        1D profile slope rms along x (dimensionless).
    rms_gradient : float
        2D gradient rms (dimensionless); measured for maps, √2 × ``rms_slope`` for profiles.
    rms_gradient_measured : bool
        False when ``rms_gradient`` is the isotropic estimate from a profile.
    psd : PowerSpectrumFit
        Spectrum and fit.
    asperities : AsperityDescriptors
        Mean-line crossing statistics.
    """

    kind: str
    shape: tuple[int, ...]
    spacing_m: tuple[float, ...]
    detrend: str
    ra_m: float
    rq_m: float
    rms_slope: float
    rms_gradient: float
    rms_gradient_measured: bool
    psd: PowerSpectrumFit
    asperities: AsperityDescriptors

    @property
    def length_m(self) -> tuple[float, ...]:
        """Physical size (m): n·dx per axis, ordered like ``shape``."""
        return tuple(n * d for n, d in zip(self.shape, self.spacing_m, strict=True))

    def to_roughness(
        self, name: str = "", *, shape: str = "hemisphere", coverage: float = 0.5
    ) -> Roughness:
        """The reconstruction input (:class:`roughcharge.core.roughness.Roughness`) of these
        descriptors.

        ``ra_m``, ``rq_m`` as measured; ``asperities`` from the crossings (widths, heights,
        ``number_density_m2``); ``rms_slope`` = the 2D gradient rms ``rms_gradient`` (the
        full-band value, dominated by the short wavelengths, used as the micro-roughness
        h'_rms); ``psd`` = fitted H over the fit band, with the micro band starting at
        q_l = 2π / (mean asperity width), i.e. one macro-asperity diameter, clipped to
        [q_min, q_max/2]. The amplitude C0 is re-calibrated from Rq by
        :mod:`roughcharge.core.roughness` (the fitted ``psd.c0`` is not carried over).

        Parameters
        ----------
        name : str
            Name of the resulting roughness.
        shape : {"hemisphere", "spheroid"}
            Asperity shape for the reconstruction.
        coverage : float
            Target coverage of the reconstruction (see :class:`Roughness`).

        Raises
        ------
        TopographyError
            With fewer than 2 asperities.
        ParameterError
            When a measured value is outside what :class:`Roughness` accepts (e.g. a
            fitted H outside (0, 3], named ``psd.hurst``).
        """
        asp = self.asperities
        if asp.count < 2:
            raise TopographyError(
                f"asperities: {asp.count} complete upward excursion(s) found; the "
                "reconstruction needs at least 2 (use a longer scan)"
            )
        psd = self.psd
        ql = 2.0 * math.pi / float(np.mean(asp.widths_m))
        ql = min(max(ql, psd.q_min_m_inv), 0.5 * psd.q_max_m_inv)
        spectrum = PowerSpectrum(
            hurst=psd.hurst,
            q_min_m_inv=psd.q_min_m_inv,
            q_max_m_inv=psd.q_max_m_inv,
            micro_q_min_m_inv=ql,
        )
        stats = AsperityStatistics(
            widths_m=tuple(float(w) for w in asp.widths_m),
            heights_m=tuple(float(h) for h in asp.heights_m),
            number_density_m2=asp.number_density_m2,
        )
        dims = " x ".join(str(n) for n in self.shape)
        notes = (
            f"from a measured {self.kind} ({dims} points, spacing "
            f"{', '.join(f'{d:.4g}' for d in self.spacing_m)} m, detrend {self.detrend}): "
            f"{asp.count} asperities, fitted H = {psd.hurst:.3f} over "
            f"{psd.q_min_m_inv:.4g}..{psd.q_max_m_inv:.4g} rad/m, fitted C0 = {psd.c0:.4g} "
            f"(Persson), rms_slope = 2D gradient rms "
            f"({'measured' if self.rms_gradient_measured else 'sqrt(2) x profile slope'})"
        )
        return Roughness(
            ra_m=self.ra_m,
            rq_m=self.rq_m,
            name=name,
            shape=shape,
            asperities=stats,
            coverage=coverage,
            rms_slope=self.rms_gradient,
            psd=spectrum,
            notes=notes,
        )


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


def _as_finite(name: str, values: ArrayLike, ndim: int) -> FloatArray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, "must be an array of numbers") from None
    if arr.ndim != ndim:
        raise ParameterError(name, f"must be {ndim}-dimensional, got shape {arr.shape}")
    if arr.size == 0:
        raise ParameterError(name, "must not be empty")
    for axis, n in enumerate(arr.shape):
        if n < MIN_POINTS:
            what = "points" if ndim == 1 else f"points along axis {axis}"
            raise ParameterError(name, f"needs at least {MIN_POINTS} {what}, got {n}")
    bad = ~np.isfinite(arr.reshape(-1))
    if bad.any():
        i = int(np.argmax(bad))
        raise ParameterError(name, f"must be finite, got {arr.reshape(-1)[i]}", i)
    return arr


def _check_choice(name: str, value: str, allowed: Sequence[str]) -> str:
    if value not in allowed:
        raise ParameterError(name, f"must be one of {', '.join(allowed)}; got {value!r}")
    return value


def _check_band(band: tuple[float, float] | None) -> tuple[float, float] | None:
    if band is None:
        return None
    try:
        lo, hi = (float(b) for b in band)
    except (TypeError, ValueError):
        raise ParameterError(
            "band", f"must be two numbers (q_min, q_max) in rad/m, got {band!r}"
        ) from None
    check_positive("band", [lo, hi])
    if not hi > lo:
        raise ParameterError("band", f"q_max must be > q_min, got ({lo}, {hi})")
    return lo, hi


# ---------------------------------------------------------------------------
# numerics
# ---------------------------------------------------------------------------


def _detrend_profile(z: FloatArray, mode: str) -> FloatArray:
    degree = DETREND_MODES.index(mode)
    t = np.linspace(-1.0, 1.0, z.size)  # normalised coordinate: well-conditioned fit
    coeffs = np.polynomial.polynomial.polyfit(t, z, degree)
    return np.asarray(z - np.polynomial.polynomial.polyval(t, coeffs), dtype=float)


def _detrend_map(h: FloatArray, mode: str) -> FloatArray:
    degree = DETREND_MODES.index(mode)
    ny, nx = h.shape
    ty, tx = np.meshgrid(np.linspace(-1.0, 1.0, ny), np.linspace(-1.0, 1.0, nx), indexing="ij")
    columns = [tx**i * ty**j for i in range(degree + 1) for j in range(degree + 1 - i)]
    design = np.stack([c.reshape(-1) for c in columns], axis=1)
    coeffs, *_ = np.linalg.lstsq(design, h.reshape(-1), rcond=None)
    return np.asarray(h - (design @ coeffs).reshape(h.shape), dtype=float)


def _window_1d(n: int, kind: str) -> FloatArray:
    if kind == "none":
        return np.ones(n)
    w = np.hanning(n + 1)[:n]  # periodic Hann (scipy.signal.get_window("hann") equivalent)
    return np.asarray(w / math.sqrt(float(np.mean(w**2))), dtype=float)


def _log_bins(
    q: FloatArray, c: FloatArray, q_lo: float, q_hi: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Average (q, c) in log-spaced bins between q_lo and q_hi; empty bins dropped.

    Returns the bin means of q and c and the number of periodogram values per bin.
    """
    n_bins = max(1, math.ceil(BINS_PER_DECADE * math.log10(q_hi / q_lo)))
    edges = np.geomspace(q_lo, q_hi * (1 + 1e-12), n_bins + 1)
    idx = np.digitize(q, edges) - 1
    keep = (idx >= 0) & (idx < n_bins)
    counts = np.bincount(idx[keep], minlength=n_bins)
    q_sum = np.bincount(idx[keep], weights=q[keep], minlength=n_bins)
    c_sum = np.bincount(idx[keep], weights=c[keep], minlength=n_bins)
    ok = counts > 0
    return (
        np.asarray(q_sum[ok] / counts[ok], dtype=float),
        np.asarray(c_sum[ok] / counts[ok], dtype=float),
        np.asarray(counts[ok], dtype=float),
    )


def _fit_power_law(
    q: FloatArray, c: FloatArray, counts: FloatArray, band: tuple[float, float]
) -> tuple[float, float, int, float]:
    """Weighted least squares of log10 c = log10 K + e log10 q over the bins inside ``band``.

    A bin averages m periodogram values, each ≈ exponentially distributed about the true
    spectrum S, so E[ln c̄] = ln S + ψ(m) − ln m and Var[ln c̄] = ψ'(m) (ψ: digamma). The
    fit uses the bias-corrected logarithms with weights 1/ψ'(m); without the correction the
    sparsely populated low-q bins are biased low by up to e^-γ and the fitted H too small.
    """
    inside = (q >= band[0]) & (q <= band[1]) & (c > 0)
    n = int(np.count_nonzero(inside))
    if n < MIN_FIT_BINS:
        raise TopographyError(
            f"band: only {n} spectrum bin(s) in [{band[0]:.4g}, {band[1]:.4g}] rad/m, need "
            f"{MIN_FIT_BINS}; widen the band or use a longer / finer scan"
        )
    m = counts[inside]
    x = np.log10(q[inside])
    y = (np.log(c[inside]) - (special.digamma(m) - np.log(m))) / math.log(10.0)
    weight = 1.0 / special.polygamma(1, m)
    slope, intercept = np.polyfit(x, y, 1, w=np.sqrt(weight))
    residual = float(np.sqrt(np.average((y - (intercept + slope * x)) ** 2, weights=weight)))
    return float(10.0**intercept), float(slope), n, residual


def persson_c0_from_profile_fit(prefactor_1d: float, hurst: float) -> float:
    """Persson 2D isotropic C0 from the 1D profile fit C1D = K q^-(1+2H) (isotropy assumed).

    For C_J(q) = C_J0 q^(-2(1+H)) (Jacobs 2D convention, h_rms² = (1/2π) ∫ q C_J dq),
    C1D(q) = (1/2π) ∫ C_J(√(q² + q_y²)) dq_y = C_J0 q^-(1+2H) Γ(H+½) / (2√π Γ(H+1))
    (Jacobs, Junge, Pastewka 2017); Persson's C = C_J / (4π²).

    Parameters
    ----------
    prefactor_1d : float
        K (m^(2-2H)) of the 1D fit C1D(q) = K q^-(1+2H), C1D in m³ and q in rad/m.
    hurst : float
        H from the 1D exponent, > -½.

    Returns
    -------
    float
        C0 with C(q) = C0 q^(-2(H+1)) in the Persson convention.
    """
    if not hurst > -0.5:
        raise TopographyError(
            f"psd: fitted 1D exponent {-(1 + 2 * hurst):.3f} gives H = {hurst:.3f} <= -0.5, "
            "no isotropic 2D spectrum corresponds to it"
        )
    ratio = math.exp(math.lgamma(hurst + 1.0) - math.lgamma(hurst + 0.5))
    return prefactor_1d * 2.0 * math.sqrt(math.pi) * ratio / (4.0 * math.pi**2)


def _profile_psd(
    z: FloatArray, dx: float, window: str, band: tuple[float, float] | None
) -> PowerSpectrumFit:
    n = z.size
    length = n * dx
    spectrum = np.fft.rfft(z * _window_1d(n, window))
    c1d = np.asarray(dx * np.abs(spectrum) ** 2 / n, dtype=float)  # = |dx · FFT|² / L
    q = np.asarray(2.0 * math.pi * np.arange(spectrum.size) / length, dtype=float)
    q_nyq = math.pi / dx
    qb, cb, counts = _log_bins(q[1:], c1d[1:], 2.0 * math.pi / length, q_nyq)
    fit_band = band or (BAND_LOW_FACTOR * 2.0 * math.pi / length, BAND_HIGH_FRACTION * q_nyq)
    prefactor, exponent, n_fit, residual = _fit_power_law(qb, cb, counts, fit_band)
    hurst = -(exponent + 1.0) / 2.0
    return PowerSpectrumFit(
        q_m_inv=qb,
        spectrum=cb,
        spectrum_convention=SPECTRUM_1D_CONVENTION,
        fit_prefactor=prefactor,
        fit_exponent=exponent,
        hurst=hurst,
        c0=persson_c0_from_profile_fit(prefactor, hurst),
        q_min_m_inv=fit_band[0],
        q_max_m_inv=fit_band[1],
        n_fit_points=n_fit,
        fit_rms_residual=residual,
        window=window,
    )


def _map_psd(
    h: FloatArray, dy: float, dx: float, window: str, band: tuple[float, float] | None
) -> PowerSpectrumFit:
    ny, nx = h.shape
    w2 = np.outer(_window_1d(ny, window), _window_1d(nx, window))
    spectrum = np.fft.rfft2(h * w2)
    # Persson: C(q) = |dx dy FFT|² / (4π² A), A = nx dx ny dy
    c2d = (dx * dy) * np.abs(spectrum) ** 2 / (nx * ny * 4.0 * math.pi**2)
    qy = 2.0 * math.pi * np.fft.fftfreq(ny, d=dy)
    qx = 2.0 * math.pi * np.fft.rfftfreq(nx, d=dx)
    qn = np.hypot(qy[:, None], qx[None, :]).reshape(-1)
    c2d = c2d.reshape(-1)
    nonzero = qn > 0
    l_min = min(nx * dx, ny * dy)
    q_nyq = math.pi / max(dx, dy)
    qb, cb, counts = _log_bins(
        qn[nonzero], c2d[nonzero], 2.0 * math.pi / max(nx * dx, ny * dy), q_nyq
    )
    fit_band = band or (BAND_LOW_FACTOR * 2.0 * math.pi / l_min, BAND_HIGH_FRACTION * q_nyq)
    prefactor, exponent, n_fit, residual = _fit_power_law(qb, cb, counts, fit_band)
    return PowerSpectrumFit(
        q_m_inv=qb,
        spectrum=cb,
        spectrum_convention=SPECTRUM_2D_CONVENTION,
        fit_prefactor=prefactor,
        fit_exponent=exponent,
        hurst=-exponent / 2.0 - 1.0,
        c0=prefactor,
        q_min_m_inv=fit_band[0],
        q_max_m_inv=fit_band[1],
        n_fit_points=n_fit,
        fit_rms_residual=residual,
        window=window,
    )


@dataclass(frozen=True)
class _LineExcursions:
    up_widths: FloatArray
    up_heights: FloatArray
    up_centres: FloatArray  # position along the line (m)
    down_widths: FloatArray
    down_depths: FloatArray
    n_intervals: int
    span: float


def _excursions(z: FloatArray, dx: float) -> _LineExcursions:
    """Excursions of one detrended line between consecutive mean-line (z = 0) crossings."""
    above = z > 0.0
    idx = np.nonzero(above[1:] != above[:-1])[0]  # a crossing lies in [x_i, x_{i+1}]
    empty = np.empty(0)
    if idx.size < 2:
        return _LineExcursions(empty, empty, empty, empty, empty, 0, 0.0)
    # z[i] and z[i+1] are on different sides, so z[i] - z[i+1] != 0
    x_cross = (idx + z[idx] / (z[idx] - z[idx + 1])) * dx
    widths = np.diff(x_cross)
    centres = 0.5 * (x_cross[1:] + x_cross[:-1])
    starts = idx + 1  # interval m holds samples idx[m]+1 .. idx[m+1]
    highs = np.maximum.reduceat(z, starts)[:-1]
    lows = np.minimum.reduceat(z, starts)[:-1]
    up = above[starts[:-1]]
    return _LineExcursions(
        up_widths=widths[up],
        up_heights=highs[up],
        up_centres=centres[up],
        down_widths=widths[~up],
        down_depths=-lows[~up],
        n_intervals=int(widths.size),
        span=float(x_cross[-1] - x_cross[0]),
    )


def _density(lines: Sequence[_LineExcursions]) -> tuple[float, float]:
    """(number of intervals / (2 · total span), total span) of a set of lines."""
    span = sum(line.span for line in lines)
    intervals = sum(line.n_intervals for line in lines)
    return (intervals / (2.0 * span) if span > 0 else 0.0), span


def _profile_asperities(z: FloatArray, dx: float) -> AsperityDescriptors:
    line = _excursions(z, dx)
    n1, span = _density([line])
    centres = np.stack([line.up_centres, np.zeros_like(line.up_centres)], axis=1)
    return AsperityDescriptors(
        widths_m=line.up_widths,
        heights_m=line.up_heights,
        centres_m=centres,
        valley_widths_m=line.down_widths,
        valley_depths_m=line.down_depths,
        scan_length_m=span,
        number_density_m=n1,
        number_density_m2=n1**2,
        density_assumption=(
            "profile: n_2D = n_1D^2 (isotropic surface, asperities on a square lattice of the "
            "1D spacing)"
        ),
        fraction_above_mean=float(np.mean(z > 0.0)),
    )


def _map_asperities(h: FloatArray, dy: float, dx: float) -> AsperityDescriptors:
    ny, nx = h.shape
    rows = [_excursions(h[j], dx) for j in range(ny)]
    cols = [_excursions(h[:, i], dy) for i in range(nx)]
    n_x, span_x = _density(rows)
    n_y, span_y = _density(cols)
    centres = [
        np.stack([r.up_centres, np.full(r.up_centres.size, j * dy)], axis=1)
        for j, r in enumerate(rows)
    ]
    centres += [
        np.stack([np.full(c.up_centres.size, i * dx), c.up_centres], axis=1)
        for i, c in enumerate(cols)
    ]
    lines = rows + cols
    return AsperityDescriptors(
        widths_m=np.concatenate([line.up_widths for line in lines]),
        heights_m=np.concatenate([line.up_heights for line in lines]),
        centres_m=np.concatenate(centres, axis=0),
        valley_widths_m=np.concatenate([line.down_widths for line in lines]),
        valley_depths_m=np.concatenate([line.down_depths for line in lines]),
        scan_length_m=span_x + span_y,
        number_density_m=math.sqrt(n_x * n_y),
        number_density_m2=n_x * n_y,
        density_assumption=(
            f"map: n_2D = n_x * n_y from rows (n_x = {n_x:.6g} /m) and columns "
            f"(n_y = {n_y:.6g} /m); equals n_1D^2 for an isotropic surface"
        ),
        fraction_above_mean=float(np.mean(h > 0.0)),
    )


def _check_not_flat(name: str, z: FloatArray, raw: FloatArray) -> float:
    rq = float(np.sqrt(np.mean(z**2)))
    scale = float(np.max(np.abs(raw)))
    if rq == 0.0 or rq <= 1e-12 * scale:
        raise TopographyError(f"{name}: the heights are constant after detrending (Rq = 0)")
    return rq


# ---------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------


def profile_descriptors(
    z_m: ArrayLike,
    spacing_m: float,
    *,
    band: tuple[float, float] | None = None,
    detrend: str = "mean",
    window: str = "hann",
) -> TopographyDescriptors:
    """Descriptors of a 1D profile z(x) on a uniform grid.

    Parameters
    ----------
    z_m : array_like, shape (n,)
        Heights (m), n >= :data:`MIN_POINTS`, all finite.
    spacing_m : float
        Grid spacing Δx (m), > 0.
    band : (float, float), optional
        Fit band (q_min, q_max) in rad/m; default (4 · 2π/L, π/(2Δx)), L = n Δx.
    detrend : {"mean", "linear", "quadratic"}
        Polynomial removed before everything else (default: the mean only).
    window : {"hann", "none"}
        Window for the PSD (``"none"`` only for periodic profiles).

    Returns
    -------
    TopographyDescriptors
        With ``kind="profile"``; ``psd.spectrum`` is the 1D PSD, ``psd.c0`` Persson's 2D C0.

    Raises
    ------
    ParameterError
        Naming ``z_m``, ``spacing_m``, ``band``, ``detrend`` or ``window``.
    TopographyError
        For a constant profile or too few spectrum bins in the band.
    """
    raw = _as_finite("z_m", z_m, 1)
    dx = float(check_positive("spacing_m", spacing_m))
    _check_choice("detrend", detrend, DETREND_MODES)
    _check_choice("window", window, WINDOWS)
    fit_band = _check_band(band)
    z = _detrend_profile(raw, detrend)
    rq = _check_not_flat("z_m", z, raw)
    slope = float(np.sqrt(np.mean((np.diff(z) / dx) ** 2)))
    return TopographyDescriptors(
        kind="profile",
        shape=(int(z.size),),
        spacing_m=(dx,),
        detrend=detrend,
        ra_m=float(np.mean(np.abs(z))),
        rq_m=rq,
        rms_slope=slope,
        rms_gradient=math.sqrt(2.0) * slope,
        rms_gradient_measured=False,
        psd=_profile_psd(z, dx, window, fit_band),
        asperities=_profile_asperities(z, dx),
    )


def map_descriptors(
    heights_m: ArrayLike,
    spacing_m: float | tuple[float, float],
    *,
    band: tuple[float, float] | None = None,
    detrend: str = "mean",
    window: str = "hann",
) -> TopographyDescriptors:
    """Descriptors of a 2D height map h[y, x] on a uniform grid.

    Parameters
    ----------
    heights_m : array_like, shape (ny, nx)
        Heights (m), row index = y, column index = x; at least :data:`MIN_POINTS` per side.
    spacing_m : float or (float, float)
        Pixel size (dy, dx) in m, or one value for square pixels.
    band : (float, float), optional
        Fit band in rad/m; default (4 · 2π/min(Lx, Ly), π/(2 max(dx, dy))).
    detrend : {"mean", "linear", "quadratic"}
        Polynomial surface removed first (default: the mean only).
    window : {"hann", "none"}
        Separable Hann window (normalised to mean square 1) or none (periodic maps).

    Returns
    -------
    TopographyDescriptors
        With ``kind="map"``: ``rms_slope`` along x (all rows), ``rms_gradient`` measured,
        ``psd.spectrum`` the radially averaged 2D Persson spectrum.

    Raises
    ------
    ParameterError
        Naming ``heights_m``, ``spacing_m``, ``band``, ``detrend`` or ``window``.
    TopographyError
        For a constant map or too few spectrum bins in the band.
    """
    raw = _as_finite("heights_m", heights_m, 2)
    sp = check_positive("spacing_m", spacing_m).reshape(-1)
    if sp.size == 1:
        dy = dx = float(sp[0])
    elif sp.size == 2:
        dy, dx = float(sp[0]), float(sp[1])
    else:
        raise ParameterError("spacing_m", f"must be one value or (dy, dx), got {sp.size} values")
    _check_choice("detrend", detrend, DETREND_MODES)
    _check_choice("window", window, WINDOWS)
    fit_band = _check_band(band)
    h = _detrend_map(raw, detrend)
    rq = _check_not_flat("heights_m", h, raw)
    sx = np.diff(h, axis=1) / dx  # (ny, nx-1)
    sy = np.diff(h, axis=0) / dy  # (ny-1, nx)
    gradient = float(np.sqrt(np.mean(sx[:-1, :] ** 2 + sy[:, :-1] ** 2)))
    return TopographyDescriptors(
        kind="map",
        shape=(int(h.shape[0]), int(h.shape[1])),
        spacing_m=(dy, dx),
        detrend=detrend,
        ra_m=float(np.mean(np.abs(h))),
        rq_m=rq,
        rms_slope=float(np.sqrt(np.mean(sx**2))),
        rms_gradient=gradient,
        rms_gradient_measured=True,
        psd=_map_psd(h, dy, dx, window, fit_band),
        asperities=_map_asperities(h, dy, dx),
    )
