"""The whole reproduction: experiments → figures → claims (``roughcharge reproduce``)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from roughcharge.core.exceptions import ParameterError
from roughcharge.core.roughness import PE_NASCENT
from roughcharge.service.pipeline.builder import pool_map_batches

from . import claims as cl
from . import experiments as ex
from . import figures as fg

ProgressFn = Callable[[float, str], None]

#: Ensemble sizes of the paper: 2000 shaker surfaces, 500 plate surfaces; the roughness sweep
#: (Fig. "r", no size given) uses 500.
DEFAULT_SURFACES = {"shaker": 2000, "sweep": 500, "plates": 500}


def quick_run_notice(surfaces: int | None) -> str | None:
    """The warning of a run with fewer surfaces than the paper's ensembles, else None.

    Its numbers (ratios, ranges, holds/does not) move with the ensemble: indicative only.
    """
    if surfaces is None:
        return None
    smaller = {k: v for k, v in DEFAULT_SURFACES.items() if surfaces < v}
    if not smaller:
        return None
    which = ", ".join(f"{k} {v}" for k, v in smaller.items())
    return (
        f"quick run: {surfaces} surfaces per ensemble, below the paper's ({which}): the numbers "
        "and claim verdicts are indicative only; run without --surfaces for the reported ones"
    )


#: Share of the total run time of each stage (progress reporting only).
_STAGES = (
    ("impact", 0.12),
    ("literal", 0.1),
    ("slopes", 0.05),
    ("sweep", 0.4),
    ("plates", 0.2),
    ("maps", 0.13),
)


@dataclass(frozen=True)
class Reproduction:
    """Outputs of :func:`reproduce`: file paths, the claims and the wall time (s)."""

    figures: dict[str, Path]
    claims_md: Path
    claims_json: Path
    claims: list[cl.Claim]
    elapsed_s: float


def _stage(progress: ProgressFn | None, name: str) -> ProgressFn | None:
    if progress is None:
        return None
    lo = 0.0
    for key, share in _STAGES:
        if key == name:
            break
        lo += share
    share = dict(_STAGES)[name]

    def inner(frac: float, msg: str) -> None:
        progress(min(lo + share * frac, 1.0), msg)

    return inner


def _json_list(x: Any) -> Any:
    arr = np.asarray(x, dtype=float)
    return (
        [None if not math.isfinite(v) else float(v) for v in arr.ravel()]
        if arr.ndim <= 1
        else [_json_list(r) for r in arr]
    )


def reproduce(
    out_dir: Path,
    *,
    surfaces: int | None = None,
    seed: int = 0,
    workers: int | None = None,
    progress: ProgressFn | None = None,
) -> Reproduction:
    """Run every experiment, write the PNG figures, ``claims.md`` and ``claims.json``.

    Parameters
    ----------
    out_dir : Path
        Output folder (created).
    surfaces : int, optional
        Overrides every ensemble size (quick runs); default :data:`DEFAULT_SURFACES`.
    seed : int
        Ensemble seed (surface k of an ensemble uses ``default_rng([seed, k])``).
    workers : int, optional
        Worker processes for the surface batches (default: all cores; 1 = in process).
    progress : callable, optional
        ``progress(fraction, message)``.
    """
    if surfaces is not None and not 1 <= surfaces <= 100000:
        raise ParameterError("--surfaces", f"must be in [1, 100000], got {surfaces}")
    if seed < 0:
        raise ParameterError("--seed", f"must be >= 0, got {seed}")
    n_workers = max(1, int(workers if workers is not None else (os.cpu_count() or 1)))
    sizes = {k: (surfaces if surfaces is not None else v) for k, v in DEFAULT_SURFACES.items()}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pool: ex.PoolFactory | None = None
    if n_workers > 1:

        def pool(p: ProgressFn | None) -> ex.MapBatches:
            return pool_map_batches(n_workers, p)

    def batch(n: int) -> int:
        return max(1, min(250, math.ceil(n / (2 * n_workers))))

    imp = ex.impact_study(
        sizes["shaker"],
        seed,
        pool=pool,
        batch_size=batch(sizes["shaker"]),
        progress=_stage(progress, "impact"),
    )
    literal = ex.impact_study(
        sizes["shaker"],
        seed,
        pool=pool,
        batch_size=batch(sizes["shaker"]),
        progress=_stage(progress, "literal"),
        roughness=ex.PSD_READINGS["paper-literal"],
    )
    slopes = ex.slope_study(min(sizes["shaker"], 200), seed, progress=_stage(progress, "slopes"))
    rs = ex.roughness_study(
        sizes["sweep"],
        seed,
        imp.charge_density_C_m2["macro"],
        pool=pool,
        batch_size=batch(sizes["sweep"]),
        progress=_stage(progress, "sweep"),
    )
    ps = ex.plate_study(
        sizes["plates"],
        seed,
        pool=pool,
        batch_size=min(50, batch(sizes["plates"])),
        progress=_stage(progress, "plates"),
    )
    maps_progress = _stage(progress, "maps")
    n_check = min(sizes["plates"], 20)
    if maps_progress is not None:
        maps_progress(0.0, f"plates: scale check and disk-size sensitivity ({n_check} surfaces)")
    scale = ex.plate_scale_check(n_check, seed)
    disks = ex.plate_disk_sensitivity(n_check, seed)
    maps = ex.surface_maps(seed)
    if maps_progress is not None:
        maps_progress(0.5, "figures")
    figs = {
        "impact_area": fg.impact_area(imp, out / "fig1_impact_area.png"),
        "saturation_charge": fg.saturation_charge(imp, out / "fig2_saturation_charge.png"),
        "plate_charging": fg.plate_charging(ps, out / "fig3_plate_charging.png"),
        "roughness_charge": fg.roughness_charge(rs, out / "fig4_roughness_charge.png"),
        "reconstruction": fg.reconstruction(maps, out / "fig5a_reconstruction.png"),
        "force_maps": fg.force_maps(maps, out / "fig5b_force_maps.png"),
        "area_ratio_vs_slope": fg.area_ratio_vs_slope(slopes, out / "fig6_area_ratio_vs_slope.png"),
    }
    s_lit = slopes.readings["paper-literal"]
    claims = [
        cl.area_ratio_claim(imp),
        cl.smooth_error_claim(imp),
        *cl.roughness_trend_claims(rs),
        cl.models_agree_claim(imp),
        cl.plate_claim(ps, scale, disks),
        cl.reconstruction_claim(imp, PE_NASCENT.ra_m, PE_NASCENT.rq_m),
        # the PSD-dependent claims again under the paper-literal reading (docs/model.md §1); the
        # others use the macro model or the Rq sweep and are the same under both readings
        cl.under_reading(cl.area_ratio_claim(literal), "paper-literal", s_lit),
        cl.under_reading(cl.smooth_error_claim(literal), "paper-literal", s_lit),
        cl.under_reading(cl.models_agree_claim(literal), "paper-literal", s_lit),
        cl.slope_claim(slopes),
    ]
    elapsed = time.perf_counter() - t0
    meta: dict[str, Any] = {
        "surfaces": f"shaker {sizes['shaker']}, roughness sweep {sizes['sweep']}, plates "
        f"{sizes['plates']} per Rq",
        **({"indicative": notice} if (notice := quick_run_notice(surfaces)) else {}),
        "seed": seed,
        "workers": n_workers,
        "particle": "PE (E = 500 MPa, ν = 0.40, ρ = 970 kg/m³) on stainless steel, r = 400 µm",
        "roughness": "pe-nascent (Ra 1.8 µm, Rq 2.1 µm, hemispheres, Gaussian sizes); "
        f"micro h'_rms = {PE_NASCENT.micro_rms_slope():.3g} (Rq-calibrated PSD reading); "
        f"claims marked @paper-literal use pe-paper-literal, h'_rms = {s_lit:.3g}",
        "calibration": "σ_q per model from q∞ = -10 pC at 0.91 m/s (illustrative; ratios only)",
        "elapsed_s": round(elapsed, 1),
    }
    data = {
        "impact": {
            "velocity_m_s": _json_list(imp.velocity_m_s),
            "smooth_area_m2": _json_list(imp.smooth_area_m2),
            **{f"{m}_area_mean_m2": _json_list(imp.area_mean_m2[m]) for m in ex.ROUGH_MODELS},
            **{
                f"{m}_saturation_normalised": _json_list(imp.normalised_saturation(m)[0])
                for m in ex.ROUGH_MODELS
            },
        },
        "roughness_sweep": {
            "rq_m": _json_list(rs.rq_m),
            "velocity_m_s": _json_list(rs.velocity_m_s),
            "charge_vs_velocity_C": _json_list(rs.charge_vs_velocity_C),
            "contacts_vs_velocity": _json_list(rs.contacts_vs_velocity),
            "radius_m": _json_list(rs.radius_m),
            "charge_vs_radius_C": _json_list(rs.charge_vs_radius_C),
            "contacts_vs_radius": _json_list(rs.contacts_vs_radius),
            "multi_asperity_contacts": ex.MULTI_ASPERITY_CONTACTS,
        },
        "plates": {
            "materials": list(ps.materials),
            "rq_m": _json_list(ps.rq_m),
            "normalised_mean": _json_list(ps.normalised_mean),
            "normalised_std": _json_list(ps.normalised_std),
        },
        "slope_sweep": {
            "rms_slope": _json_list(slopes.rms_slope),
            "velocity_m_s": _json_list(slopes.velocity_m_s),
            **{f"{m}_ratio": _json_list(v) for m, v in slopes.ratio.items()},
            "macro_ratio": _json_list(slopes.macro_ratio),
            "readings": slopes.readings,
        },
        "impact_paper_literal": {
            f"{m}_area_mean_m2": _json_list(literal.area_mean_m2[m]) for m in ex.ROUGH_MODELS
        },
        "figures": {k: v.name for k, v in figs.items()},
    }
    md, js = cl.write_claims(claims, out, meta, data)
    if progress is not None:
        progress(1.0, f"done in {elapsed:.1f} s: {md}")
    return Reproduction(figs, md, js, claims, elapsed)
