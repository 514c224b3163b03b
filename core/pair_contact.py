"""Contact of two rough caps: the summed gap of two reconstructed bodies (docs/model.md §14).

Each body is reconstructed from its **own** descriptors
(:func:`roughcharge.core.reconstruction.reconstruct`), wrapped on its own core (radius
r_c = R - h̄, R the DEM radius), and the two caps face each other along the line of centres
with a random relative orientation φ (seeded per ensemble member). As in the boundary-element
check of the pair, the contact is governed by the **summed gap** of the two surfaces
(Johnson 1985, *Contact Mechanics*, §4.2 and §13.1: two elastic bodies with the gap
h_a(x) + h_b(x) behave as a rigid body of that profile on a half-space of modulus E*), with
heights measured from the contact plane at the first touch of the two cores.

Contacts of the summed gap
--------------------------
- **core–core**: the two cores, a sphere of the reduced core radius
  r_c* = r_ca r_cb / (r_ca + r_cb) (Hertz, or the coupled model's core law).
- **asperity–core**: asperity i of a over the core of b (no asperity of b covers its apex):
  lowest point l_i = r_ca (1 - cos θ_i) - s_i + g_b(X_i), with s_i the support of the
  half-spheroid (as on a wall, :func:`roughcharge.core.contact.wrap_on_core`), X_i its distance
  from the axis and g_b(X) = r_cb - √(r_cb² - X²) the height of core b there; tip radius
  1/(1/t_i + 1/r_cb) (Hertz between the tip and core b). For r_cb → ∞ this is the wall
  model term by term.
- **asperity–asperity**: asperities i of a and j of b whose footprints overlap
  (lateral distance d < b_i + b_j). The summed height of the two outer halves is largest at
  H_ij = √((r_i + r_j)² - d²) for hemispheres (the peak sits where the two slopes are equal,
  sin α = d/(r_i + r_j); for spheroids the peak is found numerically), so the pair touches at
  l_ij = z_i + z_j - H_ij (z the cores' heights under the two centres). Its principal curvatures
  there are κ*/cos³α and κ*/cos α with κ* = 1/r_i + 1/r_j, so its Hertz radius is
  r*·cos²α, r* = r_i r_j/(r_i + r_j) (two-body Hertz at the reduced tip radius for aligned
  tips).

An asperity whose apex lies inside a footprint of the other body is part of that pair's hill
and has no asperity–core contact of its own. The micro-roughness of the summed gap is that
of both surfaces (∫q³C dq adds: Persson 2006 §3; h'² adds for Pastewka & Robbins 2016).

The arrays have the layout of :class:`roughcharge.core.contact.ContactGeometry` (contacts sorted
by lowest point, padding ``inf``), so the fast energy solve and contact states of wall impacts
(:mod:`roughcharge.core.impact`) apply unchanged; the coupled variant builds a
:class:`roughcharge.core.coupled.CoupledSystem` from the same contacts
(:func:`pair_coupled_system`).

Symmetry and determinism
------------------------
The two bodies are ordered canonically (material and roughness descriptors, then radius), the
first gets the stream ``[seed, k]`` (the wall ensemble's), the second ``[seed + SECOND_STREAM,
k]``, φ_k comes from ``[seed, k, 2]``, and the geometry is built in that order, so swapping a
and b gives bit-identical results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import kernels
from .contact import ContactGeometry, MicroModel, micro_model
from .exceptions import ParameterError
from .materials import Material
from .roughness import Roughness

FloatArray = NDArray[np.float64]

SECOND_STREAM = 1 << 40
"""Seed offset of the second body's patterns: ``[seed + SECOND_STREAM, k]``."""

_REACH_THETA = 1.2
"""Polar angle beyond which an asperity cannot touch (as on a wall)."""


def body_key(material: Material, roughness: Roughness | None, radius_m: float) -> tuple[str, float]:
    """Sort key of a body: the canonical order of a pair (descriptors, then DEM radius)."""
    return (repr(material) + "|" + repr(roughness), float(radius_m))


def relative_angles(seed: int, first_index: int, n: int) -> FloatArray:
    """Relative orientation φ_k (rad) of members first_index … first_index + n - 1."""
    out = np.empty(n)
    for j in range(n):
        out[j] = 2.0 * math.pi * np.random.default_rng([int(seed), first_index + j, 2]).random()
    return out


