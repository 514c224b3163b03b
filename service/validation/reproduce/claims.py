"""The paper's claims (docs/model.md §8) next to what a reproduction run measured.

Each :class:`Claim` states the paper's value, the measured value, the tolerance used to decide
whether it holds (``holds`` is None where the source lacks the data to decide), and a note
explaining conventions or the cause of a mismatch. Nothing here tunes a parameter: the numbers
come from :mod:`roughcharge.service.validation.reproduce.experiments` as computed.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .experiments import (
    MULTI_ASPERITY_CONTACTS,
    ROUGH_MODELS,
    ImpactStudy,
    PlateStudy,
    RoughnessStudy,
    SlopeStudy,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and its check.

    Attributes
    ----------
    id : str
    claim : str
        What the paper says.
    paper : str
        The paper's number or statement.
    measured : str
        What this run measured.
    holds : bool or None
        None when the source lacks what is needed to decide.
    criterion : str
        How ``holds`` was decided.
    note : str
        Conventions, assumptions, and why a claim does not hold.
    values : dict
        The measured numbers behind ``measured`` (JSON-serialisable).
    """

    id: str
    claim: str
    paper: str
    measured: str
    holds: bool | None
    criterion: str
    note: str
    values: dict[str, Any]


def _interp_log(x: FloatArray, y: FloatArray, x0: float) -> float:
    return float(np.interp(math.log(x0), np.log(x), y))


def strictly_increasing(y: FloatArray, axis: int = -1) -> NDArray[np.bool_]:
    """True along ``axis`` where every step increases."""
    return np.asarray(np.all(np.diff(y, axis=axis) > 0, axis=axis))


def area_ratio_claim(imp: ImpactStudy) -> Claim:
    """Ignoring roughness overestimates the contact area by 3 to 1000 (Fig. "Impact_Area")."""
    rng = {
        m: (
            float(np.min(imp.smooth_area_m2 / imp.area_mean_m2[m])),
            float(np.max(imp.smooth_area_m2 / imp.area_mean_m2[m])),
        )
        for m in ROUGH_MODELS
    }
    lo = min(v[0] for v in rng.values())
    hi = max(v[1] for v in rng.values())
    holds = lo <= 3.0 * 2 and lo >= 3.0 / 2 and hi >= 1000.0 / 2 and hi <= 1000.0 * 2
    meas = "; ".join(f"{m} {a:.3g}–{b:.3g}" for m, (a, b) in rng.items())
    micro = {
        m: float(np.min(imp.area_mean_m2[m] / imp.area_mean_m2["macro"]))
        for m in ("pastewka", "persson")
    }
    return Claim(
        "area_ratio",
        "Ignoring roughness overestimates the real contact area (smooth/rough "
        "area ratio over 0.05–5 m/s, r = 400 µm, PE on steel)",
        "3–1000",
        meas,
        holds,
        "both ends within a factor 2 of the paper's (1.5–6 and 500–2000)",
        "The largest ratio is at the lowest velocity, where only a few asperities touch. The "
        "micro-roughness slope h'_rms ≈ 0.03 (C0 calibrated from Rq = 2.1 µm over "
        "2π/500 µm … π/691 nm with H = 1.13, micro band from 2π/10 µm) is small against the "
        "asperities' mean pressure / E*, so the Pastewka/Persson factors stay near 1: over "
        "0.05–5 m/s the smallest pastewka/macro area ratio is "
        f"{micro['pastewka']:.4g} and persson/macro {micro['persson']:.4g}. A smooth/rough "
        "ratio of 1000 would need A_r/A_c ~ 0.01-0.1 from the micro-roughness, i.e. a far "
        "larger micro slope than the paper's PSD gives under our convention (the paper's "
        "k = 28.9 has no stated convention and is unused). Not tuned.",
        {**{m: {"min": a, "max": b} for m, (a, b) in rng.items()}, "micro_over_macro_min": micro},
    )


