"""Statistical reconstruction of a rough surface: smooth core + macro-asperities (paper §2.2).

What is built
-------------
A *pattern* of non-overlapping asperities on a disk of radius ``cap_radius_m`` in the tangent
plane at the contact pole. Each asperity is a half-spheroid with base radius b (in the plane of
the core surface) and height a (normal to it); a hemisphere has a = b = r. On a spherical core
(``roughcharge.core.contact``) the pattern is wrapped around the pole by arc length (azimuthal
equidistant
map), on a flat plane (§3.2 plate experiments) it is used as is.

Procedure (docs/model.md §2)
-------------------------
1. Sizes are sampled (Gaussian calibrated from Ra/Rq alone, or resampled from measured
   mean-line-crossing widths/heights) until the sampled footprints cover the target fraction
   ``coverage`` of the seeded disk.
2. They are placed **largest first**; each asperity gets up to ``tries`` uniformly random darts
   (the whole footprint inside the disk) and takes the first that overlaps no placed asperity;
   smaller ones therefore fill the voids. An asperity whose darts all fail is dropped. Ranks are
   processed in blocks of ``block`` that are placed concurrently: a dart that passes the check
   against the placed set but collides with a larger asperity's dart of the same block retries.
   The result never has overlaps.
3. The achieved Ra, Rq of the seeded disk are computed exactly (closed-form height moments of
   half-spheroids on a flat reference, see :func:`layer_moments`) and returned.

Mean surface and radii
----------------------
The asperity layer has mean height h̄ above the core; the **mean surface** lies h̄ above the core,
and the radius a simulator sends (DEM radius) is the mean-surface radius R. The core radius is
r_core = R - h̄ and the mass is ρ 4/3 π R³. (The paper places the core "one mean asperity size
below the mean surface"; defining it through h̄ makes the mean surface coincide with R exactly.)

Determinism
-----------
Surface k of a seed is generated from ``numpy.random.default_rng([seed, k])`` alone, and the
vectorised algorithm treats surfaces independently, so any split of an ensemble into batches
gives bit-identical surfaces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr, ndtri

from . import kernels
from .exceptions import ParameterError, ReconstructionError, check_positive, check_range
from .roughness import Roughness

FloatArray = NDArray[np.float64]

#: Gaussian sizes are truncated to mean × (1 ± TRUNCATION × cv), and never below this fraction
#: of the mean (an asperity must have a finite size).
TRUNCATION = 2.5
_F32_MARGIN = np.float32(1.0 + 1e-4)
MIN_SIZE_FRACTION = 0.1
#: Asperities a grid cell holds; a dart into a full cell is rejected (conservative: never an
#: overlap, the asperity retries).
CELL_SLOTS = 4


@dataclass(frozen=True)
class SizeModel:
    """Distribution of asperity base radii b and heights a (m).

    ``kind`` is ``"gaussian"`` (truncated normal of b with mean ``mean_m`` and coefficient of
    variation ``cv``; a = aspect × b) or ``"empirical"`` (bootstrap of measured (b, a) pairs,
    scaled by ``scale``).
    """

    kind: str
    mean_m: float
    cv: float
    aspect: float
    coverage: float
    widths_m: tuple[float, ...] = ()
    heights_m: tuple[float, ...] = ()
    scale: float = 1.0

    @property
    def b_bounds_m(self) -> tuple[float, float]:
        """(smallest, largest) possible base radius (m)."""
        if self.kind == "gaussian":
            lo = max(MIN_SIZE_FRACTION, 1.0 - TRUNCATION * self.cv) * self.mean_m
            hi = (1.0 + TRUNCATION * self.cv) * self.mean_m
            return lo, hi
        b = np.asarray(self.widths_m) / 2.0 * self.scale
        return float(b.min()), float(b.max())

    @property
    def a_max_m(self) -> float:
        """Largest possible asperity height (m)."""
        if self.kind == "gaussian":
            return self.b_bounds_m[1] * self.aspect
        if self.heights_m:
            return float(max(self.heights_m)) * self.scale
        return self.b_bounds_m[1] * self.aspect

    def sample(self, u: FloatArray, u_pair: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Map uniforms in (0, 1) to (b, a) arrays (m), deterministically."""
        if self.kind == "gaussian":
            lo, hi = self.b_bounds_m
            s = self.cv * self.mean_m
            if s == 0.0:
                b = np.full_like(u, self.mean_m)
            else:
                plo = ndtr((lo - self.mean_m) / s)
                phi = ndtr((hi - self.mean_m) / s)
                b = self.mean_m + s * ndtri(plo + u * (phi - plo))
            return b, b * self.aspect
        w = np.asarray(self.widths_m)
        idx = np.minimum((u_pair * w.size).astype(np.int64), w.size - 1)
        b = w[idx] / 2.0 * self.scale
        if self.heights_m:
            a = np.asarray(self.heights_m)[idx] * self.scale
        else:
            a = b * self.aspect
        return b, a

    def moments(self, n: int = 4001) -> tuple[float, float, float]:
        """E[π b²], E[2π a b²/3], E[π a² b²/2] of one asperity (quadrature over the sizes)."""
        u = (np.arange(n) + 0.5) / n
        b, a = self.sample(u, u)
        return (
            float(np.mean(math.pi * b**2)),
            float(np.mean(2.0 * math.pi * a * b**2 / 3.0)),
            float(np.mean(math.pi * a**2 * b**2 / 2.0)),
        )


