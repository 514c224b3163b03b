"""Topography descriptors of measured profiles and height maps (docs/model.md §1, paper §2.1).

Pure functions on numpy arrays (no disk, no HTTP): file readers live in
``service/pipeline/topography_io.py``.

What is computed
----------------
Inputs may have **undefined (unmeasured) points**: pass a ``numpy.ma.MaskedArray`` (masked =
undefined; the values under the mask are ignored). Every statistic then uses the measured
points only, as stated per item below; NaN in a plain array is an error.

Every input is first freed of its *form* (``detrend``; ISO 25178-2 F-operator, ISO 4287
mean line), fitted by least squares over the measured points only:

* ``"mean"``: the mean height (degree 0);
* ``"linear"`` / ``"plane"``: the least-squares line (profile) or plane (map), i.e. a tilt;
* ``"quadratic"`` or ``"polynomial"`` with ``degree`` d: the least-squares polynomial of total
  degree d in the coordinates (normalised to [-1, 1] along each axis);
* ``"sphere"``: the least-squares (orthogonal-distance, Gaussian) sphere for maps, circle for
  profiles (ISO 25178-2 / ISO 4287 "arc"), whose radius and centre are reported; the residual
  is the *radial* deviation from it, signed so that a bump on a convex cap is positive;
* ``"auto"``: sphere when the curvature is significant, i.e. when the sphere residual rms is
  below :data:`AUTO_CURVATURE_RATIO` × the plane (line) residual rms, plane (line) otherwise.

What was removed is :class:`FormRemoval` (``TopographyDescriptors.form``). The residual's mean
line is z = 0 (all fits contain a constant; for the sphere the least-squares radius makes the
mean radial residual zero).

* ``ra_m`` = mean |z|, ``rq_m`` = rms z (m), over the measured points.
* ``rms_slope``: the **1D profile slope** rms of dz/dx along x (dimensionless), from
  forward differences over the neighbouring pairs along x whose two points are both measured
  (for maps: along every row).
* ``rms_gradient``: the **2D gradient** rms, sqrt(<|∇h|²>). For maps it is measured
  (forward differences on the (ny-1, nx-1) cell grid, the stencil of SurfaceTopography's
  ``rms_gradient``, over the cells whose three points are measured); for profiles it is
  *estimated* as √2 × ``rms_slope``, which holds for isotropic surfaces, and flagged
  ``rms_gradient_measured = False``.
* ``psd``: power spectrum and a least-squares power-law fit in log-log over a stated band
  (see :class:`PowerSpectrumFit` for the conventions). Gaps are handled by taking the
  **largest fully measured region**: the longest run of measured points of a profile, the
  largest all-measured rectangle (both sides >= :data:`MIN_POINTS`) of a map, its mean
  removed; the default band (4 · 2π/L .. π/(2Δx)) is that of this region's size L, and
  it is the band the fit trusts (``psd.region``). When scattered gaps leave no such
  rectangle, or only one whose shorter side is shorter than the long measured runs along
  x, a map's spectrum is the pooled 1D periodograms of those runs (:func:`_long_runs_x`,
  1D convention, stated in ``psd.region``): the estimator that reaches the lower q wins. Reported
  ``c0`` and ``hurst`` are always in the **2D isotropic Persson convention** of
  :mod:`roughcharge.core.roughness`,
  h_rms² = 2π ∫ q C(q) dq with C(q) = C0 q^(-2(H+1)).
* ``asperities``: macro-asperity statistics from mean-line crossings
  (:class:`AsperityDescriptors`) inside runs of measured points; an excursion cut by a gap is
  dropped like one cut by the scan's end.
* :func:`profile_slices_descriptors`: the paper's procedure (§2.1) for a 2D map: the form
  (sphere) removed in 2D, then N rows through the top analysed as 1D profiles, with their
  mean ± std and one fit of the averaged spectrum.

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
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, special

from .exceptions import ParameterError, TopographyError, check_positive
from .roughness import ASPERITY_SIZE_RANGE_M, AsperityStatistics, PowerSpectrum, Roughness

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

DETREND_MODES = ("mean", "linear", "plane", "quadratic", "polynomial", "sphere", "auto")
"""Allowed ``detrend`` values (form removal, see the module docstring); ``"plane"`` is
``"linear"``, ``"quadratic"`` is ``"polynomial"`` of degree 2."""

MAX_POLYNOMIAL_DEGREE = 8
"""Highest ``degree`` accepted with ``detrend="polynomial"``."""

SLICE_MIN_CHORD = 0.5
"""Rows qualify as slices "through the top" when their longest measured run is at least this
fraction of the longest run of any row (and >= :data:`MIN_POINTS`); the same rule picks the
runs of the PSD fallback for maps with scattered gaps."""

AUTO_CURVATURE_RATIO = 0.5
"""``detrend="auto"`` removes a sphere when (sphere residual rms) < this × (plane residual rms),
i.e. when the curved form carries at least 75 % of the variance left by the plane."""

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
    region : str
        Which points the spectrum was computed from (gaps are never transformed).
    region_origin, region_shape : tuple of int
        First index and size of that region, ordered like the input's shape.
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
    region: str = "all points (fully measured)"
    region_origin: tuple[int, ...] = ()
    region_shape: tuple[int, ...] = ()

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
    """Macro-asperity statistics from mean-line crossings (docs/model.md §1).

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
class FormRemoval:
    """The form removed before the statistics (ISO 25178-2 F-operator / ISO 4287 mean line).

    Parameters
    ----------
    requested : str
        The ``detrend`` asked for (:data:`DETREND_MODES`).
    kind : {"mean", "line", "plane", "polynomial", "sphere"}
        What was removed ("line" for profiles, "plane" for maps; "sphere" is a circle in the
        profile plane for profiles).
    degree : int or None
        Polynomial degree (0 mean, 1 line/plane, ...); None for the sphere.
    coefficients : tuple of float
        Polynomial coefficients (m) in the normalised coordinates t = 2 i/(n - 1) - 1 of
        each axis: profiles ``t^k`` for k = 0..d; maps ``tx^i ty^j`` for i = 0..d,
        j = 0..d-i (row-major in i). Empty for the sphere.
    radius_m : float or None
        Fitted sphere (circle) radius (m): for a particle scan, the particle's radius.
    centre_m : tuple of float or None
        Fitted centre (m): ``(x, z)`` for profiles, ``(x, y, z)`` for maps, with x = column
        index × dx, y = row index × dy from the first point and z in the data's height datum.
    rms_removed_m : float
        Rms over the measured points of the removed form about its mean (m): how much form
        there was.
    reason : str
        How ``kind`` was chosen (for ``"auto"``: the two residual rms compared).
    """

    requested: str
    kind: str
    degree: int | None
    coefficients: tuple[float, ...]
    radius_m: float | None
    centre_m: tuple[float, ...] | None
    rms_removed_m: float
    reason: str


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
        Form removal asked for (:data:`DETREND_MODES`); what was removed is ``form``.
    ra_m, rq_m : float
        Average and rms roughness (m) about the mean line, over the measured points.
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
    form : FormRemoval
        The form removed first.
    n_measured : int
        Number of measured (defined) points; the rest of ``shape`` is undefined.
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
    form: FormRemoval
    n_measured: int

    @property
    def undefined_fraction(self) -> float:
        """Fraction of the grid points that are undefined (not measured)."""
        return 1.0 - self.n_measured / math.prod(self.shape)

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
        dims = " x ".join(str(n) for n in self.shape)
        notes = (
            f"from a measured {self.kind} ({dims} points, {self.n_measured} measured, spacing "
            f"{', '.join(f'{d:.4g}' for d in self.spacing_m)} m, form removed: "
            f"{self.form.kind}): {self.asperities.count} asperities, fitted H = "
            f"{self.psd.hurst:.3f} over {self.psd.q_min_m_inv:.4g}..{self.psd.q_max_m_inv:.4g} "
            f"rad/m, fitted C0 = {self.psd.c0:.4g} (Persson), rms_slope = 2D gradient rms "
            f"({'measured' if self.rms_gradient_measured else 'sqrt(2) x profile slope'})"
        )
        return _make_roughness(
            name,
            shape,
            coverage,
            ra_m=self.ra_m,
            rq_m=self.rq_m,
            rms_gradient=self.rms_gradient,
            psd=self.psd,
            asperities=self.asperities,
            notes=notes,
        )