def facing_coordinates(
    x_m: FloatArray, y_m: FloatArray, angle: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Tangent-plane coordinates of the second cap seen from the first (m).

    The second cap faces the first, so its coordinates are mirrored (y → -y) and rotated by φ:
    (x cos φ + y sin φ, x sin φ - y cos φ). ``angle`` broadcasts over the last axis.
    """
    c, s = np.cos(angle), np.sin(angle)
    return x_m * c + y_m * s, x_m * s - y_m * c


def pair_micro_model(name: str, a: Roughness | None, b: Roughness | None) -> MicroModel:
    """Micro-roughness correction of the summed gap: slopes add in quadrature.

    ``pastewka``: h'_rms = √(h'_a² + h'_b²); ``persson``: ∫q³C dq of a plus that of b
    (independent micro-roughness: the power spectra add, Persson 2006 §3). A smooth body
    contributes nothing; with one rough body this is that body's model exactly.

    Raises
    ------
    ParameterError
        When a rough body lacks the slope information the model needs.
    """
    if b is None:
        return micro_model(name, a)
    if a is None:
        return micro_model(name, b)
    ma, mb = micro_model(name, a), micro_model(name, b)
    if ma.name == "pastewka":
        assert ma.rms_slope is not None and mb.rms_slope is not None
        return MicroModel(ma.name, rms_slope=math.hypot(ma.rms_slope, mb.rms_slope))
    if ma.name == "persson":
        assert ma.slope_integral is not None and mb.slope_integral is not None
        return MicroModel(ma.name, slope_integral=ma.slope_integral + mb.slope_integral)
    return ma


@dataclass(frozen=True)
class BodyCaps:
    """Asperities of one body's reconstructed caps, as arrays (n, S) (padding: b = 0).

    ``x_m, y_m`` are tangent-plane coordinates in the *first* body's frame (the second body's
    already passed through :func:`facing_coordinates`); ``mean_height_m`` (S,) is h̄ per surface.
    """

    x_m: FloatArray
    y_m: FloatArray
    base_radius_m: FloatArray
    height_m: FloatArray
    valid: NDArray[np.bool_]
    mean_height_m: FloatArray
    shape: str

    @classmethod
    def smooth(cls, n_surfaces: int, shape: str = "hemisphere") -> BodyCaps:
        """A smooth body: no asperities, h̄ = 0."""
        z = np.zeros((0, n_surfaces))
        return cls(z, z, z, z, np.zeros((0, n_surfaces), dtype=bool), np.zeros(n_surfaces), shape)

    def rows(self, n: int) -> BodyCaps:
        """The first n rows (rows are sorted by distance from the pole)."""
        return BodyCaps(
            self.x_m[:n], self.y_m[:n], self.base_radius_m[:n], self.height_m[:n],
            self.valid[:n], self.mean_height_m, self.shape,
        )  # fmt: skip


def caps_from_surfaces(surfaces: object, angle: FloatArray | None = None) -> BodyCaps:
    """:class:`BodyCaps` of a :class:`roughcharge.core.reconstruction.SurfaceSet` (``angle``:
    the second body, seen from the first)."""
    from .reconstruction import SurfaceSet

    assert isinstance(surfaces, SurfaceSet)
    x, y = surfaces.x_m, surfaces.y_m
    if angle is not None:
        x, y = facing_coordinates(x, y, angle[None, :])
    return BodyCaps(
        x, y, surfaces.base_radius_m, surfaces.height_m, surfaces.valid,
        surfaces.mean_height_m, surfaces.shape,
    )  # fmt: skip


def _core_height(x_m: FloatArray, core_m: FloatArray) -> FloatArray:
    """g(X) = r - √(r² - X²) (m), stably X²/(r + √(r² - X²)); 0 for r = inf."""
    x2 = x_m * x_m
    r = np.broadcast_to(core_m, x2.shape)
    root = np.sqrt(np.maximum(r * r - x2, 0.0))
    with np.errstate(invalid="ignore"):
        g = x2 / (r + root)
    return np.asarray(np.where(np.isinf(r), 0.0, g))


def _place(
    caps: BodyCaps, core_m: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """Wall-plane centres (X, Y), core height under the centre, support s and reach per asperity.

    As :func:`roughcharge.core.contact.wrap_on_core` and
    :meth:`roughcharge.core.coupled.CapGeometry.placement`: θ = ρ / r_c, X = r_c sin θ along the
    azimuth, z = r_c (1 - cos θ), s = √(a² cos²θ + b² sin²θ).
    """
    rho = np.hypot(caps.x_m, caps.y_m)
    flat = np.isinf(core_m)[None, :]  # a flat body (r_c = inf): the plane itself
    core_f = np.where(flat, 1.0, core_m[None, :])
    theta = np.where(flat, 0.0, rho / core_f)
    ct, st = np.cos(theta), np.sin(theta)
    scale = np.where(flat | (rho <= 0), 1.0, core_f * st / np.where(rho > 0, rho, 1.0))
    a, b = caps.height_m, caps.base_radius_m
    support = np.sqrt(a * a * ct * ct + b * b * st * st)
    reach = caps.valid & (theta < _REACH_THETA)
    z = np.where(flat, 0.0, core_f * (1.0 - ct))
    return caps.x_m * scale, caps.y_m * scale, z, support, st, reach


class PlacementCache:
    """Placements of a chunk's caps on their cores, reused by every cell of the chunk.

    The placement of a body (:func:`_place`) depends on its caps and its own core only, and
    is elementwise, so the cells that share a body's radius share it (their reachable rows
    are a leading slice of it: the same bits as placing those rows alone). Speed only.
    """

    def __init__(self) -> None:
        self._placed: dict[tuple[int, float], tuple[BodyCaps, tuple[NDArray[Any], ...]]] = {}
        self._rho: dict[int, tuple[BodyCaps, FloatArray]] = {}
        self._columns: dict[object, tuple[BodyCaps, tuple[NDArray[Any], ...]]] = {}
        self._grouped: dict[int, tuple[object, object]] = {}

    def by_column(
        self, candidates: tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]], n_s: int
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]] | None:
        """:func:`_by_column` of a candidate list, once per list."""
        hit = self._grouped.get(id(candidates))
        if hit is None or hit[0] is not candidates:
            hit = self._grouped[id(candidates)] = (candidates, _by_column(candidates, n_s))
        return hit[1]  # type: ignore[return-value]

    def columns(
        self, caps: BodyCaps, radius_m: float | None, arrays: tuple[NDArray[Any], ...]
    ) -> tuple[NDArray[Any], ...]:
        """``arrays`` (the caps', or their placement on ``radius_m``'s cores) transposed to
        (S, rows), for the compiled cell; computed once per caps and radius."""
        key = (id(caps), radius_m)
        hit = self._columns.get(key)
        if hit is None or hit[0] is not caps:
            hit = self._columns[key] = (caps, tuple(np.ascontiguousarray(a.T) for a in arrays))
        return hit[1]

    def rho(self, caps: BodyCaps) -> FloatArray:
        """ρ = hypot(x, y) of every asperity of ``caps`` (m)."""
        hit = self._rho.get(id(caps))
        if hit is None or hit[0] is not caps:
            hit = self._rho[id(caps)] = (caps, np.hypot(caps.x_m, caps.y_m))
        return hit[1]

    def place(
        self, caps: BodyCaps, radius_m: float, core_m: FloatArray
    ) -> tuple[NDArray[Any], ...]:
        """(X, Y, z, s, reach, hypot(X, Y)) of every row of ``caps`` on the core ``core_m``
        (R - h̄ of the DEM radius ``radius_m``)."""
        key = (id(caps), float(radius_m))
        hit = self._placed.get(key)
        if hit is None or hit[0] is not caps:
            X, Y, z, s, _, ok = _place(caps, core_m)
            placed: tuple[NDArray[Any], ...] = (X, Y, z, s, ok, np.hypot(X, Y))
            hit = self._placed[key] = (caps, placed)
        return hit[1]


def _spheroid_peak(
    d: FloatArray, a1: FloatArray, b1: FloatArray, a2: FloatArray, b2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Largest summed height H and its distance u from centre 1 of two half-spheroids at
    lateral distance d (golden-section search on the segment; the sum is concave there)."""
    lo = np.maximum(0.0, d - b2)
    hi = np.minimum(b1, d)

    def h(u: FloatArray) -> FloatArray:
        s1 = np.clip(1.0 - (u / b1) ** 2, 0.0, None)
        s2 = np.clip(1.0 - ((d - u) / b2) ** 2, 0.0, None)
        return np.asarray(a1 * np.sqrt(s1) + a2 * np.sqrt(s2))

    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        m1 = hi - g * (hi - lo)
        m2 = lo + g * (hi - lo)
        left = h(m1) >= h(m2)
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
    u = 0.5 * (lo + hi)
    return h(u), u