def smooth_error_claim(imp: ImpactStudy) -> Claim:
    """Calibrated at 0.91 m/s, the smooth model errs ~10 % at 0.5 m/s and ~50 % at 0.25 m/s."""
    vals: dict[str, Any] = {}
    parts = []
    ok = True
    for m in ROUGH_MODELS:
        n, _ = imp.normalised_saturation(m)
        e05 = abs(1.0 - _interp_log(imp.velocity_m_s, n, 0.5))
        e025 = abs(1.0 - _interp_log(imp.velocity_m_s, n, 0.25))
        r05 = abs(1.0 / _interp_log(imp.velocity_m_s, n, 0.5) - 1.0)
        r025 = abs(1.0 / _interp_log(imp.velocity_m_s, n, 0.25) - 1.0)
        vals[m] = {
            "error_0.5": e05,
            "error_0.25": e025,
            "error_rel_model_0.5": r05,
            "error_rel_model_0.25": r025,
        }
        parts.append(f"{m} {100 * e05:.0f} % at 0.5 and {100 * e025:.0f} % at 0.25 m/s")
        ok &= abs(e05 - 0.10) <= 0.05 and abs(e025 - 0.50) <= 0.25
    return Claim(
        "smooth_error",
        "Calibrated at 0.91 m/s, the smooth model (horizontal line in Fig. "
        '"Mc") errs at lower velocities',
        "~10 % at 0.5 m/s, ~50 % at 0.25 m/s",
        "; ".join(parts),
        ok,
        "error = |1 − q∞(u)/q∞(0.91)| (the difference between the line and the prediction in "
        "the figure's normalised units); holds within ±50 % of each paper value",
        "Relative to the rough prediction instead (|q∞(0.91)/q∞(u) − 1|) the macro errors are "
        f"{100 * vals['macro']['error_rel_model_0.5']:.0f} % at 0.5 and "
        f"{100 * vals['macro']['error_rel_model_0.25']:.0f} % at 0.25 m/s. Our q∞ ∝ A_r/A_app "
        "with A_app the disk enclosing every contact patch "
        "(core/charging.py); the paper does not define A_app, and the velocity dependence of "
        "q∞ follows from that choice.",
        vals,
    )