def _make_roughness(
    name: str,
    shape: str,
    coverage: float,
    *,
    ra_m: float,
    rq_m: float,
    rms_gradient: float,
    psd: PowerSpectrumFit,
    asperities: AsperityDescriptors,
    notes: str,
) -> Roughness:
    """The :class:`Roughness` of measured descriptors (rule in
    :meth:`TopographyDescriptors.to_roughness`).

    Excursions lower (or narrower) than the smallest asperity size a reconstruction takes,
    ``ASPERITY_SIZE_RANGE_M[0]`` (1 nm: below the height resolution of the profilometers and
    optical scanners that measure such surfaces, i.e. noise crossings of the mean line), are
    left out of the reconstruction's asperity statistics; the notes give their number.
    """
    asp = asperities
    if asp.count < 2:
        raise TopographyError(
            f"asperities: {asp.count} complete upward excursion(s) found; the "
            "reconstruction needs at least 2 (use a longer scan)"
        )
    smallest = ASPERITY_SIZE_RANGE_M[0]
    keep = (np.asarray(asp.heights_m) >= smallest) & (np.asarray(asp.widths_m) >= smallest)
    widths = np.asarray(asp.widths_m)[keep]
    heights = np.asarray(asp.heights_m)[keep]
    if widths.size < 2:
        raise TopographyError(
            f"asperities: {widths.size} of {asp.count} excursion(s) are at least "
            f"{smallest:g} m high and wide; the reconstruction needs at least 2"
        )
    if widths.size < asp.count:
        notes += (
            f"; {asp.count - widths.size} excursion(s) lower than {smallest:g} m left out "
            "(noise crossings)"
        )
    ql = 2.0 * math.pi / float(np.mean(widths))
    ql = min(max(ql, psd.q_min_m_inv), 0.5 * psd.q_max_m_inv)
    spectrum = PowerSpectrum(
        hurst=psd.hurst,
        q_min_m_inv=psd.q_min_m_inv,
        q_max_m_inv=psd.q_max_m_inv,
        micro_q_min_m_inv=ql,
    )
    stats = AsperityStatistics(
        widths_m=tuple(float(w) for w in widths),
        heights_m=tuple(float(h) for h in heights),
        number_density_m2=asp.number_density_m2,
    )
    return Roughness(
        ra_m=ra_m,
        rq_m=rq_m,
        name=name,
        shape=shape,
        asperities=stats,
        coverage=coverage,
        rms_slope=rms_gradient,
        psd=spectrum,
        notes=notes,
    )


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


def _as_masked(name: str, values: ArrayLike, ndim: int) -> tuple[FloatArray, BoolArray]:
    """(heights with NaN at undefined points, measured mask) of ``values``.

    A :class:`numpy.ma.MaskedArray` marks undefined points by its mask; every unmasked value
    must be finite (a NaN in a plain array is an error naming its index).
    """
    mask = np.ma.getmaskarray(values) if np.ma.isMaskedArray(values) else None
    try:
        arr = np.array(np.ma.getdata(values), dtype=float)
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
    valid = np.ones(arr.shape, dtype=bool) if mask is None else ~mask.reshape(arr.shape)
    bad = valid.reshape(-1) & ~np.isfinite(arr.reshape(-1))
    if bad.any():
        i = int(np.argmax(bad))
        raise ParameterError(name, f"must be finite, got {arr.reshape(-1)[i]}", i)
    n_valid = int(np.count_nonzero(valid))
    if n_valid < MIN_POINTS:
        raise ParameterError(
            name, f"needs at least {MIN_POINTS} measured (unmasked) points, got {n_valid}"
        )
    arr[~valid] = np.nan
    return arr, valid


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
    z: FloatArray | Sequence[FloatArray], dx: float, window: str, band: tuple[float, float] | None
) -> PowerSpectrumFit:
    """1D PSD fit of a profile ``(n,)``, or of the pooled periodograms of several segments
    (rows of an ``(m, n)`` array, or a list of lengths >= 2): every segment's periodogram
    values go into the same log bins (for equal lengths: the average spectrum, each bin
    holding m times as many values). Default band: 4 · 2π / (shortest length) .. π/(2Δx)."""
    segments = (
        [np.asarray(seg, dtype=float) for seg in np.atleast_2d(z)]
        if isinstance(z, np.ndarray)
        else [np.asarray(seg, dtype=float) for seg in z]
    )
    q_parts, c_parts = [], []
    for seg in segments:
        n = seg.size
        spectrum = np.fft.rfft(seg * _window_1d(n, window))
        c_parts.append(dx * np.abs(spectrum[1:]) ** 2 / n)  # = |dx · FFT|² / L
        q_parts.append(2.0 * math.pi * np.arange(1, spectrum.size) / (n * dx))
    q = np.asarray(np.concatenate(q_parts), dtype=float)
    c1d = np.asarray(np.concatenate(c_parts), dtype=float)
    longest = max(seg.size for seg in segments) * dx
    shortest = min(seg.size for seg in segments) * dx
    q_nyq = math.pi / dx
    qb, cb, counts = _log_bins(q, c1d, 2.0 * math.pi / longest, q_nyq)
    fit_band = band or (BAND_LOW_FACTOR * 2.0 * math.pi / shortest, BAND_HIGH_FRACTION * q_nyq)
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


