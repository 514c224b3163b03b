"""Speed of the coupled contact model against one BEM solve, per surface.

Run::

    nice -n 10 .venv/bin/python benchmarks/coupled_vs_bem.py --surfaces 5 --grid 512

For each of ``--surfaces`` reconstructed ``pe-nascent`` caps (PE on stainless steel) at every
(radius, velocity): the impact solve of the macro model and of the coupled model (best of
``--repeat``, contact time off, as the BEM comparison) and, side by side in the same run, one
Tamaas solve (exact drawing, ``--grid``², at the macro model's peak force, box 1.6 × the
contact zone) — the unit of which an equal-velocity BEM comparison needs several. Prints the
median times and the ratios next to the issue's goal (coupled ≥ 1000× faster than the BEM at
512²), and the machine load (``os.getloadavg``).
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from roughcharge.core import hertz
from roughcharge.core.ensemble import EnsembleSpec, cap_radius_m
from roughcharge.core.materials import get_material
from roughcharge.core.reconstruction import reconstruct
from roughcharge.core.roughness import PE_NASCENT
from roughcharge.service.validation.bem import (
    DEFAULT_DOMAIN_FACTOR,
    bem_contact_area,
    cap_from_surface_set,
    coupled_impact,
    macro_impact,
    rasterise,
)


def _best(fn: object, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--surfaces", type=int, default=5)
    ap.add_argument("--grid", type=int, default=512)
    ap.add_argument("--radii", type=float, nargs="+", default=[2e-4, 4e-4, 1e-3])
    ap.add_argument("--velocities", type=float, nargs="+", default=[0.05, 0.91, 5.0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    rows = []
    for r in args.radii:
        spec = EnsembleSpec(
            get_material("PE"),
            get_material("stainless-steel"),
            PE_NASCENT,
            "macro",
            tuple(args.velocities),
            (r,),
            surfaces=args.surfaces,
        )
        e = spec.e_star_Pa
        m = float(hertz.mass_kg(r, spec.particle.density_kg_m3))
        surf = reconstruct(
            PE_NASCENT, cap_radius_m=cap_radius_m(spec), surfaces=args.surfaces, seed=0
        )
        for u in args.velocities:
            tm, tc, tb = [], [], []
            for k in range(args.surfaces):
                cap = cap_from_surface_set(surf, k, r)
                mi = macro_impact(cap, m, u, e)
                ci = coupled_impact(cap, m, u, e)
                tm.append(_best(lambda c=cap, m=m, u=u, e=e: macro_impact(c, m, u, e), args.repeat))
                tc.append(
                    _best(lambda c=cap, m=m, u=u, e=e: coupled_impact(c, m, u, e), args.repeat)
                )
                rho = math.sqrt(max(mi.apparent_area_m2, ci.apparent_area_m2) / math.pi)
                side = DEFAULT_DOMAIN_FACTOR * 2 * rho
                h = rasterise(cap, args.grid, side)
                if not tb:  # warm-up: library import, FFT plans
                    bem_contact_area(h, side, e, mi.force_N)
                t0 = time.perf_counter()
                bem_contact_area(h, side, e, mi.force_N)
                tb.append(time.perf_counter() - t0)
            row = (r, u, float(np.median(tm)), float(np.median(tc)), float(np.median(tb)))
            rows.append(row)
            print(
                f"r = {r * 1e6:.0f} µm, u = {u:.3g} m/s: macro {row[2] * 1e3:.3g} ms, coupled "
                f"{row[3] * 1e3:.3g} ms, BEM({args.grid}²) one solve {row[4]:.3g} s; "
                f"BEM/coupled {row[4] / row[3]:.3g}× (goal ≥ 1000×), BEM/macro "
                f"{row[4] / row[2]:.3g}×",
                flush=True,
            )
    ratios = np.array([row[4] / row[3] for row in rows])
    print(
        f"median BEM/coupled {np.median(ratios):.3g}× (min {ratios.min():.3g}, max "
        f"{ratios.max():.3g}) over {len(rows)} cells × {args.surfaces} surfaces; "
        f"load average after: {os.getloadavg()}"
    )


if __name__ == "__main__":
    main()
