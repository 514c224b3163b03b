"""Particle–particle contact models vs a BEM of the summed gap of the two reconstructed caps.

Run::

    nice -n 10 .venv/bin/python benchmarks/pp_vs_bem.py --surfaces 2 --grid 512

The matrix of the particle–particle accuracy target: PE–PE (both ``pe-nascent``) and PE
(``pe-nascent``) on a smooth glass sphere; radius ratios 1:1 (400/400 µm) and 1:4
(200/800 µm); 0.25/0.91/2.5 m/s; the PP ``persson`` and ``persson-coupled`` models against a
Tamaas BEM of the summed gap of the same two caps the table build makes
(:func:`roughcharge.service.validation.bem_pair.validate_bem_pair`, the ``validate-bem --pair``
mode), at equal force and at equal impact velocity. Prints per case and model the mean over
the members of model/BEM for area and approach (the 5 % target: 0.95…1.05). With one grid the
finest grid is the reference (areas on 256² read a few per cent high of 512²); give three
grids for the observed-order extrapolation.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from roughcharge.core.roughness import PE_NASCENT
from roughcharge.service.validation.bem_pair import PAIR_MODELS, validate_bem_pair


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--surfaces", type=int, default=2)
    ap.add_argument("--grid", type=int, nargs="+", default=[256])
    ap.add_argument("--velocities", type=float, nargs="+", default=[0.25, 0.91, 2.5])
    ap.add_argument("--pairs", nargs="+", default=["PE-PE", "PE-glass"])
    ap.add_argument("--ratios", nargs="+", default=["1:1", "1:4"])
    args = ap.parse_args()
    radii = {"1:1": (4e-4, 4e-4), "1:4": (2e-4, 8e-4)}
    print(f"grids {args.grid}, {args.surfaces} members, 1-min load {os.getloadavg()[0]:.1f}")
    print("case                      model             F:area  F:appr  u:area  u:appr  BEM u-area")
    t0 = time.perf_counter()
    for pair in args.pairs:
        mat_b, rough_b = ("PE", PE_NASCENT) if pair == "PE-PE" else ("glass", None)
        for ratio in args.ratios:
            ra, rb = radii[ratio]
            cases = validate_bem_pair(
                particle_b=mat_b, roughness=PE_NASCENT, roughness_b=rough_b, radius_m=ra,
                radius_b_m=rb, velocities_m_s=args.velocities, surfaces=args.surfaces,
                grids=args.grid,
            )  # fmt: skip
            for u in sorted(set(args.velocities)):
                sel = [c for c in cases if c.velocity_m_s == u]
                bem = np.mean([c.bem_u[0] * c.area_factor for c in sel]) * 1e12
                for m in PAIR_MODELS:
                    cells = [
                        f"{np.mean([c.ratios()[f'{m}|{key}'] for c in sel]):6.3f}"
                        for key in ("F|area", "F|approach", "u|area", "u|approach")
                    ]
                    print(
                        f"{pair:8s} {ratio:4s} {u:4.2f} m/s  {m:16s}  "
                        + "  ".join(cells)
                        + f"  {bem:8.1f} µm²",
                        flush=True,
                    )
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