# ---------------------------------------------------------------------------
# gaps: runs and fully measured regions
# ---------------------------------------------------------------------------


def _runs(valid: BoolArray) -> tuple[IntArray, IntArray]:
    """(starts, stops) of the runs of True in a 1D mask (stop exclusive)."""
    d = np.diff(np.concatenate([[0], valid.astype(np.int8), [0]]))
    return np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]


def _longest_run(valid: BoolArray) -> tuple[int, int]:
    """(start, length) of the longest run of True (first one on ties); (0, 0) if none."""
    starts, stops = _runs(valid)
    if starts.size == 0:
        return 0, 0
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k] - starts[k])


def largest_measured_rectangle(
    valid: ArrayLike, min_side: int = MIN_POINTS
) -> tuple[int, int, int, int] | None:
    """Largest axis-aligned rectangle of measured points with both sides >= ``min_side``.

    Exact: every maximal all-True rectangle is found by the histogram-stack sweep over the
    rows (the constrained optimum is maximal, since enlarging keeps both constraints).

    Parameters
    ----------
    valid : array_like of bool, shape (ny, nx)
        Measured points.
    min_side : int
        Smallest accepted side (points).

    Returns
    -------
    (row0, col0, nrows, ncols) or None
        None when no such rectangle exists; ties go to the first found (top-most).
    """
    mask = np.asarray(valid, dtype=bool)
    ny, nx = mask.shape
    if mask.all():
        return (0, 0, ny, nx) if min(ny, nx) >= min_side else None
    heights = np.zeros(nx, dtype=np.int64)
    best: tuple[int, int, int, int] | None = None
    best_area = 0
    for j in range(ny):
        heights = np.where(mask[j], heights + 1, 0)
        if int(heights.max()) < min_side:
            continue
        stack: list[tuple[int, int]] = []  # (start column, height), heights increasing
        for i, h in enumerate([*heights.tolist(), 0]):
            start = i
            while stack and stack[-1][1] >= h:
                s, sh = stack.pop()
                width = i - s
                if sh >= min_side and width >= min_side and sh * width > best_area:
                    best_area = sh * width
                    best = (j - sh + 1, s, sh, width)
                start = s
            stack.append((start, h))
    return best


def _profile_psd_measured(
    z: FloatArray, valid: BoolArray, dx: float, window: str, band: tuple[float, float] | None
) -> PowerSpectrumFit:
    """PSD of the longest run of measured points (its mean removed)."""
    start, n = _longest_run(valid)
    if n < MIN_POINTS:
        raise TopographyError(
            f"psd: the longest run of measured points has {n} points, need {MIN_POINTS}"
        )
    run = z[start : start + n]
    fit = _profile_psd(run - np.mean(run), dx, window, band)
    region = (
        "all points (fully measured)"
        if n == z.size
        else "longest run of measured points, its mean removed"
    )
    return replace(fit, region=region, region_origin=(start,), region_shape=(n,))


def _map_psd_measured(
    h: FloatArray,
    valid: BoolArray,
    dy: float,
    dx: float,
    window: str,
    band: tuple[float, float] | None,
) -> PowerSpectrumFit:
    """PSD of the largest fully measured rectangle (its mean removed)."""
    rect = largest_measured_rectangle(valid, MIN_POINTS)
    used, threshold = _long_runs_x(valid)
    shortest = min((n for _, _, n in used), default=0)
    if rect is None or shortest > min(rect[2], rect[3]):
        # scattered gaps: the runs along x reach lower q than the rectangle (or it is none)
        return _rows_psd_measured(h, used, threshold, dx, window, band)
    j0, i0, nj, ni = rect
    block = h[j0 : j0 + nj, i0 : i0 + ni]
    fit = _map_psd(block - np.mean(block), dy, dx, window, band)
    region = (
        "all points (fully measured)"
        if (nj, ni) == h.shape
        else "largest fully measured rectangle, its mean removed"
    )
    return replace(fit, region=region, region_origin=(j0, i0), region_shape=(nj, ni))


def _long_runs_x(valid: BoolArray) -> tuple[list[tuple[int, int, int]], int]:
    """(row, start, length) of the runs of measured points along x at least
    :data:`SLICE_MIN_CHORD` × the longest run long (and >= :data:`MIN_POINTS`), and that
    length threshold."""
    runs = []
    for j in range(valid.shape[0]):
        starts, stops = _runs(valid[j])
        runs += [(j, a, b - a) for a, b in zip(starts.tolist(), stops.tolist(), strict=True)]
    longest = max((n for _, _, n in runs), default=0)
    threshold = max(MIN_POINTS, math.ceil(SLICE_MIN_CHORD * longest))
    return [(j, a, n) for j, a, n in runs if n >= threshold], threshold


