"""BEM cross-check of the macro contact model (issue 7, ``roughcharge validate-bem``).

The macro model (PHYSICS.md §3) sums independent Hertz contacts: it neglects the elastic
interaction between asperities (the displacement one contact causes at another) and between
asperities and the core. Here a reconstructed cap is rasterised on a square grid and the same
contact is solved with a boundary-element method that includes all interactions: Tamaas
(Frérot, Anciaux & Molinari 2020, JOSS 5, 2121), ``PolonskyKeerRey`` (Polonsky & Keer 1999,
Wear 231, 206), at the same total force as the macro model's maximum impact force.

Geometry on the grid (heights toward the wall, relative to the first contact point): the core
and every hemispherical asperity are represented by their Hertz paraboloids, core
z_c = s²/(2 r_core), asperity i z_i = l_i + |s - c_i|²/(2 r_i) inside its footprint, with
l_i the lowest point of :func:`roughcharge.core.contact.wrap_on_core` and c_i the wall-plane
projection of
its centre on the core; the body's surface is the lower envelope min(z_c, z_i). Using the same
paraboloids as Hertz leaves elastic interaction (and the grid) as the only differences.
The elastic half-space has E = E*, ν = 0 (the particle on a rigid wall, or both bodies folded
into E*). Tamaas' ``basic_2d`` model is periodic: the box is ``domain_factor`` × the contact
zone's diameter so that periodic images are far (their effect shrinks with the factor).

Areas are compared without micro-roughness (macro model ``macro_contact_area_m2`` vs the BEM's
contact fraction × L²).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from roughcharge.core import hertz
from roughcharge.core.contact import contact_state, micro_model, wrap_on_core
from roughcharge.core.ensemble import EnsembleSpec, cap_radius_m
from roughcharge.core.exceptions import MissingExtraError, ParameterError
from roughcharge.core.impact import impact_state
from roughcharge.core.materials import get_material
from roughcharge.core.reconstruction import SurfaceSet, reconstruct
from roughcharge.core.roughness import PE_NASCENT, Roughness

FloatArray = NDArray[np.float64]

DEFAULT_VELOCITIES_M_S = (0.25, 0.91, 2.5)
DEFAULT_GRIDS = (256, 512)
DEFAULT_DOMAIN_FACTOR = 1.6
"""Box side L = factor × 2 ρ_out, ρ_out the macro model's outermost patch edge."""


def _tamaas() -> Any:
    try:
        import tamaas
    except ImportError as exc:
        raise MissingExtraError("BEM validation", "validation", "tamaas") from exc
    tamaas.set_log_level(tamaas.LogLevel.error)
    return tamaas