def layer_moments(
    b_m: FloatArray, a_m: FloatArray, area_m2: float | FloatArray, axis: int = 0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact mean height, Ra and Rq (m) of half-spheroids on a flat reference of given area.

    Heights h(ρ) = a √(1 - ρ²/b²) inside each footprint, 0 outside (docs/model.md §2). With
    ∫h dA = 2π a b²/3 and ∫h² dA = π a² b²/2, the mean is h̄ = Σ 2π a b²/3 / A and
    Rq² = Σ π a² b²/2 / A - h̄². Ra = ⟨|h - h̄|⟩ uses, per footprint,
    ∫|h - h̄| dA = 2π a b²/3 - π b² h̄ + 2π b² h̄³/(3 a²) if a > h̄, else π b² h̄ - 2π a b²/3.

    Parameters
    ----------
    b_m, a_m : ndarray
        Base radii and heights (m); entries with b = 0 are ignored (padding).
    area_m2 : float or ndarray
        Reference area A (m²) per surface.
    axis : int
        Axis over which asperities are summed (surfaces along the others).

    Returns
    -------
    mean_height_m, ra_m, rq_m : ndarray
    """
    area = np.asarray(area_m2, dtype=float)
    b2 = b_m * b_m
    vol = np.sum(2.0 * math.pi * a_m * b2 / 3.0, axis=axis)
    mean = vol / area
    sq = np.sum(math.pi * a_m * a_m * b2 / 2.0, axis=axis)
    rq = np.sqrt(np.maximum(sq / area - mean**2, 0.0))
    m = np.expand_dims(mean, axis)
    safe_a = np.where(a_m > 0, a_m, 1.0)
    above = (
        2.0 * math.pi * a_m * b2 / 3.0
        - math.pi * b2 * m
        + 2.0 * math.pi * b2 * m**3 / (3.0 * safe_a**2)
    )
    below = math.pi * b2 * m - 2.0 * math.pi * a_m * b2 / 3.0
    per = np.where(a_m > m, above, below)
    footprint = np.sum(math.pi * b2, axis=axis)
    ra = ((area - footprint) * mean + np.sum(np.where(b_m > 0, per, 0.0), axis=axis)) / area
    return mean, ra, rq


def _predicted_ratio(model: SizeModel) -> tuple[float, float]:
    """Predicted (Ra/mean_b, Rq/mean_b) of an infinite layer with this size model."""
    fp, vol, sq = model.moments()
    n = model.coverage / fp  # asperities per m²
    mean = n * vol
    rq = math.sqrt(max(n * sq - mean**2, 0.0))
    u = (np.arange(4001) + 0.5) / 4001
    b, a = model.sample(u, u)
    b2 = b * b
    m = mean
    above = 2 * math.pi * a * b2 / 3 - math.pi * b2 * m + 2 * math.pi * b2 * m**3 / (3 * a**2)
    below = math.pi * b2 * m - 2 * math.pi * a * b2 / 3
    per = float(np.mean(np.where(a > m, above, below)))
    ra = (1.0 - model.coverage) * mean + n * per
    return ra / model.mean_m if model.kind == "gaussian" else ra, (
        rq / model.mean_m if model.kind == "gaussian" else rq
    )


@lru_cache(maxsize=256)
def calibrate_size_model(roughness: Roughness) -> SizeModel:
    """Choose the size distribution so that the layer's expected Ra and Rq match the target.

    Gaussian sizes (no measured statistics, paper §2.1 "final note"): Ra/Rq of the layer is
    scale-free and falls with the size dispersion, so the coefficient of variation ``cv`` is found
    by bisection on Ra/Rq at the target coverage, and the mean size then from Rq. If the ratio is
    out of reach at that coverage, the coverage is adjusted within [0.05, 0.7] at the nearest cv
    bound. Measured sizes: the coverage is calibrated so that Rq matches; Ra follows from the
    measured shapes (reported, not forced).

    Raises
    ------
    ReconstructionError
        When no size model in the allowed range reaches the target.
    """
    target = roughness.ra_m / roughness.rq_m
    aspect = 1.0 if roughness.shape == "hemisphere" else roughness.aspect_ratio
    if roughness.asperities is not None:
        widths = tuple(float(w) for w in roughness.asperities.widths_m)
        heights = (
            tuple(float(h) for h in roughness.asperities.heights_m)
            if roughness.asperities.heights_m is not None and roughness.shape == "spheroid"
            else ()
        )
        if roughness.shape == "hemisphere":
            heights = ()

        def rq_at(cov: float) -> float:
            sm = SizeModel(
                "empirical", float(np.mean(widths)) / 2, 0.0, aspect, cov, widths, heights
            )
            return _predicted_ratio(sm)[1]

        lo, hi = 0.02, 0.7
        if not rq_at(lo) <= roughness.rq_m <= rq_at(hi):
            # sizes measured at another scale: keep the target coverage and rescale
            cov0 = 0.5 if roughness.coverage is None else roughness.coverage
            sm = SizeModel(
                "empirical", float(np.mean(widths)) / 2, 0.0, aspect, cov0, widths, heights
            )
            scale = roughness.rq_m / _predicted_ratio(sm)[1]
            return SizeModel(
                "empirical", sm.mean_m * scale, 0.0, aspect, cov0, widths, heights, scale
            )
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if rq_at(mid) < roughness.rq_m:
                lo = mid
            else:
                hi = mid
        cov = 0.5 * (lo + hi)
        return SizeModel("empirical", float(np.mean(widths)) / 2, 0.0, aspect, cov, widths, heights)

    def ratio(cv: float, cov: float) -> float:
        ra, rq = _predicted_ratio(SizeModel("gaussian", 1.0, cv, aspect, cov))
        return ra / rq

    def bisect(f: object, lo: float, hi: float) -> float:
        fn = f  # f(lo) < 0 < f(hi) or reverse
        flo = fn(lo)  # type: ignore[operator]
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            fm = fn(mid)  # type: ignore[operator]
            if (fm < 0) == (flo < 0):
                lo, flo = mid, fm
            else:
                hi = mid
        return 0.5 * (lo + hi)

    if roughness.coverage is not None:
        cov = roughness.coverage
        r0, r1 = ratio(0.0, cov), ratio(0.8, cov)  # Ra/Rq falls with the spread
        if not r1 <= target <= r0:
            raise ReconstructionError(
                f"Ra/Rq = {target:.3f} is out of reach at coverage {cov}: {roughness.shape} "
                f"asperities give {r1:.3f}..{r0:.3f}; leave coverage unset to calibrate it"
            )
        cv = bisect(lambda c: ratio(c, cov) - target, 0.0, 0.8)
    else:
        # fixed spread, coverage on the rising branch (sparse → denser layers raise Ra/Rq)
        preferred = 0.3 if roughness.size_cv is None else roughness.size_cv
        grid = np.linspace(0.05, 0.7, 27)
        others = {round(float(c), 3) for c in np.linspace(0.0, 0.8, 17)}
        candidates = [preferred, *sorted(others, key=lambda c: abs(c - preferred))]
        for cv in candidates:
            if roughness.size_cv is not None and cv != preferred:
                break
            vals = np.array([ratio(cv, c) for c in grid])
            peak = int(np.argmax(vals))
            if vals[0] <= target <= vals[peak]:
                hi_i = int(np.argmax(vals[: peak + 1] >= target))
                lo_c = float(grid[max(hi_i - 1, 0)])
                hi_c = float(grid[hi_i])
                cv_now = cv
                cov = (
                    lo_c
                    if lo_c == hi_c
                    else bisect(lambda c, cv_now=cv_now: ratio(cv_now, c) - target, lo_c, hi_c)
                )
                break
        else:
            raise ReconstructionError(
                f"Ra/Rq = {target:.3f} is out of reach of {roughness.shape} asperities"
            )
        if roughness.size_cv is not None and cv != preferred:
            raise ReconstructionError(
                f"Ra/Rq = {target:.3f} is out of reach with size_cv = {preferred}"
            )
    _, rq_unit = _predicted_ratio(SizeModel("gaussian", 1.0, cv, aspect, cov))
    mean = roughness.rq_m / rq_unit
    return SizeModel("gaussian", mean, cv, aspect, cov)


@dataclass(frozen=True)
class SurfaceSet:
    """A batch of reconstructed surfaces. Asperity arrays have shape (n_max, n_surfaces).

    Padding entries (``valid`` False) have b = a = 0 and positions at the origin.

    Attributes
    ----------
    x_m, y_m : ndarray
        Asperity centres in the tangent plane (m), pole at (0, 0).
    base_radius_m, height_m : ndarray
        b and a of each half-spheroid (m); hemispheres have a = b.
    valid : ndarray of bool
        Placed asperities.
    order : ndarray of int
        Seeding order (0 = placed first, the largest; -1 for padding). Rows are sorted by
        distance from the pole, padding last.
    cap_radius_m : float
        Radius of the seeded disk (m).
    mean_height_m, achieved_ra_m, achieved_rq_m, coverage : ndarray (n_surfaces,)
        Exact layer statistics over the seeded disk.
    shape : str
        "hemisphere" or "spheroid".
    first_index : int
        Index of the first surface in the ensemble.
    rho_m : ndarray or None
        Distance of each centre from the pole, ``hypot(x_m, y_m)`` (m; 0 for padding), as
        computed for the row order; None: computed where needed.
    """

    x_m: FloatArray
    y_m: FloatArray
    base_radius_m: FloatArray
    height_m: FloatArray
    valid: NDArray[np.bool_]
    order: NDArray[np.int64]
    cap_radius_m: float
    mean_height_m: FloatArray
    achieved_ra_m: FloatArray
    achieved_rq_m: FloatArray
    coverage: FloatArray
    shape: str
    first_index: int
    rho_m: FloatArray | None = None

    @property
    def n_surfaces(self) -> int:
        """Number of surfaces in the batch."""
        return int(self.x_m.shape[1])


def cap_radius_for(
    core_radius_m: float, max_penetration_m: float, max_height_m: float, margin: float = 1.05
) -> float:
    """Tangent-plane radius of the seeded cap so that its edge never touches the wall (m).

    The core surface at arc distance s from the pole lies r(1 - cos(s/r)) above the pole; the cap
    must reach where that exceeds the largest plane position plus the tallest asperity
    (docs/model.md §2: "seed only the cap that can touch the wall").
    """
    need = margin * (max_penetration_m + max_height_m)
    if need >= core_radius_m:
        return core_radius_m * math.pi / 2
    return core_radius_m * math.acos(1.0 - need / core_radius_m)


def reconstruct(
    roughness: Roughness,
    *,
    cap_radius_m: float,
    surfaces: int,
    seed: int,
    first_index: int = 0,
    tries: int = 8,
    block: int = 16,
) -> SurfaceSet:
    """Reconstruct ``surfaces`` rough patterns on a disk of radius ``cap_radius_m`` (paper §2.2).

    Parameters
    ----------
    roughness : Roughness
        Target descriptors (Ra, Rq, shape, optional measured sizes, coverage).
    cap_radius_m : float
        Radius (m) of the seeded disk in the tangent plane.
    surfaces : int
        Number of surfaces to build.
    seed : int
        Ensemble seed; surface k uses ``default_rng([seed, k])``.
    first_index : int
        Index k of the first surface (for batches of a larger ensemble).
    tries : int
        Darts per asperity before it is dropped.
    block : int
        Ranks placed concurrently per step (speed only; placement stays overlap-free).

    Returns
    -------
    SurfaceSet
    """
    check_positive("cap_radius_m", cap_radius_m)
    if int(surfaces) < 1:
        raise ParameterError("surfaces", f"must be >= 1, got {surfaces}")
    if int(seed) < 0:
        raise ParameterError("seed", f"must be >= 0, got {seed}")
    check_range("tries", tries, 1, 1000)
    model = calibrate_size_model(roughness)
    _, b_hi = model.b_bounds_m
    if cap_radius_m <= 2 * b_hi:
        raise ParameterError(
            "cap_radius_m", f"must exceed twice the largest asperity ({2 * b_hi:.3g} m)"
        )
    area = math.pi * cap_radius_m**2
    fp_mean = model.moments()[0]
    n_max = math.ceil(
        1.25 * model.coverage * area / fp_mean + 6 * math.sqrt(model.coverage * area / fp_mean) + 8
    )
    S = int(surfaces)

    # --- random numbers, one independent stream per surface ------------------------------
    u_size = np.empty((S, n_max))
    u_pair = np.empty((S, n_max))
    darts = np.empty((S, tries, n_max, 2), dtype=np.float32)
    for j in range(S):
        rng = np.random.default_rng([int(seed), first_index + j])
        rng.random(out=u_size[j])
        rng.random(out=u_pair[j])
        rng.random(dtype=np.float32, out=darts[j])

    b, a = model.sample(u_size, u_pair)
    # sample until the footprints cover the target fraction (in draw order)
    cum = np.cumsum(math.pi * b * b, axis=1)
    n_take = np.minimum(np.sum(cum < model.coverage * area, axis=1) + 1, n_max)
    if np.any(cum[:, -1] < model.coverage * area):
        raise ReconstructionError("internal: too few sizes sampled for the coverage target")
    take = np.arange(n_max)[None, :] < n_take[:, None]
    b = np.where(take, b, 0.0)
    a = np.where(take, a, 0.0)
    # largest first
    rank = _stable_argsort_rows(-b)
    b = np.take_along_axis(b, rank, axis=1)
    a = np.take_along_axis(a, rank, axis=1)

    # --- placement with a cell grid (cell ≥ largest diameter: 3×3 neighbourhood suffices) ----
    place = _place_numpy if kernels.get("place") is None else _place_numba
    px, py, placed = place(b, darts, n_take, cap_radius_m, 2.0 * b_hi, block)

    b = np.where(placed, b, 0.0)
    a = np.where(placed, a, 0.0)
    px = np.where(placed, px, 0.0)
    py = np.where(placed, py, 0.0)
    mean_h, ra, rq = layer_moments(b, a, area, axis=1)
    coverage = np.sum(math.pi * b * b, axis=1) / area
    seeded = np.where(placed, np.cumsum(placed, axis=1) - 1, -1)
    # rows sorted by distance from the pole (padding last): callers slice the reachable rows
    dist = np.where(placed, np.hypot(px, py), np.inf)
    by_dist = _stable_argsort_rows(dist)
    sorter = kernels.get("order_by_distance")
    if sorter is None:
        px = np.take_along_axis(px, by_dist, axis=1)
        py = np.take_along_axis(py, by_dist, axis=1)
        b = np.take_along_axis(b, by_dist, axis=1)
        a = np.take_along_axis(a, by_dist, axis=1)
        placed = np.take_along_axis(placed, by_dist, axis=1)
        seeded = np.take_along_axis(seeded, by_dist, axis=1)
        dist = np.take_along_axis(dist, by_dist, axis=1)
        cols = {
            "x_m": px.T, "y_m": py.T, "base_radius_m": b.T, "height_m": a.T,
            "valid": placed.T, "order": seeded.T, "rho_m": np.where(placed, dist, 0.0).T,
        }  # fmt: skip
        rows = {k: np.ascontiguousarray(v) for k, v in cols.items()}
    else:
        rows = {
            k: np.empty((n_max, S), dtype=v.dtype)
            for k, v in (
                ("x_m", px), ("y_m", py), ("base_radius_m", b), ("height_m", a),
                ("valid", placed), ("order", seeded), ("rho_m", dist),
            )
        }  # fmt: skip
        sorter(by_dist, dist, px, py, b, a, placed, seeded, *rows.values())
    return SurfaceSet(
        **rows,
        cap_radius_m=float(cap_radius_m),
        mean_height_m=mean_h,
        achieved_ra_m=ra,
        achieved_rq_m=rq,
        coverage=coverage,
        shape=roughness.shape,
        first_index=int(first_index),
    )


def _stable_argsort_rows(keys: FloatArray) -> NDArray[np.intp]:
    """``np.argsort(keys, axis=1, kind="stable")``; compiled: numpy's faster unstable sort with
    the ties put in index order (the same permutation)."""
    fix = kernels.get("stable_ties")
    if fix is None:
        return np.argsort(keys, axis=1, kind="stable")
    perm = np.argsort(keys, axis=1)
    fix(keys, perm)
    return perm


def _place_numpy(
    b: FloatArray,
    darts: NDArray[np.float32],
    n_take: NDArray[np.int64],
    cap_radius_m: float,
    cell: float,
    block: int,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Place asperities (largest first, ``b`` sorted descending per surface) by darts.

    ``darts`` (S, tries, n_max, 2) are the uniforms of each asperity's darts. Returns the
    centres (x, y) (m) and the placed mask, each (S, n_max). See :func:`reconstruct`, step 2.
    """
    S, n_max = b.shape
    tries = darts.shape[1]
    g = math.ceil(2.0 * cap_radius_m / cell) + 2  # one padding ring
    slots = CELL_SLOTS
    # occupants of every cell: (x, y, b) per slot, flattened over (surface, cell) for fast takes
    # float32 halves the memory traffic of the neighbour checks; the checks then use a relative
    # safety margin of 1e-4 on the contact distance (float32 rounding of positions ≤ 3e-11 m),
    # so a placement accepted here never overlaps in exact arithmetic.
    grid_x = np.full((S * g * g, slots), np.inf, dtype=np.float32)
    grid_y = np.full((S * g * g, slots), np.inf, dtype=np.float32)
    grid_b = np.zeros((S * g * g, slots), dtype=np.float32)
    gcount = np.zeros(S * g * g, dtype=np.int64)  # flat (surface, cell)
    px = np.zeros((S, n_max))
    py = np.zeros((S, n_max))
    placed = np.zeros((S, n_max), dtype=bool)
    nb = np.array([dy * g + dx for dy in (-1, 0, 1) for dx in (-1, 0, 1)])

    for k0 in range(0, int(n_take.max()), block):
        k1 = min(k0 + block, n_max)
        bb = b[:, k0:k1]
        pending = bb > 0
        for t in range(tries):
            if not pending.any():
                break
            ss, kk = np.nonzero(pending)
            rad = bb[ss, kk]
            uu = darts[ss, t, k0 + kk].astype(np.float64)
            rho = (cap_radius_m - rad) * np.sqrt(uu[:, 0])
            phi = 2.0 * math.pi * uu[:, 1]
            cx = rho * np.cos(phi)
            cy = rho * np.sin(phi)
            ix = ((cx + cap_radius_m) / cell).astype(np.int64) + 1
            iy = ((cy + cap_radius_m) / cell).astype(np.int64) + 1
            c_id = iy * g + ix
            flat = ss * (g * g) + c_id
            neigh = flat[:, None] + nb[None, :]  # (n, 9)
            cell_ids = neigh.reshape(-1)
            n_c = neigh.shape[0]
            ddx = grid_x.take(cell_ids, axis=0).reshape(n_c, 9 * slots)
            ddx -= cx.astype(np.float32)[:, None]
            ddy = grid_y.take(cell_ids, axis=0).reshape(n_c, 9 * slots)
            ddy -= cy.astype(np.float32)[:, None]
            reach = grid_b.take(cell_ids, axis=0).reshape(n_c, 9 * slots)
            reach += rad.astype(np.float32)[:, None]
            free = ~np.any(ddx * ddx + ddy * ddy < reach * reach * _F32_MARGIN, axis=1)
            free &= gcount[flat] < slots
            # conflicts among this step's darts: a larger (earlier-ranked) passing dart wins;
            # dense (S, block, block) comparison over the darts that passed the grid check
            if free.any():
                nbk = k1 - k0
                idx_free = np.nonzero(free)[0]
                fs_all = ss[idx_free]
                rows, inv = np.unique(fs_all, return_inverse=True)
                nr = rows.size
                fk = kk[idx_free]
                fx = np.full((nr, nbk), np.nan, dtype=np.float32)
                fy = np.full((nr, nbk), np.nan, dtype=np.float32)
                fr = np.zeros((nr, nbk), dtype=np.float32)
                fx[inv, fk] = cx[idx_free]
                fy[inv, fk] = cy[idx_free]
                fr[inv, fk] = rad[idx_free]
                earlier = np.tri(nbk, k=-1, dtype=bool)[None, :, :]
                dx = fx[:, :, None] - fx[:, None, :]
                dy = fy[:, :, None] - fy[:, None, :]
                rr = fr[:, :, None] + fr[:, None, :]
                hit = (dx * dx + dy * dy < rr * rr * _F32_MARGIN) & earlier
                lose = hit[inv, fk].any(axis=1)
                free[idx_free[lose]] = False
            acc = np.nonzero(free)[0]
            if acc.size:
                # slot index = current count + order among same-cell acceptances; a dart that
                # would overflow its cell is rejected (conservative) and retries
                row = flat[acc]
                order = np.argsort(row, kind="stable")
                ks = row[order]
                first = np.searchsorted(ks, ks, side="left")
                within = np.empty_like(first)
                within[order] = np.arange(ks.size) - first
                slot = gcount[row] + within
                fits = slot < slots
                acc, row, slot = acc[fits], row[fits], slot[fits]
                sa, ka = ss[acc], kk[acc]
                grid_x[row, slot] = cx[acc]
                grid_y[row, slot] = cy[acc]
                grid_b[row, slot] = rad[acc]
                np.add.at(gcount, row, 1)
                px[sa, k0 + ka] = cx[acc]
                py[sa, k0 + ka] = cy[acc]
                placed[sa, k0 + ka] = True
                pending[sa, ka] = False

    return px, py, placed


def _place_numba(
    b: FloatArray,
    darts: NDArray[np.float32],
    n_take: NDArray[np.int64],
    cap_radius_m: float,
    cell: float,
    block: int,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """:func:`_place_numpy` by the compiled kernel: the same darts, checks and bits.

    The kernel places surface by surface in one call, the dart angles included (the C
    library's cos/sin, which numpy's float64 loops call too; :func:`roughcharge.core.kernels.get`
    offers the kernel only where both agree, see :func:`roughcharge.core.kernels.trig_matches`).
    """
    kernel = kernels.get("place")
    assert kernel is not None
    S, n_max = b.shape
    g = math.ceil(2.0 * cap_radius_m / cell) + 2
    px = np.zeros((S, n_max))
    py = np.zeros((S, n_max))
    placed = np.zeros((S, n_max), dtype=bool)
    # (x, y, b, unused) per slot: one cell is one 64-byte cache line; reused surface by surface
    grid = np.empty((g * g, CELL_SLOTS, 4), dtype=np.float32)
    gcount = np.zeros(g * g, dtype=np.int64)
    kernel(
        np.ascontiguousarray(b), darts, n_take.astype(np.int64), float(cap_radius_m), float(cell),
        g, block, _F32_MARGIN, grid, gcount, px, py, placed,
    )  # fmt: skip
    return px, py, placed