def _rows_psd_measured(
    h: FloatArray,
    used: Sequence[tuple[int, int, int]],
    threshold: int,
    dx: float,
    window: str,
    band: tuple[float, float] | None,
) -> PowerSpectrumFit:
    """PSD of a map from the pooled 1D periodograms (:func:`_profile_psd`) of the long runs
    of measured points along x (:func:`_long_runs_x`), each with its mean removed; reported
    in the 1D convention. Used by :func:`_map_psd_measured` when scattered gaps leave no
    fully measured rectangle, or only one whose shorter side is shorter than those runs."""
    if not used:
        raise TopographyError(
            f"psd: no fully measured rectangle of {MIN_POINTS} x {MIN_POINTS} points and no run "
            f"of {MIN_POINTS} measured points along x (too many undefined points for a spectrum)"
        )
    segments = [h[j, a : a + n] - np.mean(h[j, a : a + n]) for j, a, n in used]
    fit = _profile_psd(segments, dx, window, band)
    shortest = min(n for _, _, n in used)
    return replace(
        fit,
        region=(
            f"scattered gaps: pooled 1D periodograms of the {len(used)} runs of measured "
            f"points along x with >= {threshold} points, each mean removed (1D convention; "
            "used when no fully measured rectangle has a shorter side this long)"
        ),
        region_origin=(),
        region_shape=(len(used), shortest),
    )


# ---------------------------------------------------------------------------
# form removal (least squares over the measured points)
# ---------------------------------------------------------------------------


def _normalised_axes(shape: tuple[int, ...]) -> list[FloatArray]:
    """t = 2 i/(n-1) - 1 per axis, broadcast to ``shape`` (axis order of ``shape``)."""
    grids = np.meshgrid(*[np.linspace(-1.0, 1.0, n) for n in shape], indexing="ij")
    return [np.asarray(g, dtype=float) for g in grids]


def _polynomial_form(h: FloatArray, valid: BoolArray, degree: int) -> tuple[FloatArray, FloatArray]:
    """(form on the whole grid, coefficients) of the least-squares polynomial of total degree
    ``degree`` over the measured points (coefficient order: see :class:`FormRemoval`)."""
    if h.ndim == 1:
        (t,) = _normalised_axes(h.shape)
        columns = [t**k for k in range(degree + 1)]
    else:
        ty, tx = _normalised_axes(h.shape)
        columns = [tx**i * ty**j for i in range(degree + 1) for j in range(degree + 1 - i)]
    design = np.stack([c[valid] for c in columns], axis=1)
    coeffs, *_ = np.linalg.lstsq(design, h[valid], rcond=None)
    form = sum((c * k for c, k in zip(columns, coeffs, strict=True)), np.zeros(h.shape))
    return np.asarray(form, dtype=float), np.asarray(coeffs, dtype=float)


def _points(h: FloatArray, valid: BoolArray, spacing: tuple[float, ...]) -> FloatArray:
    """Measured points as rows (x, z) (profiles) or (x, y, z) (maps), in m."""
    if h.ndim == 1:
        (i,) = np.nonzero(valid)
        return np.stack([i * spacing[0], h[valid]], axis=1)
    j, i = np.nonzero(valid)
    dy, dx = spacing
    return np.stack([i * dx, j * dy, h[valid]], axis=1)


def fit_sphere(points_m: ArrayLike) -> tuple[FloatArray, float]:
    """Least-squares (orthogonal distance) sphere or circle through points.

    Minimises Σ (|p_i - c| - R)² (ISO 25178-2 / ISO 10360 Gaussian associated sphere), started
    from the algebraic fit |p|² = 2 c·p + d (Kåsa), refined by Levenberg-Marquardt.

    Parameters
    ----------
    points_m : array_like, shape (n, k)
        Points (m), k = 2 (circle) or 3 (sphere), n > k + 1.

    Returns
    -------
    centre_m : ndarray, shape (k,)
        Fitted centre (m).
    radius_m : float
        Fitted radius (m).

    Raises
    ------
    TopographyError
        When the points determine no finite sphere (collinear / coplanar to rounding).

    References
    ----------
    I. Kåsa, "A circle fitting procedure and its error analysis", IEEE Trans. Instrum. Meas.
    25, 8 (1976); ISO 25178-2:2021 §3.1.9 (form removal by a least-squares sphere).
    """
    pts = np.asarray(points_m, dtype=float)
    origin = pts.mean(axis=0)
    scale = float(np.max(np.abs(pts - origin))) or 1.0
    p = (pts - origin) / scale  # well-conditioned unit box
    design = np.column_stack([2.0 * p, np.ones(len(p))])
    sol, *_ = np.linalg.lstsq(design, np.sum(p**2, axis=1), rcond=None)
    c0 = sol[:-1]
    r0_sq = float(sol[-1] + c0 @ c0)
    if not (np.all(np.isfinite(sol)) and r0_sq > 0.0):
        raise TopographyError("detrend: the points determine no sphere (no curvature)")

    def residual(theta: FloatArray) -> FloatArray:
        return np.asarray(np.linalg.norm(p - theta[:-1], axis=1) - theta[-1], dtype=float)

    def jacobian(theta: FloatArray) -> FloatArray:
        d = p - theta[:-1]
        r = np.linalg.norm(d, axis=1)
        r = np.where(r > 0, r, 1.0)
        return np.column_stack([-d / r[:, None], -np.ones(len(p))])

    x0 = np.append(c0, math.sqrt(r0_sq))
    fit = optimize.least_squares(residual, x0, jac=jacobian, method="lm", xtol=1e-14, ftol=1e-14)
    centre = fit.x[:-1] * scale + origin
    radius = abs(float(fit.x[-1])) * scale
    if not (np.all(np.isfinite(centre)) and math.isfinite(radius) and radius > 0):
        raise TopographyError("detrend: the sphere fit did not converge (no curvature)")
    return np.asarray(centre, dtype=float), radius


def _sphere_residual(
    h: FloatArray, valid: BoolArray, spacing: tuple[float, ...]
) -> tuple[FloatArray, FloatArray, float]:
    """(radial residual on the grid, centre, radius): outward-positive for a convex cap."""
    pts = _points(h, valid, spacing)
    centre, radius = fit_sphere(pts)
    dist = np.linalg.norm(pts - centre, axis=1)
    sign = 1.0 if centre[-1] < float(np.mean(pts[:, -1])) else -1.0  # centre below: convex
    out = np.full(h.shape, np.nan)
    out[valid] = sign * (dist - radius)
    return out, centre, radius