def rasterise_cap(
    surfaces: SurfaceSet, column: int, dem_radius_m: float, n: int, side_m: float
) -> FloatArray:
    """Heights (m) of one reconstructed cap toward the wall on an n × n grid of side ``side_m``.

    Returns h(x, y) = z_first - z(x, y) ≤ 0 (0 at the first contact point), the convention of a
    rigid rough surface pressed onto a flat elastic half-space (Tamaas). Grid points are cell
    centres of the square [-L/2, L/2]² centred on the pole.

    Parameters
    ----------
    surfaces : SurfaceSet
        Hemispherical patterns (``shape == "hemisphere"``).
    column : int
        Which surface of the set.
    dem_radius_m : float
        Particle (mean-surface) radius R (m).
    n : int
        Grid points per side.
    side_m : float
        Box side L (m).
    """
    if surfaces.shape != "hemisphere":
        raise ParameterError("roughness.shape", "the BEM check supports hemispherical asperities")
    if n < 16:
        raise ParameterError("grid", f"must be >= 16, got {n}")
    core = float(dem_radius_m - surfaces.mean_height_m[column])
    x = (np.arange(n) + 0.5) * (side_m / n) - side_m / 2
    xx, yy = np.meshgrid(x, x, indexing="ij")
    z = (xx * xx + yy * yy) / (2.0 * core)
    valid = surfaces.valid[:, column]
    px = surfaces.x_m[valid, column]
    py = surfaces.y_m[valid, column]
    r = surfaces.base_radius_m[valid, column]
    rho = np.hypot(px, py)
    theta = rho / core
    scale = np.where(rho > 0, core * np.sin(theta) / np.where(rho > 0, rho, 1.0), 1.0)
    cx, cy = px * scale, py * scale
    low = core * (1.0 - np.cos(theta)) - r
    dx = side_m / n
    for i in np.nonzero((np.abs(cx) < side_m / 2 + r) & (np.abs(cy) < side_m / 2 + r))[0]:
        i0 = max(0, math.floor((cx[i] - r[i] + side_m / 2) / dx))
        i1 = min(n, math.ceil((cx[i] + r[i] + side_m / 2) / dx) + 1)
        j0 = max(0, math.floor((cy[i] - r[i] + side_m / 2) / dx))
        j1 = min(n, math.ceil((cy[i] + r[i] + side_m / 2) / dx) + 1)
        if i0 >= i1 or j0 >= j1:
            continue
        sx = xx[i0:i1, j0:j1] - cx[i]
        sy = yy[i0:i1, j0:j1] - cy[i]
        s2 = sx * sx + sy * sy
        zi = np.where(s2 < r[i] ** 2, low[i] + s2 / (2.0 * r[i]), np.inf)
        np.minimum(z[i0:i1, j0:j1], zi, out=z[i0:i1, j0:j1])
    return np.asarray(float(np.min(z)) - z)


@dataclass(frozen=True)
class BemSolution:
    """One BEM solve: contact area (m²), contact fraction, wall time (s), iterations' error."""

    area_m2: float
    fraction: float
    time_s: float
    error: float


def bem_contact_area(
    heights_m: FloatArray,
    side_m: float,
    e_star_Pa: float,
    force_N: float,
    *,
    tol: float = 1e-10,
) -> BemSolution:
    """Contact area of a rigid surface ``heights_m`` on an elastic half-space at ``force_N``.

    Tamaas ``basic_2d`` (periodic), PolonskyKeerRey at mean pressure F / L², E = E*, ν = 0.
    """
    if not (force_N > 0 and math.isfinite(force_N)):
        raise ParameterError("force_N", f"must be finite and > 0, got {force_N}")
    tm = _tamaas()
    n = int(heights_m.shape[0])
    model = tm.ModelFactory.createModel(tm.model_type.basic_2d, [side_m, side_m], [n, n])
    model.E = float(e_star_Pa)
    model.nu = 0.0
    solver = tm.PolonskyKeerRey(
        model,
        np.ascontiguousarray(heights_m),
        tol,
        tm.PolonskyKeerRey.pressure,
        tm.PolonskyKeerRey.pressure,
    )
    t0 = time.perf_counter()
    err = float(solver.solve(force_N / side_m**2))
    dt = time.perf_counter() - t0
    frac = float(np.mean(np.asarray(model.traction) > 0))
    return BemSolution(frac * side_m**2, frac, dt, err)


@dataclass(frozen=True)
class BemCase:
    """Macro model vs BEM for one surface at one velocity.

    Attributes
    ----------
    velocity_m_s : float
    surface : int
    force_N : float
        Macro model's maximum impact force (the BEM load).
    macro_area_m2 : float
        A_p + Σ A_c,i at maximum compression (no micro-roughness).
    side_m : float
        BEM box side L.
    bem_area_m2 : dict grid -> float
    bem_time_s : dict grid -> float
    macro_time_s : float
        Wall time of one macro solve (energy balance + contact state) for this surface.
    n_contacts : float
        Asperities in contact in the macro model.
    """

    velocity_m_s: float
    surface: int
    force_N: float
    macro_area_m2: float
    side_m: float
    bem_area_m2: dict[int, float]
    bem_time_s: dict[int, float]
    macro_time_s: float
    n_contacts: float