_SHIFT_SLACK = 1e-9
"""Relative slack of the candidate bound (round-off of the placement)."""


def _shift_bound(rho_m: FloatArray, min_core_m: float) -> FloatArray:
    """Upper bound of ρ - |X| (m) on any core r_c ≥ ``min_core_m`` where θ = ρ/r_c < 1.2.

    |X| = r_c sin(ρ/r_c); ρ - r_c sin(ρ/r_c) decreases with r_c for ρ/r_c < 4.49, and
    θ < 1.2 on the actual core, so ρ - r_min sin(min(ρ/r_min, 1.2)) bounds it.
    """
    if not math.isfinite(min_core_m):
        return np.zeros_like(rho_m)
    x = np.minimum(rho_m / min_core_m, _REACH_THETA)
    return np.asarray(np.maximum(rho_m - min_core_m * np.sin(x), 0.0))


def pair_candidates(
    first: BodyCaps, second: BodyCaps, min_core_m: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """(i, j, k) of the asperity pairs whose footprints can overlap on any pair of cores.

    The placement on a core r_c ≥ ``min_core_m`` keeps an asperity's azimuth and moves its
    radius from ρ to R = ρ - ε with 0 ≤ ε ≤ :func:`_shift_bound`, so the wall-plane distance
    of two asperities is bounded below from ρ, Δφ and the two bounds; every pair that
    :func:`pair_contacts` finds overlapping is in the list, column after column (k) and in
    the order (i, j) of its dense search within a column. Computed once per chunk of members
    for all cells of a table.
    """
    na, nb = first.base_radius_m.shape[0], second.base_radius_m.shape[0]
    empty = np.zeros(0, dtype=np.intp)
    if not na or not nb:
        return empty, empty, empty
    rho_a, rho_b = np.hypot(first.x_m, first.y_m), np.hypot(second.x_m, second.y_m)
    ea, eb = _shift_bound(rho_a, min_core_m), _shift_bound(rho_b, min_core_m)
    la, lb = np.maximum(rho_a - ea, 0.0), np.maximum(rho_b - eb, 0.0)  # wall radius ≥ ρ - e
    out_i, out_j, out_k = [], [], []
    compiled = kernels.get("pair_candidates_column")
    for k in range(first.base_radius_m.shape[1]):
        if compiled is not None:
            buf_i = np.empty(na * nb, dtype=np.intp)
            buf_j = np.empty(na * nb, dtype=np.intp)
            m = int(
                compiled(
                    np.ascontiguousarray(first.x_m[:, k]), np.ascontiguousarray(first.y_m[:, k]),
                    np.ascontiguousarray(rho_a[:, k]), np.ascontiguousarray(ea[:, k]),
                    np.ascontiguousarray(la[:, k]),
                    np.ascontiguousarray(first.base_radius_m[:, k]),
                    np.ascontiguousarray(first.valid[:, k]),
                    np.ascontiguousarray(second.x_m[:, k]), np.ascontiguousarray(second.y_m[:, k]),
                    np.ascontiguousarray(rho_b[:, k]), np.ascontiguousarray(eb[:, k]),
                    np.ascontiguousarray(lb[:, k]),
                    np.ascontiguousarray(second.base_radius_m[:, k]),
                    np.ascontiguousarray(second.valid[:, k]),
                    _SHIFT_SLACK, buf_i, buf_j,
                )
            )  # fmt: skip
            out_i.append(buf_i[:m].copy())
            out_j.append(buf_j[:m].copy())
            out_k.append(np.full(m, k, dtype=np.intp))
            continue
        # the placement keeps the azimuth and moves the wall-plane radius R = ρ - ε, 0 ≤ ε ≤ e:
        # |P_a - P_b|² = (R_a - R_b)² + 2 R_a R_b (1 - cos Δφ) ≥ the bound below
        ra_k, rb_k = rho_a[:, None, k], rho_b[None, :, k]
        radial = np.maximum(np.abs(ra_k - rb_k) - np.maximum(ea[:, None, k], eb[None, :, k]), 0.0)
        dot = first.x_m[:, None, k] * second.x_m[None, :, k]
        dot += first.y_m[:, None, k] * second.y_m[None, :, k]
        prod = ra_k * rb_k
        one_minus_cos = np.where(prod > 0, 1.0 - dot / np.where(prod > 0, prod, 1.0), 0.0)
        bound = radial * radial + 2.0 * la[:, None, k] * lb[None, :, k] * one_minus_cos
        bound *= 1.0 - 1e-6  # round-off of the bound itself
        reach = first.base_radius_m[:, None, k] + second.base_radius_m[None, :, k]
        reach = reach * (1.0 + _SHIFT_SLACK) + 1e-12
        ok = first.valid[:, None, k] & second.valid[None, :, k] & (bound < reach * reach)
        i, j = np.nonzero(ok)
        out_i.append(i)
        out_j.append(j)
        out_k.append(np.full(i.size, k, dtype=np.intp))
    ii, jj, kk = (np.concatenate(v).astype(np.intp) for v in (out_i, out_j, out_k))
    return ii, jj, kk


_CELL_FIELDS = (
    "lowest_m", "tip_radius_m", "height_m", "base_radius_m", "x_m", "y_m", "arc_rho_m",
    "law_radius_m", "law_aspect", "law_radius2_m", "law_aspect2",
)  # fmt: skip
"""Fields of the compiled cell's output, in its order."""


def _by_column(
    candidates: tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]], n_s: int
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]] | None:
    """(i, j) and the column offsets of a list in :func:`pair_candidates`'s order (column after
    column, i never decreasing within one); None for a list in another order."""
    ci, cj, ck = (np.asarray(v, dtype=np.intp) for v in candidates)
    if ck.size > 1:
        dk, di = np.diff(ck), np.diff(ci)
        if np.any(dk < 0) or np.any((dk == 0) & (di < 0)):
            return None
    ptr = np.searchsorted(ck, np.arange(n_s + 1), side="left").astype(np.intp)
    return np.ascontiguousarray(ci), np.ascontiguousarray(cj), ptr