def _rms(values: FloatArray) -> float:
    return float(np.sqrt(np.mean(values**2)))


def remove_form(
    heights_m: FloatArray,
    valid: BoolArray,
    spacing_m: tuple[float, ...],
    detrend: str,
    degree: int | None = None,
) -> tuple[FloatArray, FormRemoval]:
    """Remove the form ``detrend`` from heights (module docstring), fitting measured points.

    Parameters
    ----------
    heights_m : ndarray
        ``(n,)`` or ``(ny, nx)`` heights (m); values where ``valid`` is False are ignored.
    valid : ndarray of bool
        Measured points.
    spacing_m : tuple of float
        ``(dx,)`` or ``(dy, dx)`` (m); used by the sphere fit.
    detrend : str
        One of :data:`DETREND_MODES`.
    degree : int, optional
        Polynomial degree, required by (and only allowed with) ``"polynomial"``.

    Returns
    -------
    residual_m : ndarray
        Heights minus the form (NaN at undefined points), m.
    form : FormRemoval
        What was removed.

    Raises
    ------
    ParameterError
        Naming ``detrend`` or ``degree``.
    TopographyError
        When a sphere is asked for and the points determine none.
    """
    _check_choice("detrend", detrend, DETREND_MODES)
    if detrend == "polynomial":
        if degree is None or isinstance(degree, bool) or not isinstance(degree, int | np.integer):
            raise ParameterError("degree", "an integer degree is required with detrend=polynomial")
        if not 0 <= degree <= MAX_POLYNOMIAL_DEGREE:
            raise ParameterError("degree", f"must be in 0..{MAX_POLYNOMIAL_DEGREE}, got {degree}")
    elif degree is not None:
        raise ParameterError("degree", f"only allowed with detrend=polynomial, not {detrend!r}")
    flat_kind = "line" if heights_m.ndim == 1 else "plane"
    measured = heights_m[valid]

    def polynomial(d: int, requested: str, reason: str) -> tuple[FloatArray, FormRemoval]:
        form, coeffs = _polynomial_form(np.where(valid, heights_m, 0.0), valid, d)
        kind = {0: "mean", 1: flat_kind}.get(d, "polynomial")
        removed = form[valid]
        residual = np.where(valid, heights_m - form, np.nan)
        return residual, FormRemoval(
            requested=requested,
            kind=kind,
            degree=d,
            coefficients=tuple(float(c) for c in coeffs),
            radius_m=None,
            centre_m=None,
            rms_removed_m=_rms(removed - np.mean(removed)),
            reason=reason,
        )

    def sphere(requested: str, reason: str) -> tuple[FloatArray, FormRemoval]:
        residual, centre, radius = _sphere_residual(heights_m, valid, spacing_m)
        removed = measured - residual[valid]
        return residual, FormRemoval(
            requested=requested,
            kind="sphere",
            degree=None,
            coefficients=(),
            radius_m=radius,
            centre_m=tuple(float(c) for c in centre),
            rms_removed_m=_rms(removed - np.mean(removed)),
            reason=reason,
        )

    if detrend == "sphere":
        return sphere(detrend, "requested")
    if detrend == "auto":
        flat = polynomial(1, detrend, "")
        rq_flat = _rms(flat[0][valid])
        try:
            curved = sphere(detrend, "")
        except TopographyError:
            return polynomial(1, detrend, f"auto: {flat_kind} (no sphere fits the points)")
        rq_sphere = _rms(curved[0][valid])
        verdict = rq_sphere < AUTO_CURVATURE_RATIO * rq_flat
        reason = (
            f"auto: sphere residual rms {rq_sphere:.4g} m {'<' if verdict else '>='} "
            f"{AUTO_CURVATURE_RATIO} x {flat_kind} residual rms {rq_flat:.4g} m: "
            + ("curvature significant, sphere removed" if verdict else f"{flat_kind} removed")
        )
        chosen = curved if verdict else flat
        return chosen[0], replace(chosen[1], reason=reason)
    d = {"mean": 0, "linear": 1, "plane": 1, "quadratic": 2}.get(detrend, degree)
    assert d is not None
    return polynomial(d, detrend, "requested")


def _run_excursions(z: FloatArray, valid: BoolArray, dx: float) -> list[_LineExcursions]:
    """Excursions of one line inside each of its runs of measured points."""
    starts, stops = _runs(valid)
    lines = []
    for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
        if b - a >= 2:
            line = _excursions(z[a:b], dx)
            lines.append(replace(line, up_centres=line.up_centres + a * dx))
    return lines