def _regime_split(
    q: FloatArray, contacts: FloatArray
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Per grid cell: |Δq| strictly falls with Rq; every Rq is multi-asperity there."""
    falls = np.all(np.diff(np.abs(q), axis=0) < 0, axis=0)
    multi = np.all(contacts >= MULTI_ASPERITY_CONTACTS, axis=0)
    return np.asarray(falls), np.asarray(multi)


def roughness_trend_claims(rs: RoughnessStudy) -> list[Claim]:
    """|Δq| falls with roughness and grows with impact velocity and particle radius."""
    fv, mv = _regime_split(rs.charge_vs_velocity_C, rs.contacts_vs_velocity)
    fr, mr = _regime_split(rs.charge_vs_radius_C, rs.contacts_vs_radius)
    falls_multi = bool(np.all(fv[mv]) and np.all(fr[mr])) if (mv.any() or mr.any()) else None
    rq_list = ", ".join(f"{x * 1e6:.3g}" for x in rs.rq_m)

    def cells(mask: NDArray[np.bool_], grid: FloatArray, unit: float, fmt: str) -> str:
        return ", ".join(fmt.format(g * unit) for g in grid[mask]) or "none"

    falls = Claim(
        "falls_with_rq",
        "|Δq| of an uncharged particle falls with surface roughness",
        'falls with Rq (Fig. "r")',
        f"Rq = {rq_list} µm: strictly falls at u = "
        f"{cells(fv, rs.velocity_m_s, 1.0, '{:.3g}')} m/s (r = 400 µm) and at r = "
        f"{cells(fr, rs.radius_m, 1e6, '{:.0f}')} µm (u = 0.91 m/s); multi-asperity cells "
        f"(≥ {MULTI_ASPERITY_CONTACTS:.0f} asperities in contact for every Rq): u = "
        f"{cells(mv, rs.velocity_m_s, 1.0, '{:.3g}')} m/s, r = "
        f"{cells(mr, rs.radius_m, 1e6, '{:.0f}')} µm",
        falls_multi,
        "holds if |Δq| strictly falls with Rq in every multi-asperity cell",
        "In the single-/few-asperity regime (low velocity, small particles) |Δq| can grow "
        "with Rq: the few touching asperities are larger, and a Hertz patch π r_i δ grows "
        "with r_i. The paper's statement holds where many asperities share the load.",
        {
            "falls_vs_velocity": fv.tolist(),
            "multi_vs_velocity": mv.tolist(),
            "falls_vs_radius": fr.tolist(),
            "multi_vs_radius": mr.tolist(),
        },
    )
    gu = strictly_increasing(np.abs(rs.charge_vs_velocity_C), axis=1)
    gr = strictly_increasing(np.abs(rs.charge_vs_radius_C), axis=1)
    grows_u = Claim(
        "grows_with_u",
        "|Δq| grows with impact velocity",
        'grows (Fig. "r"a)',
        f"strictly increasing over {rs.velocity_m_s[0]:.3g}–{rs.velocity_m_s[-1]:.3g} m/s for "
        f"{int(gu.sum())}/{gu.size} Rq values",
        bool(np.all(gu)),
        "strictly increasing for every Rq",
        "",
        {"per_rq": gu.tolist()},
    )
    grows_r = Claim(
        "grows_with_r",
        "|Δq| grows with particle radius",
        'grows (Fig. "r"b)',
        f"strictly increasing over {rs.radius_m[0] * 1e6:.0f}–{rs.radius_m[-1] * 1e6:.0f} µm "
        f"for {int(gr.sum())}/{gr.size} Rq values",
        bool(np.all(gr)),
        "strictly increasing for every Rq",
        "",
        {"per_rq": gr.tolist()},
    )
    return [falls, grows_u, grows_r]


def models_agree_claim(imp: ImpactStudy) -> Claim:
    """Macro, Pastewka and Persson all agree with the shaker experiments (0.25–0.91 m/s)."""
    band = (imp.velocity_m_s >= 0.25 - 1e-12) & (imp.velocity_m_s <= 0.91 + 1e-12)
    base, _ = imp.normalised_saturation("macro")
    spread = 0.0
    for m in ROUGH_MODELS:
        n, _ = imp.normalised_saturation(m)
        spread = max(spread, float(np.max(np.abs(n[band] / base[band] - 1.0))))
    lo, hi = imp.normalised_saturation("macro")[0][band][[0, -1]]
    return Claim(
        "models_agree",
        "Macro, Pastewka and Persson variants all agree with the shaker "
        "experiments (0.25–0.91 m/s)",
        'agree (Fig. "Mc")',
        f"the three variants agree with each other within {100 * spread:.2g} % over "
        f"0.25–0.91 m/s; normalised q∞ rises from {lo:.3g} to {hi:.3g}",
        None,
        "not decidable: the measured saturation charges are not in the source",
        "The paper's experimental points are only in its (missing) figure; we can only show "
        "that the variants agree with each other, which follows from h'_rms ≈ 0.03 (see "
        "area_ratio).",
        {"max_relative_spread": spread},
    )


def plate_claim(
    ps: PlateStudy,
    scale_check: tuple[float, float] | None,
    disks: list[tuple[float, float]] | None = None,
) -> Claim:
    """§3.2: the macro model on a flat reproduces the plate experiments of Wang et al. (2019)."""
    end = {m: float(ps.normalised_mean[i, -1]) for i, m in enumerate(ps.materials)}
    meas = ", ".join(f"{m} {v:.3g}" for m, v in end.items())
    note = (
        f"Assumed load: {ps.pressure_Pa:.3g} Pa nominal pressure over a seeded disk of radius "
        f"{ps.disk_radius_m * 1e6:.0f} µm, the same for every Rq (the paper's load, 'the weight "
        "of the test surface and the device', is not given). Hertz asperities on a flat have no "
        "length scale: at a fixed nominal pressure A_r/A depends on Rq only through how many "
        "asperities the fixed disk holds (finite-size effect: few large asperities carry the "
        "load for rough plates, and Σ F_i^(2/3) r_i^(2/3) then grows with Rq). The trend "
        "therefore depends on the unknown load and contact area, and Wang et al.'s values "
        "are not in the source."
    )
    vals: dict[str, Any] = {"normalised_at_2um": end}
    if scale_check is not None:
        note += (
            f" Scale check: Rq 0.18 µm on the 40 µm disk gives A_r/A = {scale_check[0]:.6g},"
            f" Rq 2 µm on a disk scaled by 2/0.18 gives {scale_check[1]:.6g}."
        )
        vals["scale_check"] = list(scale_check)
    if disks:
        note += (
            " Same pressure, PE, σ∞(2 µm)/σ∞(0.18 µm) vs disk radius: "
            + ", ".join(f"{d * 1e6:.0f} µm → {r:.3g}" for d, r in disks)
            + " (→ 1 for a large loaded area)."
        )
        vals["disk_sensitivity"] = [list(x) for x in disks]
    return Claim(
        "plates",
        "Plane charging (§3.2): the macro model on a flat reproduces the saturation "
        "charge densities of PE/PTFE/nylon/aluminium against glass vs Rq (normalised at "
        "Rq = 0.18 µm)",
        "agrees with Wang et al. (2019) (parity plot)",
        f"normalised density at Rq = {ps.rq_m[-1] * 1e6:.3g} µm: {meas}",
        None,
        "not decidable: the experimental densities are not in the source",
        note,
        vals,
    )


def reconstruction_claim(imp: ImpactStudy, target_ra_m: float, target_rq_m: float) -> Claim:
    """§2.2: reconstructions are accepted when Ra matches the target within 15 %."""
    dra = imp.achieved_ra_m / target_ra_m - 1.0
    drq = imp.achieved_rq_m / target_rq_m - 1.0
    return Claim(
        "reconstruction",
        "Reconstructed surfaces match the measured Ra (within 15 %) and Rq",
        f"Ra = {target_ra_m * 1e6:.3g} µm, Rq = {target_rq_m * 1e6:.3g} µm",
        f"ensemble mean Ra = {imp.achieved_ra_m * 1e6:.3g} µm ({100 * dra:+.1f} %), Rq = "
        f"{imp.achieved_rq_m * 1e6:.3g} µm ({100 * drq:+.1f} %)",
        bool(abs(dra) <= 0.15 and abs(drq) <= 0.15),
        "|ΔRa|, |ΔRq| ≤ 15 % (ensemble mean)",
        "Ra, Rq are exact layer moments over the seeded cap (core/reconstruction.py).",
        {"ra_m": imp.achieved_ra_m, "rq_m": imp.achieved_rq_m},
    )


def under_reading(claim: Claim, reading: str, rms_slope: float) -> Claim:
    """A claim measured under another PSD reading (docs/model.md §1): id ``<id>@<reading>``."""
    return replace(
        claim,
        id=f"{claim.id}@{reading}",
        claim=f"[{reading} PSD reading, h'_rms = {rms_slope:.3g}] {claim.claim}",
        note=(
            f"Same ensembles as '{claim.id}' with the {reading} micro-roughness (preset "
            f"pe-{'paper-literal' if reading == 'paper-literal' else 'nascent'}); the note of "
            f"'{claim.id}' on h'_rms ≈ 0.03 applies to the Rq-calibrated reading only. "
            "The macro model does not depend on the reading."
        ),
    )


def slope_claim(ss: SlopeStudy) -> Claim:
    """What the headline smooth/rough area ratio depends on: h'_rms (both PSD readings)."""
    vals: dict[str, Any] = {}
    parts = []
    for name, s in ss.readings.items():
        per_u = {
            f"{u:.3g}": float(np.exp(np.interp(math.log(s), np.log(ss.rms_slope), np.log(r))))
            for u, r in zip(ss.velocity_m_s, ss.ratio["persson"].T, strict=True)
        }
        vals[name] = {"rms_slope": s, "persson_ratio": per_u}
        parts.append(
            f"{name} (h'_rms = {s:.3g}): "
            + ", ".join(f"{v:.3g} at {u} m/s" for u, v in per_u.items())
        )
    lo, hi = ss.readings.values()
    hi_ratio = vals["paper-literal"]["persson_ratio"]
    holds = bool(
        min(hi_ratio.values()) >= 3.0 / 2 and 1000.0 / 2 <= max(hi_ratio.values()) <= 2000.0
    )
    return Claim(
        "area_ratio_vs_slope",
        "The smooth/rough area ratio (Persson, 0.05–5 m/s) under both readings of the "
        "paper's PSD (fig6_area_ratio_vs_slope.png)",
        "3–1000",
        "; ".join(parts),
        holds,
        "paper-literal reading: both ends within a factor 2 of 3 and 1000",
        f"Interpolated (log-log) in a sweep of h'_rms = "
        f"{', '.join(f'{s:g}' for s in ss.rms_slope)} ({ss.surfaces} surfaces, the macro "
        f"asperities of pe-nascent in every case). The micro factor grows with h'_rms; the "
        f"Rq-calibrated reading (h'_rms = {lo:.2g}) leaves it ≈ 1, the paper-literal one "
        f"(h'_rms = {hi:.2g}) brings the ratio at 0.05 m/s to "
        f"{hi_ratio[f'{ss.velocity_m_s[0]:.3g}']:.3g}, towards but not at the paper's 1000.",
        vals,
    )


def _cell(text: str) -> str:
    """Escape a Markdown table cell (``|`` would split it)."""
    return text.replace("|", "\\|")


def _status(h: bool | None) -> str:
    return "n/a (no data)" if h is None else ("holds" if h else "does not hold")


def write_claims(
    claims: list[Claim], out_dir: Path, meta: dict[str, Any], data: dict[str, Any]
) -> tuple[Path, Path]:
    """Write ``claims.md`` and ``claims.json`` into ``out_dir``; return both paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Paper claims vs this run",
        "",
        "Jantač et al., *Triboelectric Charging Model for Particles with Rough Surfaces* "
        "(claims as listed in docs/model.md §8, plus §2.2 and §3.2).",
        "",
    ]
    lines += [f"- {k}: {v}" for k, v in meta.items()]
    lines += ["", "| claim | paper | measured | status |", "|---|---|---|---|"]
    for c in claims:
        lines.append(
            f"| {_cell(c.claim)} | {_cell(c.paper)} | {_cell(c.measured)} | {_status(c.holds)} |"
        )
    lines += ["", "## Notes", ""]
    for c in claims:
        lines.append(f"- **{c.id}** ({_status(c.holds)}; criterion: {c.criterion}). {c.note}")
    md = out_dir / "claims.md"
    md.write_text("\n".join(lines) + "\n", encoding="utf-8")
    js = out_dir / "claims.json"
    js.write_text(
        json.dumps(
            {"meta": meta, "claims": [asdict(c) for c in claims], "data": data},
            indent=1,
            allow_nan=False,
        ),
        encoding="utf-8",
    )
    return md, js
