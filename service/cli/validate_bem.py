"""``roughcharge validate-bem``: macro contact model vs a boundary-element solve (Tamaas)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from roughcharge.core.exceptions import ParameterError
from roughcharge.service.validation.bem import (
    DEFAULT_DOMAIN_FACTOR,
    DEFAULT_GRIDS,
    DEFAULT_VELOCITIES_M_S,
    report_lines,
    validate_bem,
)


def register(sub: Any) -> None:
    """Add the ``validate-bem`` subcommand."""
    p = sub.add_parser(
        "validate-bem",
        help="compare the macro model's contact area with a BEM solve (needs the "
        "'validation' extra, tamaas)",
    )
    p.add_argument("--surfaces", type=int, default=3, help="reconstructed surfaces (default 3)")
    p.add_argument(
        "--velocities",
        type=float,
        nargs="+",
        default=list(DEFAULT_VELOCITIES_M_S),
        help="impact velocities (m/s)",
    )
    p.add_argument(
        "--grid",
        type=int,
        nargs="+",
        default=list(DEFAULT_GRIDS),
        help="BEM grid sizes n (n × n) of the resolution study (default 256 512)",
    )
    p.add_argument("--radius-m", type=float, default=400e-6, help="particle radius (m)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--domain-factor",
        type=float,
        default=DEFAULT_DOMAIN_FACTOR,
        help="BEM box side / contact-zone diameter (> 1)",
    )
    p.add_argument("--json", action="store_true", help="print the cases as JSON lines too")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the cross-check and print one line per velocity plus the grid convergence."""
    if not args.radius_m > 0:
        raise ParameterError("--radius-m", f"must be > 0, got {args.radius_m}")
    t0 = time.perf_counter()

    def progress(frac: float, msg: str) -> None:
        print(
            f"[{time.perf_counter() - t0:6.1f} s {100 * frac:5.1f} %] {msg}",
            file=sys.stderr,
            flush=True,
        )

    cases = validate_bem(
        surfaces=args.surfaces,
        velocities_m_s=args.velocities,
        grids=args.grid,
        seed=args.seed,
        radius_m=args.radius_m,
        domain_factor=args.domain_factor,
        progress=progress,
    )
    print(
        f"BEM cross-check (Tamaas PolonskyKeerRey, periodic half-space E = E*, ν = 0) vs the "
        f"macro model at the same force (its maximum impact force): PE on stainless steel, "
        f"r = {args.radius_m * 1e6:.0f} µm, pe-nascent, no micro-roughness"
    )
    for line in report_lines(cases):
        print(line)
    if args.json:
        for c in cases:
            print(
                json.dumps(
                    {
                        "velocity_m_s": c.velocity_m_s,
                        "surface": c.surface,
                        "force_N": c.force_N,
                        "macro_area_m2": c.macro_area_m2,
                        "bem_area_m2": c.bem_area_m2,
                        "bem_time_s": c.bem_time_s,
                        "macro_time_s": c.macro_time_s,
                        "side_m": c.side_m,
                    }
                )
            )
    return 0