def _pooled(
    lines: Sequence[tuple[_LineExcursions, float, bool]],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """widths, heights, centres (x, y), valley widths, valley depths of lines, each given with
    its cross position (m) and whether it runs along x."""
    empty = np.empty(0)
    centres = [
        np.stack(
            [line.up_centres, np.full(line.up_centres.size, pos)]
            if along_x
            else [np.full(line.up_centres.size, pos), line.up_centres],
            axis=1,
        )
        for line, pos, along_x in lines
    ]
    return (
        np.concatenate([empty, *[line.up_widths for line, _, _ in lines]]),
        np.concatenate([empty, *[line.up_heights for line, _, _ in lines]]),
        np.concatenate([np.empty((0, 2)), *centres], axis=0),
        np.concatenate([empty, *[line.down_widths for line, _, _ in lines]]),
        np.concatenate([empty, *[line.down_depths for line, _, _ in lines]]),
    )


PROFILE_DENSITY_ASSUMPTION = (
    "profile: n_2D = n_1D^2 (isotropic surface, asperities on a square lattice of the 1D spacing)"
)


def _profile_asperities(z: FloatArray, valid: BoolArray, dx: float) -> AsperityDescriptors:
    lines = _run_excursions(z, valid, dx)
    n1, span = _density(lines)
    widths, heights, centres, v_widths, v_depths = _pooled([(ln, 0.0, True) for ln in lines])
    return AsperityDescriptors(
        widths_m=widths,
        heights_m=heights,
        centres_m=centres,
        valley_widths_m=v_widths,
        valley_depths_m=v_depths,
        scan_length_m=span,
        number_density_m=n1,
        number_density_m2=n1**2,
        density_assumption=PROFILE_DENSITY_ASSUMPTION,
        fraction_above_mean=float(np.mean(z[valid] > 0.0)),
    )


def _map_asperities(h: FloatArray, valid: BoolArray, dy: float, dx: float) -> AsperityDescriptors:
    ny, nx = h.shape
    rows = [(ln, j * dy, True) for j in range(ny) for ln in _run_excursions(h[j], valid[j], dx)]
    cols = [
        (ln, i * dx, False) for i in range(nx) for ln in _run_excursions(h[:, i], valid[:, i], dy)
    ]
    n_x, span_x = _density([ln for ln, _, _ in rows])
    n_y, span_y = _density([ln for ln, _, _ in cols])
    widths, heights, centres, v_widths, v_depths = _pooled(rows + cols)
    return AsperityDescriptors(
        widths_m=widths,
        heights_m=heights,
        centres_m=centres,
        valley_widths_m=v_widths,
        valley_depths_m=v_depths,
        scan_length_m=span_x + span_y,
        number_density_m=math.sqrt(n_x * n_y),
        number_density_m2=n_x * n_y,
        density_assumption=(
            f"map: n_2D = n_x * n_y from rows (n_x = {n_x:.6g} /m) and columns "
            f"(n_y = {n_y:.6g} /m); equals n_1D^2 for an isotropic surface"
        ),
        fraction_above_mean=float(np.mean(h[valid] > 0.0)),
    )


def _check_not_flat(name: str, z: FloatArray, raw: FloatArray) -> float:
    """Rq of the measured residual ``z``; error when it vanishes against the raw heights."""
    rq = _rms(z)
    scale = float(np.max(np.abs(raw)))
    if rq == 0.0 or rq <= 1e-12 * scale:
        raise TopographyError(f"{name}: the heights are constant after detrending (Rq = 0)")
    return rq


def _rms_pairs(diffs: FloatArray, pairs: BoolArray, name: str) -> float:
    if not pairs.any():
        raise TopographyError(f"{name}: no two neighbouring points are both measured (no slope)")
    return _rms(diffs[pairs])


def _map_spacing(spacing_m: float | tuple[float, float]) -> tuple[float, float]:
    sp = check_positive("spacing_m", spacing_m).reshape(-1)
    if sp.size == 1:
        return float(sp[0]), float(sp[0])
    if sp.size == 2:
        return float(sp[0]), float(sp[1])
    raise ParameterError("spacing_m", f"must be one value or (dy, dx), got {sp.size} values")


def _profile_from_residual(
    z: FloatArray,
    valid: BoolArray,
    raw: FloatArray,
    dx: float,
    *,
    detrend: str,
    form: FormRemoval,
    window: str,
    band: tuple[float, float] | None,
    name: str = "z_m",
) -> TopographyDescriptors:
    rq = _check_not_flat(name, z[valid], raw[valid])
    slope = _rms_pairs(np.diff(z) / dx, valid[1:] & valid[:-1], name)
    return TopographyDescriptors(
        kind="profile",
        shape=(int(z.size),),
        spacing_m=(dx,),
        detrend=detrend,
        ra_m=float(np.mean(np.abs(z[valid]))),
        rq_m=rq,
        rms_slope=slope,
        rms_gradient=math.sqrt(2.0) * slope,
        rms_gradient_measured=False,
        psd=_profile_psd_measured(z, valid, dx, window, band),
        asperities=_profile_asperities(z, valid, dx),
        form=form,
        n_measured=int(np.count_nonzero(valid)),
    )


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
    degree: int | None = None,
) -> TopographyDescriptors:
    """Descriptors of a 1D profile z(x) on a uniform grid.

    Parameters
    ----------
    z_m : array_like or numpy.ma.MaskedArray, shape (n,)
        Heights (m), n >= :data:`MIN_POINTS`; masked points are undefined (not measured), every
        other value must be finite.
    spacing_m : float
        Grid spacing Δx (m), > 0.
    band : (float, float), optional
        Fit band (q_min, q_max) in rad/m; default (4 · 2π/L, π/(2Δx)), L the length of the
        longest measured run (the whole profile when nothing is undefined).
    detrend : str
        Form removed before everything else (:data:`DETREND_MODES`; default: the mean only).
    window : {"hann", "none"}
        Window for the PSD (``"none"`` only for periodic profiles).
    degree : int, optional
        Polynomial degree with ``detrend="polynomial"``.

    Returns
    -------
    TopographyDescriptors
        With ``kind="profile"``; ``psd.spectrum`` is the 1D PSD, ``psd.c0`` Persson's 2D C0.

    Raises
    ------
    ParameterError
        Naming ``z_m``, ``spacing_m``, ``band``, ``detrend``, ``degree`` or ``window``.
    TopographyError
        For a constant profile, too few spectrum bins in the band, or no run of
        :data:`MIN_POINTS` measured points.

    References
    ----------
    Paper §2.1; ISO 4287:1997 (Ra, Rq, RΔq about the least-squares mean line).
    """
    raw, valid = _as_masked("z_m", z_m, 1)
    dx = float(check_positive("spacing_m", spacing_m))
    _check_choice("window", window, WINDOWS)
    fit_band = _check_band(band)
    z, form = remove_form(raw, valid, (dx,), detrend, degree)
    return _profile_from_residual(
        z, valid, raw, dx, detrend=detrend, form=form, window=window, band=fit_band
    )


