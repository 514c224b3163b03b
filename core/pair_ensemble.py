"""Particle–particle ensembles on a (radius a × radius b × velocity) grid (docs/model.md §7, §9).

The contact mechanics of :mod:`roughcharge.core.pair`: the pair is one equivalent rough body
(combined roughness, :func:`roughcharge.core.pair.combined_roughness`) of mean-surface radius
R* = R_a R_b/(R_a + R_b) and reduced mass m* against a smooth flat, with the two-body E*. The
same energy solve (:func:`roughcharge.core.impact.impact_state`) and micro corrections as for
wall impacts. Surface k of the ensemble is seeded by ``[seed, k]`` as for wall tables, so any
batch split gives bit-identical tables.

Cells with bit-identical (R*, m*) share one solve: for a pair of identical materials and
roughness on equal grids the table is symmetric, (a, b) and (b, a) have the same R* and m*
bitwise (IEEE products and sums commute), and only the upper triangle is computed.

Charging: the ``pp-condenser`` law (:class:`roughcharge.core.charging.PairCondenserLaw`),
σ_ab given or calibrated from one uncharged reference contact (Δq_a,ref at
(r_a, r_b, u)_ref, σ_ab = Δq_a,ref / ⟨A_r⟩_ref). Only ``impact_charge_C_mean|_std`` (uncharged
pair) depend on σ_ab; all contact-mechanics arrays are independent of it, so a calibration can
be swapped without re-running them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import hertz
from .contact import MODELS, contact_state, micro_model, wrap_on_core
from .ensemble import (
    _KEYS,
    CHUNK_SURFACES,
    QUANTILE_LEVELS,
    BatchResult,
    concatenate_batches,
    contact_statistics,
    smooth_impact_per_surface,
)
from .exceptions import ParameterError, UnknownNameError, check_grid
from .impact import impact_state, leapfrog_impact
from .materials import Material, effective_modulus_Pa
from .pair import combined_roughness, reduced_mass_kg, reduced_radius_m
from .reconstruction import calibrate_size_model, cap_radius_for, reconstruct
from .roughness import Roughness

FloatArray = NDArray[np.float64]

_LEVEL_INDEX = {q: int(np.argmin(np.abs(QUANTILE_LEVELS - q))) for q in (0.05, 0.5, 0.95)}
"""Index of the stored quantile level nearest to 0.05, 0.5, 0.95."""


@dataclass(frozen=True)
class PairCharging:
    """σ_ab (C/m²) given, or one uncharged reference contact to calibrate it from.

    Parameters
    ----------
    charge_density_C_m2 : float, optional
        σ_ab, signed (0 allowed: a same-material pair).
    reference_velocity_m_s, reference_radius_m, reference_radius_b_m : float, optional
        Conditions of the reference contact (m/s, m, m).
    reference_impact_charge_C : float, optional
        Measured charge gained by the uncharged particle a (C).
    """

    charge_density_C_m2: float | None = None
    reference_velocity_m_s: float | None = None
    reference_radius_m: float | None = None
    reference_radius_b_m: float | None = None
    reference_impact_charge_C: float | None = None

    def __post_init__(self) -> None:
        ref = (
            self.reference_velocity_m_s,
            self.reference_radius_m,
            self.reference_radius_b_m,
            self.reference_impact_charge_C,
        )
        if self.charge_density_C_m2 is not None:
            if any(v is not None for v in ref):
                raise ParameterError("charging", "give charge_density_C_m2 or a reference")
            if not math.isfinite(self.charge_density_C_m2):
                raise ParameterError("charging.charge_density_C_m2", "must be finite")
            return
        if any(v is None for v in ref):
            raise ParameterError(
                "charging.reference",
                "needs velocity_m_s, radius_m, radius_b_m and impact_charge_C",
            )
        for name, v in zip(("velocity_m_s", "radius_m", "radius_b_m"), ref[:3], strict=True):
            if not (math.isfinite(float(v)) and float(v) > 0):  # type: ignore[arg-type]
                raise ParameterError(f"charging.reference.{name}", "must be finite and > 0")
        if not math.isfinite(float(self.reference_impact_charge_C)):  # type: ignore[arg-type]
            raise ParameterError("charging.reference.impact_charge_C", "must be finite")

    @property
    def is_reference(self) -> bool:
        """True when σ_ab is calibrated from the reference contact."""
        return self.charge_density_C_m2 is None


@dataclass(frozen=True)
class PairEnsembleSpec:
    """Everything that determines a particle–particle table.

    Parameters
    ----------
    particle, particle_b : Material
        Bodies a and b (neither rigid).
    roughness, roughness_b : Roughness or None
        Their roughness (None: smooth); at least one for a rough model.
    model : {"smooth", "macro", "pastewka", "persson"}
    velocity_m_s, radius_m, radius_b_m : sequence of float
        Strictly ascending grids: normal relative velocity (m/s), DEM radii of a and b (m).
    surfaces, seed : int
    charging : PairCharging
    """

    particle: Material
    particle_b: Material
    roughness: Roughness | None
    roughness_b: Roughness | None
    model: str
    velocity_m_s: tuple[float, ...]
    radius_m: tuple[float, ...]
    radius_b_m: tuple[float, ...]
    surfaces: int = 2000
    seed: int = 0
    charging: PairCharging = PairCharging(charge_density_C_m2=0.0)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise UnknownNameError("contact model", self.model, MODELS)
        if self.model.endswith("-coupled"):
            raise ParameterError(
                "model", f"{self.model!r}: the coupled variants are for particle-wall impacts"
            )
        if self.model != "smooth" and self.equivalent_roughness is None:
            raise ParameterError("roughness", f"model {self.model!r} needs roughness")
        for name in ("velocity_m_s", "radius_m", "radius_b_m"):
            check_grid(name, getattr(self, name))
        if int(self.surfaces) < 1:
            raise ParameterError("surfaces", f"must be >= 1, got {self.surfaces}")
        if int(self.seed) < 0:
            raise ParameterError("seed", f"must be >= 0, got {self.seed}")
        if self.particle.rigid:
            raise ParameterError("particle", "a rigid particle has no contact area")
        if self.particle_b.rigid:
            raise ParameterError("particle_b", "a rigid particle has no contact area")

    @property
    def equivalent_roughness(self) -> Roughness | None:
        """The combined roughness of the pair (Greenwood–Tripp, :mod:`roughcharge.core.pair`)."""
        return combined_roughness(self.roughness, self.roughness_b)

    @property
    def e_star_Pa(self) -> float:
        """Two-body effective modulus (Pa)."""
        return effective_modulus_Pa(self.particle, self.particle_b)

    def pair(self, radius_m: float, radius_b_m: float) -> tuple[float, float]:
        """(R*, m*) of one pair of DEM radii (m, kg)."""
        ma = float(hertz.mass_kg(radius_m, self.particle.density_kg_m3))
        mb = float(hertz.mass_kg(radius_b_m, self.particle_b.density_kg_m3))
        return reduced_radius_m(radius_m, radius_b_m), reduced_mass_kg(ma, mb)

    def cells(self) -> list[tuple[float, float]]:
        """Distinct (R*, m*) of the grid, in first-occurrence order (a-major)."""
        seen: dict[tuple[float, float], None] = {}
        for ra in self.radius_m:
            for rb in self.radius_b_m:
                seen.setdefault(self.pair(ra, rb), None)
        return list(seen)


def _reference_pair(spec: PairEnsembleSpec) -> tuple[float, float, float] | None:
    c = spec.charging
    if not c.is_reference:
        return None
    r_star, m_star = spec.pair(float(c.reference_radius_m), float(c.reference_radius_b_m))  # type: ignore[arg-type]
    return r_star, m_star, float(c.reference_velocity_m_s)  # type: ignore[arg-type]


def pair_cap_radius_m(spec: PairEnsembleSpec) -> float:
    """Seeded cap radius (m): no cap edge touches at the largest R*, m* and velocity.

    Bounds from the core alone (the largest compression is that of the smooth core), taking the
    largest R* and the largest m* of the grid even if they belong to different cells.
    """
    rough = spec.equivalent_roughness
    assert rough is not None
    model = calibrate_size_model(rough)
    a_max = model.a_max_m
    cells = spec.cells()
    ref = _reference_pair(spec)
    r_list = [c[0] for c in cells] + ([ref[0]] if ref else [])
    m_list = [c[1] for c in cells] + ([ref[1]] if ref else [])
    u_max = max([*spec.velocity_m_s, *([ref[2]] if ref else [])])
    r_max, m_max = max(r_list), max(m_list)
    if r_max <= 4 * a_max:
        raise ParameterError(
            "radius_m", f"reduced radius {r_max} m is too small for the roughness ({a_max:.3g} m)"
        )
    core = r_max - a_max
    p_bound = float(hertz.max_compression_m(m_max, u_max, core, spec.e_star_Pa))
    return max(cap_radius_for(core, p_bound, a_max), 3.0 * model.b_bounds_m[1])


def _plane_bound(a_max: float, r_star: float, m_star: float, u: float, e_star: float) -> float:
    return float(hertz.max_compression_m(m_star, u, r_star - a_max, e_star))


def simulate_pair_batch(spec: PairEnsembleSpec, start: int, stop: int) -> BatchResult:
    """Surfaces [start, stop) on every (radius a, radius b, velocity) cell.

    Returns
    -------
    BatchResult
        ``arrays`` of shape (n, A, B, V); ``reference_ratio`` holds the real contact area (m²)
        at the calibration contact per surface (NaN without one).
    """
    if spec.model == "smooth":
        raise ParameterError("model", "smooth tables are closed-form; use build_pair_ensemble")
    if not 0 <= start < stop <= spec.surfaces:
        raise ParameterError("start", f"batch [{start}, {stop}) outside [0, {spec.surfaces})")
    rough = spec.equivalent_roughness
    assert rough is not None
    cap = pair_cap_radius_m(spec)
    a_max = calibrate_size_model(rough).a_max_m
    micro = micro_model(spec.model, rough)
    e_star = spec.e_star_Pa
    vels = np.asarray(spec.velocity_m_s, dtype=float)
    n = stop - start
    na, nb = len(spec.radius_m), len(spec.radius_b_m)
    arrays = {k: np.zeros((n, na, nb, vels.size)) for k in _KEYS}
    ref_area = np.full(n, np.nan)
    ra = np.zeros(n)
    rq = np.zeros(n)
    ref = _reference_pair(spec)
    index = {
        (i, j): spec.pair(float(a), float(b))
        for i, a in enumerate(spec.radius_m)
        for j, b in enumerate(spec.radius_b_m)
    }
    for c0 in range(start, stop, CHUNK_SURFACES):
        c1 = min(c0 + CHUNK_SURFACES, stop)
        surf = reconstruct(
            rough, cap_radius_m=cap, surfaces=c1 - c0, seed=spec.seed, first_index=c0
        )
        sl = slice(c0 - start, c1 - start)
        ra[sl] = surf.achieved_ra_m
        rq[sl] = surf.achieved_rq_m
        solved: dict[tuple[float, float], dict[str, FloatArray]] = {}
        for (i, j), key in index.items():
            res = solved.get(key)
            if res is None:
                r_star, m_star = key
                bound = _plane_bound(a_max, r_star, m_star, float(vels[-1]), e_star)
                geom = wrap_on_core(surf, r_star, max_plane_m=bound)
                res = impact_state(geom, m_star, vels, e_star, micro)
                solved[key] = res
            for k in _KEYS:
                arrays[k][sl, i, j, :] = res[k]
        if ref is not None:
            r_star, m_star, u_ref = ref
            geom = wrap_on_core(
                surf, r_star, max_plane_m=_plane_bound(a_max, r_star, m_star, u_ref, e_star)
            )
            res = impact_state(geom, m_star, np.array([u_ref]), e_star, micro, with_time=False)
            ref_area[sl] = res["real_area_m2"][:, 0]
    return BatchResult(start, stop, arrays, ref_area, ra, rq)


def _smooth_pair_arrays(spec: PairEnsembleSpec) -> tuple[dict[str, FloatArray], float]:
    na, nb = len(spec.radius_m), len(spec.radius_b_m)
    u = np.asarray(spec.velocity_m_s, dtype=float)
    e = spec.e_star_Pa
    out = {k: np.zeros((1, na, nb, u.size)) for k in _KEYS}
    for i, a in enumerate(spec.radius_m):
        for j, b in enumerate(spec.radius_b_m):
            r_star, m_star = spec.pair(float(a), float(b))
            d = hertz.max_compression_m(m_star, u, r_star, e)
            area = hertz.contact_area_m2(d, r_star)
            for k in ("real_area_m2", "macro_area_m2", "apparent_area_m2"):
                out[k][0, i, j] = area
            out["max_compression_m"][0, i, j] = d
            out["max_force_N"][0, i, j] = hertz.force_N(d, r_star, e)
            out["contact_time_s"][0, i, j] = hertz.contact_time_s(m_star, u, r_star, e)
    ref = _reference_pair(spec)
    ref_area = math.nan
    if ref is not None:
        d_ref = float(hertz.max_compression_m(ref[1], ref[2], ref[0], e))
        ref_area = float(hertz.contact_area_m2(d_ref, ref[0]))
    return out, ref_area


def reduce_pair_batches(
    spec: PairEnsembleSpec, results: list[BatchResult]
) -> dict[str, FloatArray]:
    """Combine batches into the particle–particle table arrays.

    Returns
    -------
    dict of ndarray
        Axes ``radius_m`` (A), ``radius_b_m`` (B), ``velocity_m_s`` (V); fields of shape
        (A, B, V): ``real_contact_area_m2_mean|_std|_q05|_q50|_q95``,
        ``macro_contact_area_m2_mean``, ``apparent_contact_area_m2_mean``,
        ``max_compression_m_mean|_std``, ``max_force_N_mean``, ``contact_time_s_mean``,
        ``beyond_hertz_load_fraction_mean``, ``impact_charge_C_mean|_std`` (charge gained by an
        uncharged a from an uncharged b), ``smooth_contact_area_m2``; (A, B):
        ``reduced_radius_m``, ``reduced_mass_kg``; (A, B, V, Q):
        ``real_contact_area_m2_quantiles`` with ``quantile_levels`` (Q); scalars
        ``charge_density_C_m2`` (σ_ab), ``effective_modulus_Pa``,
        ``reference_real_area_m2_mean``; per surface ``achieved_ra_m``, ``achieved_rq_m``.
    """
    radii = np.asarray(spec.radius_m, dtype=float)
    radii_b = np.asarray(spec.radius_b_m, dtype=float)
    vels = np.asarray(spec.velocity_m_s, dtype=float)
    if spec.model == "smooth":
        arrays, ref_mean = _smooth_pair_arrays(spec)
        ra = rq = np.zeros(0)
    else:
        arrays, ref_ratio, ra, rq = concatenate_batches(results, spec.surfaces)
        ref_mean = float(np.mean(ref_ratio))
    c = spec.charging
    if c.is_reference:
        if not ref_mean > 0:
            raise ParameterError("charging.reference", "the reference contact has no real area")
        sigma = float(c.reference_impact_charge_C) / ref_mean  # type: ignore[arg-type]
    else:
        sigma = float(c.charge_density_C_m2)  # type: ignore[arg-type]
    area = arrays["real_area_m2"]
    ddof = 1 if area.shape[0] > 1 else 0
    dq = sigma * area
    quant = np.quantile(area, QUANTILE_LEVELS, axis=0)  # (Q, A, B, V)
    r_star = np.zeros((radii.size, radii_b.size))
    m_star = np.zeros_like(r_star)
    for i, a in enumerate(radii):
        for j, b in enumerate(radii_b):
            r_star[i, j], m_star[i, j] = spec.pair(float(a), float(b))
    e = spec.e_star_Pa
    smooth_area = hertz.contact_area_m2(
        hertz.max_compression_m(m_star[..., None], vels, r_star[..., None], e), r_star[..., None]
    )

    def mean(x: FloatArray) -> FloatArray:
        return np.asarray(np.mean(x, axis=0))

    def std(x: FloatArray) -> FloatArray:
        return np.asarray(np.std(x, axis=0, ddof=ddof))

    return {
        "velocity_m_s": vels,
        "radius_m": radii,
        "radius_b_m": radii_b,
        "real_contact_area_m2_mean": mean(area),
        "real_contact_area_m2_std": std(area),
        # the stored quantile function's levels 1, 10, 19 (0.05, 0.5, 0.95 up to 1 ulp):
        # one sort of the ensemble instead of four
        "real_contact_area_m2_q05": np.ascontiguousarray(quant[_LEVEL_INDEX[0.05]]),
        "real_contact_area_m2_q50": np.ascontiguousarray(quant[_LEVEL_INDEX[0.5]]),
        "real_contact_area_m2_q95": np.ascontiguousarray(quant[_LEVEL_INDEX[0.95]]),
        "real_contact_area_m2_quantiles": np.ascontiguousarray(np.moveaxis(quant, 0, -1)),
        "quantile_levels": QUANTILE_LEVELS.copy(),
        **contact_statistics(arrays, dq, ddof),
        "smooth_contact_area_m2": np.asarray(smooth_area),
        "reduced_radius_m": r_star,
        "reduced_mass_kg": m_star,
        "effective_modulus_Pa": np.asarray(e),
        "charge_density_C_m2": np.asarray(sigma),
        "reference_real_area_m2_mean": np.asarray(ref_mean),
        "achieved_ra_m": ra,
        "achieved_rq_m": rq,
    }


def build_pair_ensemble(
    spec: PairEnsembleSpec,
    *,
    map_batches: object = None,
    batch_size: int | None = None,
) -> dict[str, FloatArray]:
    """Build the particle–particle table arrays (in process, or via ``map_batches(fn, batches)``).

    ``map_batches`` has the signature of :func:`roughcharge.core.ensemble.build_ensemble`'s; the
    batch function is :class:`PairBatchRunner` (picklable).
    """
    if spec.model == "smooth":
        return reduce_pair_batches(spec, [])
    size = CHUNK_SURFACES if batch_size is None else max(1, int(batch_size))
    batches = [(s, min(s + size, spec.surfaces)) for s in range(0, spec.surfaces, size)]
    runner = PairBatchRunner(spec)
    if map_batches is None:
        results = [runner(b) for b in batches]
    else:
        results = list(map_batches(runner, batches))  # type: ignore[operator]
    return reduce_pair_batches(spec, results)


class PairBatchRunner:
    """Picklable ``(start, stop) -> BatchResult`` of a particle–particle ensemble."""

    def __init__(self, spec: PairEnsembleSpec) -> None:
        self.spec = spec

    def __call__(self, bounds: tuple[int, int]) -> BatchResult:
        return simulate_pair_batch(self.spec, bounds[0], bounds[1])


def single_pair_impact(spec: PairEnsembleSpec, *, integrator: str = "energy") -> dict[str, object]:
    """Per-surface results of one (radius a, radius b, velocity) collision (``impact`` CLI).

    ``integrator``: ``energy`` (the fast solve) or ``leapfrog`` (Newton's law for the relative
    approach m* δ'' = −F, the reference; compression and contact time from the trajectory,
    areas and force at its maximum).
    """
    if len(spec.radius_m) != 1 or len(spec.radius_b_m) != 1 or len(spec.velocity_m_s) != 1:
        raise ParameterError("radius_m", "single_pair_impact needs one radius, radius_b, velocity")
    if integrator not in ("energy", "leapfrog"):
        raise ParameterError("integrator", f"must be 'energy' or 'leapfrog', got {integrator!r}")
    r_star, m_star = spec.pair(spec.radius_m[0], spec.radius_b_m[0])
    u = spec.velocity_m_s[0]
    e = spec.e_star_Pa
    base: dict[str, object] = {"mass_kg": m_star, "e_star_Pa": e, "reduced_radius_m": r_star}
    if spec.model == "smooth":
        return {"per_surface": smooth_impact_per_surface(m_star, u, r_star, e), **base}
    rough = spec.equivalent_roughness
    assert rough is not None
    surf = reconstruct(
        rough, cap_radius_m=pair_cap_radius_m(spec), surfaces=spec.surfaces, seed=spec.seed
    )
    geom = wrap_on_core(surf, r_star)
    micro = micro_model(spec.model, rough)
    out = impact_state(geom, m_star, np.array([u]), e, micro)
    per = {k: v[:, 0] for k, v in out.items()}
    if integrator == "leapfrog":
        lf = leapfrog_impact(geom, m_star, u, e)
        st = contact_state(geom, lf["plane_max_m"], e, micro, n_rows=geom.lowest_m.shape[0])
        per.update(
            max_compression_m=lf["max_compression_m"],
            contact_time_s=lf["contact_time_s"],
            real_area_m2=st["real_area_m2"],
            apparent_area_m2=st["apparent_area_m2"],
            macro_area_m2=st["macro_area_m2"],
            max_force_N=st["force_N"],
        )
    return {
        "per_surface": per,
        **base,
        "achieved_ra_m": surf.achieved_ra_m,
        "achieved_rq_m": surf.achieved_rq_m,
    }
