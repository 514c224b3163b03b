"""Particle–particle contact models vs a BEM of the summed gap of the two reconstructed caps.

The two caps of ensemble member k are exactly those of the table build
(:mod:`roughcharge.core.pair_ensemble`: each body from its own descriptors on the common seeded
cap, the second facing the first at the seeded relative orientation). Both are drawn on one
grid (:func:`roughcharge.service.validation.bem.rasterise`, exact drawing) and their heights
toward the contact plane added: two elastic bodies with the gap h_a + h_b behave as a rigid
body of that summed profile on a half-space of the two-body E* (Johnson 1985, *Contact
Mechanics*, §4.2), which the BEM solves (Tamaas or ContactMechanics, as
:func:`roughcharge.service.validation.bem.bem_contact_area`).

Compared with the particle–particle ``persson`` and ``persson-coupled`` models (their macro
area: the BEM resolves no micro-roughness) at equal force (the ``persson`` model's peak impact
force) and at equal impact velocity (the BEM's force–approach curve at 0.2…1.25 × the peak
force integrated for ½ m* u², :func:`roughcharge.service.validation.bem.impact_from_curve`).

Grid convergence: with three or more grids the BEM area at equal force is extrapolated with
the observed order p of the three finest (A_∞ = A_n + (A_n − A_{n/2})/(2^p − 1)); with fewer
the finest grid is the reference. The equal-velocity BEM area (finest grid) is scaled by the
same factor.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from roughcharge.core.contact import ContactGeometry, contact_state
from roughcharge.core.coupled import CapGeometry
from roughcharge.core.exceptions import ParameterError
from roughcharge.core.impact import solve_plane_for_load
from roughcharge.core.materials import get_material
from roughcharge.core.pair_contact import facing_coordinates, pair_contacts
from roughcharge.core.pair_coupled import pair_coupled_at_load
from roughcharge.core.pair_ensemble import (
    PairCharging,
    PairEnsembleSpec,
    _caps,
    _Patterns,
    _reconstruct_chunk,
    _solve_cell,
    pair_cap_radius_m,
)
from roughcharge.core.roughness import Roughness

from .bem import (
    CURVE_LOAD_FACTORS,
    DEFAULT_DOMAIN_FACTOR,
    SOLVERS,
    bem_contact_area,
    impact_from_curve,
    observed_order,
    rasterise,
)

FloatArray = NDArray[np.float64]

PAIR_MODELS = ("persson", "persson-coupled")
"""The particle–particle models compared."""


def _column(geom: ContactGeometry, k: int) -> ContactGeometry:
    sl = slice(k, k + 1)
    return dataclasses.replace(
        geom,
        lowest_m=np.ascontiguousarray(geom.lowest_m[:, sl]),
        tip_radius_m=np.ascontiguousarray(geom.tip_radius_m[:, sl]),
        sqrt_tip_m=np.ascontiguousarray(geom.sqrt_tip_m[:, sl]),
        base_radius_m=np.ascontiguousarray(geom.base_radius_m[:, sl]),
        height_m=np.ascontiguousarray(geom.height_m[:, sl]),
        rho_m=np.ascontiguousarray(geom.rho_m[:, sl]),
        core_radius_m=np.ascontiguousarray(geom.core_radius_m[sl]),
    )


def summed_gap_heights(
    spec: PairEnsembleSpec,
    pat: _Patterns,
    radius_m: float,
    radius_b_m: float,
    member: int,
    n: int,
    side_m: float,
) -> FloatArray:
    """Heights (m, ≤ 0, 0 at the first contact) of the summed gap of member ``member``.

    Each body's cap is drawn by :func:`roughcharge.service.validation.bem.rasterise` on the
    n × n grid of side ``side_m`` centred on the line of centres (the second body in the
    first's frame), its height toward the contact plane measured from its pole, and the two
    added (a smooth body contributes its sphere).
    """
    _, r1, _, r2 = _caps(spec, pat, radius_m, radius_b_m)
    z = np.zeros((n, n))
    for body, radius, turned in ((pat.first, r1, False), (pat.second, r2, True)):
        if body is None:
            cap = CapGeometry(
                np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), radius, "hemisphere"
            )
        else:
            cap = CapGeometry.from_surface_set(body, member, radius)
            if turned:
                x, y = facing_coordinates(cap.x_m, cap.y_m, pat.angle[member])
                cap = dataclasses.replace(cap, x_m=np.asarray(x), y_m=np.asarray(y))
        h = rasterise(cap, n, side_m)
        low = np.zeros(0)
        if cap.height_m.size:
            pl = cap.placement()
            low = pl["lowest_m"][pl["reach"]]
        top = min(float(np.min(low)), 0.0) if low.size else 0.0
        z += top - h  # this body's height toward the contact plane, from its pole
    return np.asarray(np.min(z) - z)


@dataclass(frozen=True)
class PairBemCase:
    """One member at one velocity: the models and the BEM at equal force and equal velocity.

    ``model_F`` / ``model_u``: per model (area m², approach m) at the BEM's force / after the
    impact; ``bem_area_m2`` and ``bem_approach_m`` per grid at equal force; ``bem_u`` the
    BEM's (area, approach) at equal velocity on the finest grid; ``order`` the observed order
    (NaN with fewer than three grids).
    """

    velocity_m_s: float
    member: int
    force_N: float
    model_F: dict[str, tuple[float, float]]
    model_u: dict[str, tuple[float, float]]
    bem_area_m2: dict[int, float]
    bem_approach_m: dict[int, float]
    bem_u: tuple[float, float]
    order: float

    @property
    def area_factor(self) -> float:
        """Converged / finest-grid BEM area (1 without a three-grid estimate)."""
        g = sorted(self.bem_area_m2)
        if not math.isfinite(self.order) or len(g) < 3:
            return 1.0
        a1, a2 = self.bem_area_m2[g[-2]], self.bem_area_m2[g[-1]]
        r = g[-1] / g[-2]
        return float((a2 + (a2 - a1) / (r**self.order - 1.0)) / a2)

    def ratios(self) -> dict[str, float]:
        """model / converged BEM for ``{model}|{F,u}|{area,approach}``."""
        fine = max(self.bem_area_m2)
        ref_a = self.bem_area_m2[fine] * self.area_factor
        ref_d = self.bem_approach_m[fine]
        out: dict[str, float] = {}
        for m, (a, d) in self.model_F.items():
            out[f"{m}|F|area"] = a / ref_a
            out[f"{m}|F|approach"] = d / ref_d
        for m, (a, d) in self.model_u.items():
            out[f"{m}|u|area"] = a / (self.bem_u[0] * self.area_factor)
            out[f"{m}|u|approach"] = d / self.bem_u[1]
        return out


def validate_bem_pair(
    *,
    particle: str = "PE",
    particle_b: str = "PE",
    roughness: Roughness,
    roughness_b: Roughness | None,
    radius_m: float = 400e-6,
    radius_b_m: float = 400e-6,
    velocities_m_s: Sequence[float] = (0.25, 0.91, 2.5),
    surfaces: int = 2,
    seed: int = 7,
    grids: Sequence[int] = (256,),
    solver: str = "tamaas",
    domain_factor: float = DEFAULT_DOMAIN_FACTOR,
    progress: Any = None,
) -> list[PairBemCase]:
    """The PP ``persson`` and ``persson-coupled`` models vs a BEM of the summed gap.

    Parameters
    ----------
    particle, particle_b : str
        Material names of the two bodies.
    roughness, roughness_b : Roughness
        Their roughness (``roughness_b`` None: a smooth b).
    radius_m, radius_b_m : float
        DEM radii (m).
    velocities_m_s : sequence of float
        Relative normal impact velocities (m/s).
    surfaces, seed : int
        Ensemble members 0 … surfaces−1 of the table streams of ``seed``.
    grids : sequence of int
        BEM grid sizes n (n × n), each in [16, 4096]; three or more give the observed order.
    solver : {"tamaas", "contactmechanics"}
    domain_factor : float
        Box side over the contact zone's diameter (> 1).
    progress : callable, optional
        ``progress(fraction, message)``.
    """
    if solver not in SOLVERS:
        raise ParameterError("--solver", f"must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if not 1 <= surfaces <= 100:
        raise ParameterError("--surfaces", f"must be in [1, 100], got {surfaces}")
    if not grids or any(int(g) < 16 or int(g) > 4096 for g in grids):
        raise ParameterError("--grid", "each grid size must be in [16, 4096]")
    if not domain_factor > 1.0:
        raise ParameterError("--domain-factor", f"must be > 1, got {domain_factor}")
    vels = tuple(sorted({float(v) for v in velocities_m_s}))
    if not vels or any(not (v > 0 and math.isfinite(v)) for v in vels):
        raise ParameterError("--velocities", "must be finite and > 0")
    grid_list = sorted({int(g) for g in grids})
    fine = grid_list[-1]
    mat_a, mat_b = get_material(particle), get_material(particle_b)
    sig = PairCharging(charge_density_C_m2=-1e-5)  # the mechanics do not depend on it
    specs: dict[str, PairEnsembleSpec] = {}
    for m in PAIR_MODELS:
        specs[m] = PairEnsembleSpec(
            mat_a, mat_b, roughness, roughness_b, m, vels, (float(radius_m),),
            (float(radius_b_m),), surfaces=surfaces, seed=seed, charging=sig,
        )  # fmt: skip
    spec = specs["persson"]
    pat = _reconstruct_chunk(spec, pair_cap_radius_m(spec), 0, surfaces)
    ra, rb = float(radius_m), float(radius_b_m)
    imp = {
        m: _solve_cell(s, pat, ra, rb, np.array(vels), with_time=False) for m, s in specs.items()
    }
    first, r1, second, r2 = _caps(spec, pat, ra, rb)
    contacts = pair_contacts(first, r1, second, r2)
    geom = contacts.geometry()
    e = spec.e_star_Pa
    _, m_star = spec.pair(ra, rb)
    cases: list[PairBemCase] = []
    total = surfaces * len(vels)
    for k in range(surfaces):
        g1 = _column(geom, k)
        col = contacts.column(k)
        core = float(contacts.core_radius_m[k])
        for j, u in enumerate(vels):
            force = float(imp["persson"]["max_force_N"][k, j])
            p = solve_plane_for_load(g1, force, e)
            st = contact_state(g1, p, e, spec.micro)
            model_f = {
                "persson": (float(st["macro_area_m2"][0]), float(p[0] - g1.first_contact_m()[0]))
            }
            cl = pair_coupled_at_load(col, core, force, e, spec.micro)
            model_f["persson-coupled"] = (cl["macro_area_m2"], cl["approach_m"])
            app = max(float(st["apparent_area_m2"][0]), cl["apparent_area_m2"])
            side = domain_factor * 2.0 * math.sqrt(app / math.pi)
            areas: dict[int, float] = {}
            approaches: dict[int, float] = {}
            h = np.zeros(0)
            for n in grid_list:
                h = summed_gap_heights(spec, pat, ra, rb, k, n, side)
                sol = bem_contact_area(h, side, e, force, solver=solver)
                areas[n], approaches[n] = sol.area_m2, sol.approach_m
            peak = max(force, float(imp["persson-coupled"]["max_force_N"][k, j]))
            pts = []
            for fac in CURVE_LOAD_FACTORS:
                load = fac * peak
                if load == force:
                    pts.append((load, approaches[fine], areas[fine]))
                    continue
                s = bem_contact_area(h, side, e, load, solver=solver)
                pts.append((load, s.approach_m, s.area_m2))
            pts.sort(key=lambda t: t[1])
            bem = impact_from_curve(
                [q[1] for q in pts], [q[0] for q in pts], [q[2] for q in pts], 0.5 * m_star * u * u
            )
            model_u = {
                m: (float(imp[m]["macro_area_m2"][k, j]), float(imp[m]["max_compression_m"][k, j]))
                for m in PAIR_MODELS
            }
            cases.append(
                PairBemCase(
                    u, k, force, model_f, model_u, areas, approaches,
                    (bem.area_m2, bem.approach_m), observed_order(areas),
                )
            )  # fmt: skip
            if progress is not None:
                progress(len(cases) / total, f"member {k}, {u} m/s done")
    return cases


def pair_report_lines(cases: Sequence[PairBemCase]) -> list[str]:
    """One line per velocity and model: mean (min…max) of model/BEM over the members."""
    lines = ["u (m/s)  model             F: area   approach   u: area   approach   order"]
    for u in sorted({c.velocity_m_s for c in cases}):
        sel = [c for c in cases if c.velocity_m_s == u]
        ratios = [c.ratios() for c in sel]
        orders = [c.order for c in sel if math.isfinite(c.order)]
        order = f"{np.mean(orders):.2f}" if orders else "-"
        for m in PAIR_MODELS:
            cells = []
            for key in ("F|area", "F|approach", "u|area", "u|approach"):
                v = np.array([r[f"{m}|{key}"] for r in ratios])
                cells.append(f"{np.mean(v):7.3f}")
            lines.append(f"{u:7.2f}  {m:16s}  " + "  ".join(cells) + f"   {order}")
    return lines
