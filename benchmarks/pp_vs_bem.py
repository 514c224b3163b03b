"""Particle–particle contact model vs a BEM of the summed gap of the two reconstructed caps.

Run::

    nice -n 10 .venv/bin/python benchmarks/pp_vs_bem.py --surfaces 2 --grid 256

For each case (PE–PE both ``pe-nascent``; PE (``pe-nascent``) on a smooth glass sphere; radius
ratios 1:1 = 400/400 µm and 1:4 = 200/800 µm; 0.25/0.91/2.5 m/s) and each of ``--surfaces``
ensemble members: the two caps exactly as the table build makes them
(:mod:`roughcharge.core.pair_ensemble`: own descriptors, common seeded cap, seeded relative
orientation) are drawn on one grid, their heights toward the contact plane added (the summed
gap: two elastic bodies with gap h_a + h_b behave as a rigid body of that profile on a
half-space of the two-body E*, Johnson 1985 §4.2), and solved by Tamaas (exact drawing, box
1.6 × the contact zone). Compared with the PP ``persson`` and ``persson-coupled`` models
(macro area: the BEM resolves no micro-roughness):

- equal force: both models at the ``persson`` model's peak force of the impact;
- equal velocity: the BEM's force–approach curve at 0.2/0.5/0.8/1/1.25 × the peak force,
  integrated for ½ m* u² (:func:`roughcharge.service.validation.bem.impact_from_curve`).

Prints per case the mean ratio model/BEM of area and approach (and the spread over members).
One grid only (no convergence estimate): areas on 256² read a few per cent high of 512².
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import numpy as np
from roughcharge.core.contact import ContactGeometry, contact_state
from roughcharge.core.coupled import CapGeometry
from roughcharge.core.impact import solve_plane_for_load
from roughcharge.core.materials import get_material
from roughcharge.core.pair_contact import facing_coordinates, pair_contacts
from roughcharge.core.pair_coupled import pair_coupled_at_load
from roughcharge.core.pair_ensemble import (
    PairCharging,
    PairEnsembleSpec,
    _caps,
    _reconstruct_chunk,
    _solve_cell,
    pair_cap_radius_m,
)
from roughcharge.core.roughness import PE_NASCENT
from roughcharge.service.validation.bem import (
    CURVE_LOAD_FACTORS,
    DEFAULT_DOMAIN_FACTOR,
    bem_contact_area,
    impact_from_curve,
    rasterise,
)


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


def _summed_heights(
    spec: PairEnsembleSpec, pat: object, ra: float, rb: float, k: int, n: int, side: float
) -> np.ndarray:
    """Summed-gap heights (≤ 0, 0 at the first contact) of member k on an n² grid."""
    _, r1, _, r2 = _caps(spec, pat, ra, rb)  # type: ignore[arg-type]
    z = np.zeros((n, n))
    for body, radius, turned in ((pat.first, r1, False), (pat.second, r2, True)):  # type: ignore[attr-defined]
        if body is None:  # a smooth sphere
            cap = CapGeometry(
                np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), radius, "hemisphere"
            )
        else:
            cap = CapGeometry.from_surface_set(body, k, radius)
            if turned:
                x, y = facing_coordinates(cap.x_m, cap.y_m, pat.angle[k])  # type: ignore[attr-defined]
                cap = dataclasses.replace(cap, x_m=np.asarray(x), y_m=np.asarray(y))
        h = rasterise(cap, n, side)
        pl = cap.placement()
        low = pl["lowest_m"][pl["reach"]] if cap.height_m.size else np.zeros(0)
        top = min(float(np.min(low)), 0.0) if low.size else 0.0
        z += top - h  # the body's height toward the contact plane, from the pole
    return np.asarray(np.min(z) - z)


def run_case(
    mat_b: str, rb_rough: bool, ra: float, rb: float, u: float, surfaces: int, grid: int
) -> dict[str, list[float]]:
    pe, other = get_material("PE"), get_material(mat_b)
    sig = PairCharging(charge_density_C_m2=-1e-5)
    rough_b = PE_NASCENT if rb_rough else None
    specs = {}
    for m in ("persson", "persson-coupled"):
        specs[m] = PairEnsembleSpec(
            pe, other, PE_NASCENT, rough_b, m, (u,), (ra,), (rb,), surfaces=surfaces, seed=7,
            charging=sig,
        )  # fmt: skip
    spec = specs["persson"]
    cap_r = pair_cap_radius_m(spec)
    pat = _reconstruct_chunk(spec, cap_r, 0, surfaces)
    vels = np.array([u])
    imp = {m: _solve_cell(s, pat, ra, rb, vels, with_time=False) for m, s in specs.items()}
    first, r1, second, r2 = _caps(spec, pat, ra, rb)
    contacts = pair_contacts(first, r1, second, r2)
    geom = contacts.geometry()
    e = spec.e_star_Pa
    _, m_star = spec.pair(ra, rb)
    out: dict[str, list[float]] = {}

    def add(key: str, value: float) -> None:
        out.setdefault(key, []).append(value)

    for k in range(surfaces):
        force = float(imp["persson"]["max_force_N"][k, 0])
        g1 = _column(geom, k)
        p = solve_plane_for_load(g1, force, e)
        st = contact_state(g1, p, e, spec.micro)
        load = {
            "persson": (float(st["macro_area_m2"][0]), float(p[0] - g1.first_contact_m()[0])),
        }
        cl = pair_coupled_at_load(
            contacts.column(k), float(contacts.core_radius_m[k]), force, e, spec.micro
        )
        load["persson-coupled"] = (cl["macro_area_m2"], cl["approach_m"])
        app = max(float(st["apparent_area_m2"][0]), cl["apparent_area_m2"])
        side = DEFAULT_DOMAIN_FACTOR * 2.0 * math.sqrt(app / math.pi)
        h = _summed_heights(spec, pat, ra, rb, k, grid, side)
        sol = bem_contact_area(h, side, e, force)
        for m, (a_m, d_m) in load.items():
            add(f"{m}|F|area", a_m / sol.area_m2)
            add(f"{m}|F|approach", d_m / sol.approach_m)
        peak = max(force, float(imp["persson-coupled"]["max_force_N"][k, 0]))
        pts = []
        for fac in CURVE_LOAD_FACTORS:
            s = sol if peak * fac == force else bem_contact_area(h, side, e, fac * peak)
            pts.append((fac * peak, s.approach_m, s.area_m2))
        pts.sort(key=lambda t: t[1])
        bem = impact_from_curve(
            [q[1] for q in pts], [q[0] for q in pts], [q[2] for q in pts], 0.5 * m_star * u * u
        )
        for m in specs:
            add(f"{m}|u|area", float(imp[m]["macro_area_m2"][k, 0]) / bem.area_m2)
            add(f"{m}|u|approach", float(imp[m]["max_compression_m"][k, 0]) / bem.approach_m)
        add("bem|u|area_um2", bem.area_m2 * 1e12)
        add("bem|F|area_um2", sol.area_m2 * 1e12)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--surfaces", type=int, default=2)
    ap.add_argument("--grid", type=int, default=256)
    ap.add_argument("--velocities", type=float, nargs="+", default=[0.25, 0.91, 2.5])
    ap.add_argument("--pairs", nargs="+", default=["PE-PE", "PE-glass"])
    ap.add_argument("--ratios", nargs="+", default=["1:1", "1:4"])
    args = ap.parse_args()
    radii = {"1:1": (4e-4, 4e-4), "1:4": (2e-4, 8e-4)}
    print(f"grid {args.grid}^2, {args.surfaces} members, load {os.getloadavg()[0]:.1f}")
    print("case                      model            F:area  F:appr  u:area  u:appr  BEM u-area")
    t0 = time.perf_counter()
    for pair in args.pairs:
        mat_b, rough_b = ("PE", True) if pair == "PE-PE" else ("glass", False)
        for ratio in args.ratios:
            ra, rb = radii[ratio]
            for u in args.velocities:
                res = run_case(mat_b, rough_b, ra, rb, u, args.surfaces, args.grid)
                for m in ("persson", "persson-coupled"):
                    cells = []
                    for key in ("F|area", "F|approach", "u|area", "u|approach"):
                        v = np.asarray(res[f"{m}|{key}"])
                        cells.append(f"{np.mean(v):6.3f}")
                    bem = np.mean(res["bem|u|area_um2"])
                    print(
                        f"{pair:8s} {ratio:4s} {u:4.2f} m/s  {m:16s} "
                        + "  ".join(cells)
                        + f"  {bem:8.1f} µm²",
                        flush=True,
                    )
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