def map_descriptors(
    heights_m: ArrayLike,
    spacing_m: float | tuple[float, float],
    *,
    band: tuple[float, float] | None = None,
    detrend: str = "mean",
    window: str = "hann",
    degree: int | None = None,
) -> TopographyDescriptors:
    """Descriptors of a 2D height map h[y, x] on a uniform grid.

    Parameters
    ----------
    heights_m : array_like or numpy.ma.MaskedArray, shape (ny, nx)
        Heights (m), row index = y, column index = x; at least :data:`MIN_POINTS` per side;
        masked points are undefined (not measured).
    spacing_m : float or (float, float)
        Pixel size (dy, dx) in m, or one value for square pixels.
    band : (float, float), optional
        Fit band in rad/m; default (4 · 2π/min(Lx, Ly), π/(2 max(dx, dy))) of the largest
        fully measured rectangle (the whole map when nothing is undefined).
    detrend : str
        Form removed first (:data:`DETREND_MODES`; default: the mean only).
    window : {"hann", "none"}
        Separable Hann window (normalised to mean square 1) or none (periodic maps).
    degree : int, optional
        Polynomial degree with ``detrend="polynomial"``.

    Returns
    -------
    TopographyDescriptors
        With ``kind="map"``: ``rms_slope`` along x (all rows), ``rms_gradient`` measured,
        ``psd.spectrum`` the radially averaged 2D Persson spectrum.

    Raises
    ------
    ParameterError
        Naming ``heights_m``, ``spacing_m``, ``band``, ``detrend``, ``degree`` or ``window``.
    TopographyError
        For a constant map, too few spectrum bins in the band, or no fully measured
        rectangle of :data:`MIN_POINTS` × :data:`MIN_POINTS` points.

    References
    ----------
    Paper §2.1; ISO 25178-2:2021 (Sa, Sq, Sdq after the F-operator).
    """
    raw, valid = _as_masked("heights_m", heights_m, 2)
    dy, dx = _map_spacing(spacing_m)
    _check_choice("window", window, WINDOWS)
    fit_band = _check_band(band)
    h, form = remove_form(raw, valid, (dy, dx), detrend, degree)
    rq = _check_not_flat("heights_m", h[valid], raw[valid])
    sx = np.diff(h, axis=1) / dx  # (ny, nx-1)
    sy = np.diff(h, axis=0) / dy  # (ny-1, nx)
    px = valid[:, 1:] & valid[:, :-1]
    py = valid[1:, :] & valid[:-1, :]
    cells = px[:-1, :] & py[:, :-1]
    gradient = math.sqrt(
        _rms_pairs(sx[:-1, :], cells, "heights_m") ** 2 + _rms(sy[:, :-1][cells]) ** 2
    )
    return TopographyDescriptors(
        kind="map",
        shape=(int(h.shape[0]), int(h.shape[1])),
        spacing_m=(dy, dx),
        detrend=detrend,
        ra_m=float(np.mean(np.abs(h[valid]))),
        rq_m=rq,
        rms_slope=_rms_pairs(sx, px, "heights_m"),
        rms_gradient=gradient,
        rms_gradient_measured=True,
        psd=_map_psd_measured(h, valid, dy, dx, window, fit_band),
        asperities=_map_asperities(h, valid, dy, dx),
        form=form,
        n_measured=int(np.count_nonzero(valid)),
    )


# ---------------------------------------------------------------------------
# the paper's procedure: 1D slices through the top of a 2D scan
# ---------------------------------------------------------------------------


PROFILE_STATISTICS = ("ra_m", "rq_m", "rms_slope", "rms_gradient", "hurst", "c0")
"""Per-slice statistics summarised as mean ± std by :meth:`ProfileSetDescriptors.statistic`."""


@dataclass(frozen=True, eq=False)
class ProfileSetDescriptors:
    """The paper's procedure (§2.1): 1D profiles sliced from a 2D map after its form removal.

    Parameters
    ----------
    shape, spacing_m : tuple
        ``(ny, nx)`` and ``(dy, dx)`` (m) of the map.
    form : FormRemoval
        The 2D form removed from the whole map before slicing (a sphere for a particle).
    rows : tuple of int
        Row indices of the slices (y = row × dy); each slice runs along x.
    selection : str
        How the rows were chosen.
    profiles : tuple of TopographyDescriptors
        One profile per slice, each with its own mean subtracted (the paper's mean line).
    psd : PowerSpectrumFit
        One fit of the *averaged* 1D spectrum of the slices (the paper fits the mean
        spectrum): each slice contributes the centred window of its longest measured run with
        the length of the shortest of those runs, so all share one q grid; the bias
        correction counts every slice's periodogram values.
    asperities : AsperityDescriptors
        Asperities of all slices pooled; density = (complete excursions) / (2 × total span),
        n_2D = n_1D² (:data:`PROFILE_DENSITY_ASSUMPTION`).
    """

    shape: tuple[int, int]
    spacing_m: tuple[float, float]
    form: FormRemoval
    rows: tuple[int, ...]
    selection: str
    profiles: tuple[TopographyDescriptors, ...]
    psd: PowerSpectrumFit
    asperities: AsperityDescriptors

    def values(self, statistic: str) -> FloatArray:
        """Per-slice values of one of :data:`PROFILE_STATISTICS`."""
        _check_choice("statistic", statistic, PROFILE_STATISTICS)
        if statistic in ("hurst", "c0"):
            return np.array([getattr(p.psd, statistic) for p in self.profiles])
        return np.array([getattr(p, statistic) for p in self.profiles])

    def statistic(self, statistic: str) -> tuple[float, float]:
        """(mean, population std) over the slices of one of :data:`PROFILE_STATISTICS`."""
        v = self.values(statistic)
        return float(np.mean(v)), float(np.std(v))

    def to_roughness(
        self, name: str = "", *, shape: str = "hemisphere", coverage: float = 0.5
    ) -> Roughness:
        """The reconstruction input from the slices: Ra, Rq and the isotropic gradient
        estimate (√2 × profile slope) averaged over the slices, the averaged-spectrum fit
        ``psd``, the pooled ``asperities``; otherwise the rule of
        :meth:`TopographyDescriptors.to_roughness`.

        Raises
        ------
        TopographyError
            With fewer than 2 asperities in all slices together.
        """
        form = self.form
        radius = f", fitted radius {form.radius_m:.4g} m" if form.radius_m is not None else ""
        notes = (
            f"paper procedure: {len(self.profiles)} slices along x of a "
            f"{self.shape[0]} x {self.shape[1]} map after {form.kind} removal{radius}; "
            f"{self.asperities.count} asperities, averaged-spectrum H = {self.psd.hurst:.3f} "
            f"over {self.psd.q_min_m_inv:.4g}..{self.psd.q_max_m_inv:.4g} rad/m, rms_slope = "
            "sqrt(2) x mean profile slope"
        )
        return _make_roughness(
            name,
            shape,
            coverage,
            ra_m=self.statistic("ra_m")[0],
            rq_m=self.statistic("rq_m")[0],
            rms_gradient=self.statistic("rms_gradient")[0],
            psd=self.psd,
            asperities=self.asperities,
            notes=notes,
        )