def _macro_timing(
    geom: Any, mass: float, u: float, e_star: float, micro: Any, repeats: int = 20
) -> float:
    t0 = time.perf_counter()
    for _ in range(repeats):
        res = impact_state(geom, mass, np.array([u]), e_star, micro, with_time=False)
        contact_state(geom, res["plane_max_m"][:, 0], e_star, micro)
    return (time.perf_counter() - t0) / repeats


def validate_bem(
    *,
    surfaces: int = 3,
    velocities_m_s: Sequence[float] = DEFAULT_VELOCITIES_M_S,
    grids: Sequence[int] = DEFAULT_GRIDS,
    seed: int = 0,
    radius_m: float = 400e-6,
    roughness: Roughness = PE_NASCENT,
    domain_factor: float = DEFAULT_DOMAIN_FACTOR,
    particle: str = "PE",
    wall: str = "stainless-steel",
    progress: Any = None,
) -> list[BemCase]:
    """Compare macro-model and BEM contact areas for ``surfaces`` caps at each velocity.

    Parameters
    ----------
    surfaces : int
        Reconstructed surfaces (ensemble surfaces 0 … surfaces-1 of ``seed``).
    velocities_m_s : sequence of float
        Impact velocities (m/s), ascending.
    grids : sequence of int
        Grid sizes n (n × n) of the resolution study, each ≥ 16.
    seed : int
    radius_m : float
        Particle (DEM) radius (m).
    roughness : Roughness
        Hemispherical roughness (default ``pe-nascent``).
    domain_factor : float
        Box side over the contact zone's diameter (> 1).
    particle, wall : str
        Material names.
    progress : callable, optional
        ``progress(fraction, message)``.

    Returns
    -------
    list of BemCase
    """
    _tamaas()
    if surfaces < 1 or surfaces > 100:
        raise ParameterError("--surfaces", f"must be in [1, 100], got {surfaces}")
    vels = tuple(float(v) for v in velocities_m_s)
    if not vels or any(not (v > 0 and math.isfinite(v)) for v in vels):
        raise ParameterError("--velocities", "must be finite and > 0")
    vels = tuple(sorted(set(vels)))
    if not grids or any(int(g) < 16 or int(g) > 4096 for g in grids):
        raise ParameterError("--grid", "each grid size must be in [16, 4096]")
    if not domain_factor > 1.0:
        raise ParameterError("--domain-factor", f"must be > 1, got {domain_factor}")
    spec = EnsembleSpec(
        get_material(particle),
        get_material(wall),
        roughness,
        "macro",
        vels,
        (float(radius_m),),
        surfaces=surfaces,
        seed=seed,
    )
    e_star = spec.e_star_Pa
    surf = reconstruct(roughness, cap_radius_m=cap_radius_m(spec), surfaces=surfaces, seed=seed)
    geom = wrap_on_core(surf, float(radius_m))
    micro = micro_model("macro", None)
    mass = float(hertz.mass_kg(radius_m, spec.particle.density_kg_m3))
    res = impact_state(geom, mass, np.asarray(vels), e_star, micro, with_time=False)
    cases: list[BemCase] = []
    total = len(vels) * surfaces
    for j, u in enumerate(vels):
        st = contact_state(geom, res["plane_max_m"][:, j], e_star, micro)
        for k in range(surfaces):
            one = wrap_on_core(_column(surf, k), float(radius_m))
            t_macro = _macro_timing(one, mass, u, e_star, micro)
            rho_out = math.sqrt(float(st["apparent_area_m2"][k]) / math.pi)
            side = domain_factor * 2.0 * rho_out
            areas: dict[int, float] = {}
            times: dict[int, float] = {}
            for n in grids:
                h = rasterise_cap(surf, k, float(radius_m), int(n), side)
                sol = bem_contact_area(h, side, e_star, float(res["max_force_N"][k, j]))
                areas[int(n)] = sol.area_m2
                times[int(n)] = sol.time_s
            cases.append(
                BemCase(
                    u,
                    k,
                    float(res["max_force_N"][k, j]),
                    float(res["macro_area_m2"][k, j]),
                    side,
                    areas,
                    times,
                    t_macro,
                    float(st["n_contacts"][k]),
                )
            )
            if progress is not None:
                progress(len(cases) / total, f"u = {u:.3g} m/s, surface {k}")
    return cases