@dataclass(frozen=True)
class PairContacts:
    """The contacts of the summed gap of a batch of pairs, arrays (n, S), sorted by lowest point.

    ``lowest_m`` (inf: padding), ``tip_radius_m`` (Hertz radius), ``base_radius_m`` and
    ``height_m`` (area law and flattening, as on a wall), ``rho_m`` (distance from the axis
    along the cap, as on a wall: the apparent area), ``x_m, y_m`` (wall-plane position), and
    for the exact law of the coupled variant two
    profiles (``law_radius_m``, ``law_aspect``, ``law_radius2_m``, ``law_aspect2``: the
    contact is that of the sum of two half-spheroid profiles, :func:`roughcharge.core.coupled.
    profile_pair_law`); ``core_radius_m`` (S,) the reduced core radius r_c*.
    """

    lowest_m: FloatArray
    tip_radius_m: FloatArray
    base_radius_m: FloatArray
    height_m: FloatArray
    rho_m: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    law_radius_m: FloatArray
    law_aspect: FloatArray
    law_radius2_m: FloatArray
    law_aspect2: FloatArray
    core_radius_m: FloatArray
    dem_radius_m: float
    shape: str

    def geometry(self) -> ContactGeometry:
        """The contacts as a :class:`roughcharge.core.contact.ContactGeometry`."""
        fin = np.isfinite(self.lowest_m)
        tip = np.where(fin, self.tip_radius_m, 0.0)
        return ContactGeometry(
            lowest_m=np.ascontiguousarray(self.lowest_m),
            tip_radius_m=np.ascontiguousarray(tip),
            sqrt_tip_m=np.ascontiguousarray(np.sqrt(tip)),
            base_radius_m=np.ascontiguousarray(np.where(fin, self.base_radius_m, 0.0)),
            height_m=np.ascontiguousarray(np.where(fin, self.height_m, 0.0)),
            rho_m=np.ascontiguousarray(np.where(fin, self.rho_m, 0.0)),
            core_radius_m=self.core_radius_m,
            dem_radius_m=self.dem_radius_m,
            shape=self.shape,
        )

    def column(self, k: int) -> dict[str, FloatArray]:
        """The finite contacts of surface k as 1-D arrays (keys of the dataclass)."""
        m = np.isfinite(self.lowest_m[:, k])
        names = (
            "lowest_m", "tip_radius_m", "base_radius_m", "height_m", "rho_m", "x_m", "y_m",
            "law_radius_m", "law_aspect", "law_radius2_m", "law_aspect2",
        )  # fmt: skip
        return {n: np.ascontiguousarray(getattr(self, n)[m, k]) for n in names}