def profile_slices_descriptors(
    heights_m: ArrayLike,
    spacing_m: float | tuple[float, float],
    n_profiles: int,
    *,
    band: tuple[float, float] | None = None,
    detrend: str = "sphere",
    window: str = "hann",
    degree: int | None = None,
) -> ProfileSetDescriptors:
    """The paper's procedure for a 2D scan: form removal, then N 1D profiles through the top.

    The form (default: the least-squares sphere) is fitted to all measured points and
    removed; the rows whose longest measured run is >= :data:`SLICE_MIN_CHORD` × the longest
    of any row (and >= :data:`MIN_POINTS`) are the ones "through the top" (for a particle cap:
    the central band, |y - y_c| <= (√3/2) × the measured radius); ``n_profiles`` of them,
    evenly spaced, are analysed as 1D profiles (their own mean subtracted, measured points
    only).

    Parameters
    ----------
    heights_m : array_like or numpy.ma.MaskedArray, shape (ny, nx)
        Heights (m), as :func:`map_descriptors`.
    spacing_m : float or (float, float)
        Pixel size (dy, dx) in m.
    n_profiles : int
        Number of slices N >= 1.
    band : (float, float), optional
        Fit band (rad/m) of the per-slice and the averaged spectra (default: each one's own).
    detrend : str
        2D form removed first (:data:`DETREND_MODES`; default: sphere).
    window : {"hann", "none"}
        PSD window.
    degree : int, optional
        Polynomial degree with ``detrend="polynomial"``.

    Returns
    -------
    ProfileSetDescriptors

    Raises
    ------
    ParameterError
        Naming ``profiles`` (not a positive integer, or more than the qualifying rows), or as
        :func:`map_descriptors`.
    TopographyError
        As :func:`profile_descriptors` for a slice.

    References
    ----------
    Paper §2.1 ("slices through this topological data yield one-dimensional profiles").
    """
    if isinstance(n_profiles, bool) or not isinstance(n_profiles, int | np.integer):
        raise ParameterError("profiles", f"must be an integer, got {n_profiles!r}")
    if n_profiles < 1:
        raise ParameterError("profiles", f"must be >= 1, got {n_profiles}")
    raw, valid = _as_masked("heights_m", heights_m, 2)
    dy, dx = _map_spacing(spacing_m)
    _check_choice("window", window, WINDOWS)
    fit_band = _check_band(band)
    h, form = remove_form(raw, valid, (dy, dx), detrend, degree)
    runs = [_longest_run(valid[j]) for j in range(h.shape[0])]
    longest = max(n for _, n in runs)
    threshold = max(MIN_POINTS, math.ceil(SLICE_MIN_CHORD * longest))
    candidates = [j for j, (_, n) in enumerate(runs) if n >= threshold]
    if len(candidates) < n_profiles:
        raise ParameterError(
            "profiles",
            f"asked for {n_profiles} slices, but only {len(candidates)} rows have a measured "
            f"run of >= {threshold} points (>= {SLICE_MIN_CHORD} x the longest, {longest})",
        )
    picks = np.round(np.linspace(0, len(candidates) - 1, n_profiles)).astype(int)
    rows = tuple(candidates[int(k)] for k in picks)
    profiles = []
    for j in rows:
        line, ok = h[j], valid[j]
        mean = float(np.mean(line[ok]))
        slice_form = FormRemoval(
            requested="mean",
            kind="mean",
            degree=0,
            coefficients=(mean,),
            radius_m=None,
            centre_m=None,
            rms_removed_m=0.0,
            reason=f"slice of the map after its {form.kind} removal; the slice's mean removed",
        )
        profiles.append(
            _profile_from_residual(
                np.where(ok, line - mean, np.nan),
                ok,
                raw[j],
                dx,
                detrend="mean",
                form=slice_form,
                window=window,
                band=fit_band,
                name=f"heights_m[{j}]",
            )
        )
    common = min(p.psd.region_shape[0] for p in profiles)
    windows = [p.psd.region_origin[0] + (p.psd.region_shape[0] - common) // 2 for p in profiles]
    stack = np.stack(
        [
            h[j, s : s + common] - np.mean(h[j, s : s + common])
            for j, s in zip(rows, windows, strict=True)
        ]
    )
    psd = replace(
        _profile_psd(stack, dx, window, fit_band),
        region=(
            f"averaged spectrum of {len(rows)} slices, each the centred {common}-point window "
            "of its longest measured run, its mean removed"
        ),
        region_origin=(min(windows),),
        region_shape=(common,),
    )
    lines = [(p.asperities, p.asperities.scan_length_m) for p in profiles]
    span = sum(s for _, s in lines)
    n1 = sum(a.number_density_m * s for a, s in lines) / span if span > 0 else 0.0
    asperities = AsperityDescriptors(
        widths_m=np.concatenate([p.asperities.widths_m for p in profiles]),
        heights_m=np.concatenate([p.asperities.heights_m for p in profiles]),
        centres_m=np.concatenate(
            [
                np.stack([p.asperities.centres_m[:, 0], np.full(p.asperities.count, j * dy)], 1)
                for p, j in zip(profiles, rows, strict=True)
            ]
        ),
        valley_widths_m=np.concatenate([p.asperities.valley_widths_m for p in profiles]),
        valley_depths_m=np.concatenate([p.asperities.valley_depths_m for p in profiles]),
        scan_length_m=span,
        number_density_m=n1,
        number_density_m2=n1**2,
        density_assumption=PROFILE_DENSITY_ASSUMPTION,
        fraction_above_mean=sum(p.asperities.fraction_above_mean * p.n_measured for p in profiles)
        / sum(p.n_measured for p in profiles),
    )
    return ProfileSetDescriptors(
        shape=(int(h.shape[0]), int(h.shape[1])),
        spacing_m=(dy, dx),
        form=form,
        rows=rows,
        selection=(
            f"{n_profiles} rows evenly spaced among the {len(candidates)} rows whose longest "
            f"measured run is >= {threshold} points ({SLICE_MIN_CHORD} x the longest, {longest})"
        ),
        profiles=tuple(profiles),
        psd=psd,
        asperities=asperities,
    )