def _column(surf: SurfaceSet, k: int) -> SurfaceSet:
    """Surface k of a set as a one-surface set."""
    sl = slice(k, k + 1)
    return SurfaceSet(
        x_m=surf.x_m[:, sl],
        y_m=surf.y_m[:, sl],
        base_radius_m=surf.base_radius_m[:, sl],
        height_m=surf.height_m[:, sl],
        valid=surf.valid[:, sl],
        order=surf.order[:, sl],
        cap_radius_m=surf.cap_radius_m,
        mean_height_m=surf.mean_height_m[sl],
        achieved_ra_m=surf.achieved_ra_m[sl],
        achieved_rq_m=surf.achieved_rq_m[sl],
        coverage=surf.coverage[sl],
        shape=surf.shape,
        first_index=surf.first_index + k,
    )


def report_lines(cases: Sequence[BemCase]) -> list[str]:
    """Human-readable summary: one line per velocity, then the grid-convergence line."""
    if not cases:
        return []
    grids = sorted(cases[0].bem_area_m2)
    fine = grids[-1]
    lines = []
    for u in sorted({c.velocity_m_s for c in cases}):
        cs = [c for c in cases if c.velocity_m_s == u]
        ratio = np.array([c.macro_area_m2 / c.bem_area_m2[fine] for c in cs])
        tm_ = float(np.mean([c.macro_time_s for c in cs]))
        tb = float(np.mean([c.bem_time_s[fine] for c in cs]))
        bem = "  ".join(
            f"A_BEM({g}²) = {np.mean([c.bem_area_m2[g] for c in cs]) * 1e12:.4g}" for g in grids
        )
        lines.append(
            f"u = {u:.3g} m/s ({len(cs)} surfaces): F = "
            f"{np.mean([c.force_N for c in cs]) * 1e3:.3g} mN, "
            f"{np.mean([c.n_contacts for c in cs]):.0f} asperity contacts, A_macro = "
            f"{np.mean([c.macro_area_m2 for c in cs]) * 1e12:.4g} µm², {bem} µm²; "
            f"A_macro/A_BEM({fine}²) = {np.mean(ratio):.3f} ± "
            f"{np.std(ratio, ddof=1) if ratio.size > 1 else 0.0:.3f}; "
            f"time per solve: macro {tm_ * 1e3:.3g} ms, BEM({fine}²) {tb:.3g} s "
            f"(macro {tb / tm_:.3g}× faster)"
        )
    if len(grids) >= 2:
        conv = np.array([c.bem_area_m2[grids[0]] / c.bem_area_m2[fine] for c in cases])
        tcoarse = float(np.mean([c.bem_time_s[grids[0]] for c in cases]))
        lines.append(
            f"grid convergence: A_BEM({grids[0]}²)/A_BEM({fine}²) = {np.mean(conv):.3f} "
            f"(min {np.min(conv):.3f}, max {np.max(conv):.3f}) over {conv.size} cases; "
            f"mean BEM time {tcoarse:.3g} s at {grids[0]}², box side L = "
            f"{np.mean([c.side_m for c in cases]) * 1e6:.3g} µm, pixel "
            f"{np.mean([c.side_m for c in cases]) / fine * 1e6:.3g} µm at {fine}²"
        )
    return lines