def pair_contacts(
    first: BodyCaps,
    first_radius_m: float,
    second: BodyCaps,
    second_radius_m: float,
    *,
    max_plane_m: float | None = None,
    candidates: tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]] | None = None,
    cache: PlacementCache | None = None,
) -> PairContacts:
    """Contacts of the summed gap of two caps (module docstring), per surface.

    Parameters
    ----------
    first, second : BodyCaps
        The two bodies' asperities (second in the first's frame); ``second`` may be smooth.
    first_radius_m, second_radius_m : float
        DEM (mean-surface) radii (m); the cores are R - h̄. ``inf`` for a flat second body.
    max_plane_m : float, optional
        Largest approach of interest (m); contacts lower than it are kept (speed only).
    candidates : tuple of int arrays, optional
        (i, j, k) of the asperity pairs that can overlap (:func:`pair_candidates` for every
        core at least as large as these; the compiled cell runs for a list in its order);
        None tests every pair. The same answer bit for bit (speed only).
    cache : PlacementCache, optional
        Placements shared by the cells of a chunk (the same caps objects); speed only.
    """
    if first.shape != second.shape and second.base_radius_m.shape[0]:
        raise ParameterError(
            "roughness_b.shape", f"must match the particle's shape {first.shape!r}"
        )
    shape = first.shape
    n_s = first.mean_height_m.shape[0]
    ca = float(first_radius_m) - first.mean_height_m
    cb = float(second_radius_m) - second.mean_height_m
    if np.any(ca <= 0) or np.any(cb <= 0):
        raise ParameterError("radius_m", "the radius is smaller than the roughness")
    with np.errstate(invalid="ignore"):
        core = np.where(np.isinf(cb), ca, np.where(np.isinf(ca), cb, ca * cb / (ca + cb)))
    limit = math.inf if max_plane_m is None else float(max_plane_m)
    # reachable rows (rows are sorted by distance from the pole)
    placed = []
    hypots = []
    for caps, own, other, radius in (
        (first, ca, cb, first_radius_m),
        (second, cb, ca, second_radius_m),
    ):
        n = caps.base_radius_m.shape[0]
        whole = caps
        arc = np.hypot(caps.x_m, caps.y_m) if cache is None else cache.rho(caps)
        if n:
            rho = np.where(caps.valid, arc, np.inf)
            need = limit + float(np.max(caps.height_m)) if math.isfinite(limit) else math.inf
            cmin = float(np.min(own))
            reach = (
                cmin * math.acos(max(-1.0, 1.0 - need / cmin))
                if need < 2 * cmin and math.isfinite(cmin)
                else math.inf
            )
            n = int(np.max(np.sum(rho <= min(reach, _REACH_THETA * float(np.max(own))), axis=0)))
            caps = caps.rows(n)
        pr: NDArray[Any] | None = None
        if cache is None or not n:
            X, Y, z, s, _, ok = _place(caps, own)
        else:
            X, Y, z, s, ok, pr = (v[:n] for v in cache.place(whole, radius, own))
        placed.append((caps, X, Y, z, s, ok, other))
        hypots.append((pr, arc[:n]))
    (ca_caps, xa, ya, za, sa, oka, _), (cb_caps, xb, yb, zb, sb, okb, _) = placed
    ba, aa = ca_caps.base_radius_m, ca_caps.height_m
    bb, ab = cb_caps.base_radius_m, cb_caps.height_m
    hemi = shape == "hemisphere"

    dem_radius = (
        float(first_radius_m)
        if math.isinf(second_radius_m)
        else float(first_radius_m * second_radius_m / (first_radius_m + second_radius_m))
    )
    compiled = kernels.get("pair_cell_contacts")
    grouped = None
    if compiled is not None:
        if not (oka.shape[0] and okb.shape[0]):
            empty = np.zeros(0, dtype=np.intp)
            grouped = (empty, empty, np.zeros(n_s + 1, dtype=np.intp))
        elif candidates is not None:
            grouped = (
                _by_column(candidates, n_s) if cache is None else cache.by_column(candidates, n_s)
            )
    if compiled is not None and grouped is not None:
        # the compiled cell: the same contacts, values and order as the numpy code below
        ci, cj, ptr = grouped
        args: list[NDArray[Any]] = []
        counts = []
        for (cp, X, Y, z, s, ok, _), (pr, arc), whole, radius in zip(
            placed, hypots, (first, second), (first_radius_m, second_radius_m), strict=True
        ):
            n = cp.base_radius_m.shape[0]
            counts.append(n)
            if cache is None or pr is None:
                own_rows: tuple[NDArray[Any], ...] = (X, Y, z, s, ok, np.hypot(X, Y))
                raw_rows: tuple[NDArray[Any], ...] = (
                    cp.base_radius_m, cp.height_m, arc, cp.x_m, cp.y_m,
                )  # fmt: skip
                args += [np.ascontiguousarray(a.T) for a in own_rows + raw_rows]
            else:
                # whole rows, transposed once per chunk; the cell reads the first n
                full = cache.place(whole, radius, ca if whole is first else cb)
                args += cache.columns(whole, float(radius), full)
                args += cache.columns(
                    whole, None,
                    (whole.base_radius_m, whole.height_m, cache.rho(whole), whole.x_m, whole.y_m),
                )  # fmt: skip
        xa_, ya_, za_, sa_, oka_, pra_, ba_, aa_, arca_, txa_, tya_ = args[:11]
        xb_, yb_, zb_, sb_, okb_, prb_, bb_, ab_, arcb_, txb_, tyb_ = args[11:]
        res = compiled(
            xa_, ya_, za_, sa_, oka_, ba_, aa_, pra_, arca_, txa_, tya_,
            xb_, yb_, zb_, sb_, okb_, bb_, ab_, prb_, arcb_, txb_, tyb_,
            counts[0], counts[1],
            np.ascontiguousarray(ca, dtype=np.float64),
            np.ascontiguousarray(cb, dtype=np.float64),
            ci, cj, ptr, float(limit), hemi,
        )  # fmt: skip
        got = dict(zip(_CELL_FIELDS, res, strict=True))
        return PairContacts(
            lowest_m=got["lowest_m"],
            tip_radius_m=got["tip_radius_m"],
            base_radius_m=got["base_radius_m"],
            height_m=got["height_m"],
            rho_m=got["arc_rho_m"],
            x_m=got["x_m"],
            y_m=got["y_m"],
            law_radius_m=got["law_radius_m"],
            law_aspect=got["law_aspect"],
            law_radius2_m=got["law_radius2_m"],
            law_aspect2=got["law_aspect2"],
            core_radius_m=np.asarray(core, dtype=float),
            dem_radius_m=dem_radius,
            shape=shape,
        )

    def tip_of(b: FloatArray, a: FloatArray) -> FloatArray:
        return b if hemi else b * b / np.where(a > 0, a, 1.0)

    # --- asperity pairs: overlapping footprints -------------------------------------------
    covered_a = np.zeros(oka.shape, dtype=bool)
    covered_b = np.zeros(okb.shape, dtype=bool)
    pair_cols: list[dict[str, FloatArray]] = []
    if oka.shape[0] and okb.shape[0]:
        if candidates is None:
            dx = xa[:, None, :] - xb[None, :, :]
            dy = ya[:, None, :] - yb[None, :, :]
            d = np.hypot(dx, dy)
            both = oka[:, None, :] & okb[None, :, :]
            over = both & (d < ba[:, None, :] + bb[None, :, :])
            covered_a = np.any(both & (d < bb[None, :, :]), axis=1)
            covered_b = np.any(both & (d < ba[:, None, :]), axis=0)
            ii, jj, kk = np.nonzero(over)
            dd = d[ii, jj, kk]
        else:
            ci, cj, ck = candidates
            rows = (ci < oka.shape[0]) & (cj < okb.shape[0])
            ci, cj, ck = ci[rows], cj[rows], ck[rows]
            dc = np.hypot(xa[ci, ck] - xb[cj, ck], ya[ci, ck] - yb[cj, ck])
            both_c = oka[ci, ck] & okb[cj, ck]
            sel = both_c & (dc < bb[cj, ck])
            covered_a[ci[sel], ck[sel]] = True
            sel = both_c & (dc < ba[ci, ck])
            covered_b[cj[sel], ck[sel]] = True
            sel = both_c & (dc < ba[ci, ck] + bb[cj, ck])
            ii, jj, kk, dd = ci[sel], cj[sel], ck[sel], dc[sel]
        if ii.size:
            b1, a1 = ba[ii, kk], aa[ii, kk]
            b2, a2 = bb[jj, kk], ab[jj, kk]
            if hemi:
                top = np.sqrt(np.maximum((b1 + b2) ** 2 - dd * dd, 0.0))
                u = dd * b1 / (b1 + b2)
                cos_a = top / (b1 + b2)
            else:
                top, u = _spheroid_peak(dd, a1, b1, a2, b2)
                cos_a = top / (a1 + a2)
            t1, t2 = tip_of(b1, a1), tip_of(b2, a2)
            fac = cos_a * cos_a
            tip = fac * t1 * t2 / (t1 + t2)
            frac = np.where(dd > 0, u / np.where(dd > 0, dd, 1.0), 0.0)
            px = xa[ii, kk] + (xb[jj, kk] - xa[ii, kk]) * frac
            py = ya[ii, kk] + (yb[jj, kk] - ya[ii, kk]) * frac
            tax, tay = ca_caps.x_m[ii, kk], ca_caps.y_m[ii, kk]
            tbx, tby = cb_caps.x_m[jj, kk], cb_caps.y_m[jj, kk]
            arc = np.hypot(tax + (tbx - tax) * frac, tay + (tby - tay) * frac)
            pair_cols.append(
                {
                    "k": kk.astype(float),
                    "lowest_m": za[ii, kk] + zb[jj, kk] - top,
                    "tip_radius_m": tip,
                    "height_m": top,
                    "base_radius_m": np.sqrt(tip * top),
                    "x_m": px,
                    "y_m": py,
                    "arc_rho_m": arc,
                    "law_radius_m": b1 * fac,
                    "law_aspect": a1 / b1,
                    "law_radius2_m": b2 * fac,
                    "law_aspect2": a2 / b2,
                }
            )
    # --- asperity–core contacts -------------------------------------------------------------
    singles = []
    for X, Y, z, s, ok, cov, b, a, other, own_caps in (
        (xa, ya, za, sa, oka, covered_a, ba, aa, cb, ca_caps),
        (xb, yb, zb, sb, okb, covered_b, bb, ab, ca, cb_caps),
    ):
        if not ok.shape[0]:
            continue
        keep = ok & ~cov
        t = tip_of(b, a)
        oth = np.broadcast_to(other[None, :], t.shape)
        tip = t / (1.0 + t / oth)
        low = z - s + _core_height(np.hypot(X, Y), other[None, :])
        singles.append(
            {
                "lowest_m": np.where(keep, low, np.inf),
                "tip_radius_m": tip,
                "height_m": a,
                "base_radius_m": b,
                "x_m": X,
                "y_m": Y,
                "arc_rho_m": np.hypot(own_caps.x_m, own_caps.y_m),
                "law_radius_m": b,
                "law_aspect": a / np.where(b > 0, b, 1.0),
                "law_radius2_m": oth,
                "law_aspect2": np.ones_like(b),
            }
        )
    keys = (
        "lowest_m", "tip_radius_m", "height_m", "base_radius_m", "x_m", "y_m", "arc_rho_m",
        "law_radius_m", "law_aspect", "law_radius2_m", "law_aspect2",
    )  # fmt: skip
    blocks = {k: [s[k] for s in singles] for k in keys}
    if pair_cols:
        pc = pair_cols[0]
        kk = pc["k"].astype(np.int64)
        count = np.bincount(kk, minlength=n_s)
        width = int(count.max()) if count.size else 0
        order = np.argsort(kk, kind="stable")
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        slot = np.empty(kk.size, dtype=np.int64)
        slot[order] = np.arange(kk.size) - start[kk[order]]
        for k in keys:
            arr = np.full((width, n_s), np.inf if k == "lowest_m" else 0.0)
            arr[slot, kk] = pc[k]
            blocks[k].append(arr)
    cols = {k: (np.concatenate(v, axis=0) if v else np.zeros((0, n_s))) for k, v in blocks.items()}
    low = cols["lowest_m"]
    if math.isfinite(limit):
        low = np.where(low < limit, low, np.inf)
    # rows beyond the plane in every member cannot contact: dropped before the sort (the kept
    # rows keep their stable order; padding entries are masked below either way)
    rows = np.nonzero(np.any(np.isfinite(low), axis=1))[0]
    low = low[rows]
    order = np.argsort(low, axis=0, kind="stable")
    low = np.take_along_axis(low, order, axis=0)
    n_keep = int(np.max(np.sum(np.isfinite(low), axis=0))) if low.size else 0
    order = order[:n_keep]
    low = low[:n_keep]
    fin = np.isfinite(low)
    out = {
        k: np.where(fin, np.take_along_axis(v[rows], order, axis=0), 0.0) for k, v in cols.items()
    }
    return PairContacts(
        lowest_m=np.ascontiguousarray(low),
        tip_radius_m=out["tip_radius_m"],
        base_radius_m=out["base_radius_m"],
        height_m=out["height_m"],
        rho_m=out["arc_rho_m"],
        x_m=out["x_m"],
        y_m=out["y_m"],
        law_radius_m=out["law_radius_m"],
        law_aspect=out["law_aspect"],
        law_radius2_m=out["law_radius2_m"],
        law_aspect2=out["law_aspect2"],
        core_radius_m=np.asarray(core, dtype=float),
        dem_radius_m=dem_radius,
        shape=shape,
    )
