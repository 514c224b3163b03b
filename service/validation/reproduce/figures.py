"""The paper's figures, one function each (matplotlib, Agg backend, PNG output).

Figure names follow the paper's labels: "Impact_Area", "Mc", "RouggnessParity" (here the plate
trend, the experimental parity data being unavailable), "r", "Reconstruct", "ForceMaps".
Every function takes the arrays of :mod:`roughcharge.service.validation.reproduce.experiments` and
a path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from roughcharge.core.exceptions import MissingExtraError

from .experiments import (
    ROUGH_MODELS,
    ImpactStudy,
    PlateStudy,
    RoughnessStudy,
    SlopeStudy,
    SurfaceMaps,
)

COLORS = {"smooth": "k", "macro": "tab:blue", "pastewka": "tab:orange", "persson": "tab:green"}
DPI = 110


def _plt() -> Any:
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - matplotlib is in the 'plots' extra
        raise MissingExtraError("reproduce figures", "plots", "matplotlib") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    _plt().close(fig)
    return path


def impact_area(imp: ImpactStudy, path: Path) -> Path:
    """Fig. "Impact_Area": (a) A_r vs u (mean ± std), (b) A_r / A_Hertz (smooth)."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    u = imp.velocity_m_s
    ax1.loglog(u, imp.smooth_area_m2 * 1e12, color=COLORS["smooth"], ls="--", label="smooth")
    for m in ROUGH_MODELS:
        mean, std = imp.area_mean_m2[m] * 1e12, imp.area_std_m2[m] * 1e12
        ax1.loglog(u, mean, color=COLORS[m], label=m)
        ax1.fill_between(
            u, np.maximum(mean - std, mean * 1e-3), mean + std, color=COLORS[m], alpha=0.2
        )
        ax2.loglog(u, imp.area_mean_m2[m] / imp.smooth_area_m2, color=COLORS[m], label=m)
        ax2.fill_between(
            u,
            np.maximum(mean - std, mean * 1e-3) / (imp.smooth_area_m2 * 1e12),
            (mean + std) / (imp.smooth_area_m2 * 1e12),
            color=COLORS[m],
            alpha=0.2,
        )
    ax1.set(
        xlabel="impact velocity u (m/s)",
        ylabel="real contact area A_r (µm²)",
        title=f"(a) PE on steel, r = 400 µm, {imp.surfaces} surfaces",
    )
    ax2.axhline(1.0, color="k", ls="--", lw=0.8)
    ax2.set(
        xlabel="impact velocity u (m/s)",
        ylabel="A_r / A_Hertz (smooth)",
        title="(b) ratio to the smooth Hertz area",
    )
    ax1.legend()
    ax2.legend()
    return _save(fig, path)


def saturation_charge(imp: ImpactStudy, path: Path) -> Path:
    """Fig. "Mc": q_∞(u) / q_∞(0.91 m/s), mean ± std, and the smooth model's line."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    u = imp.velocity_m_s
    for m in ROUGH_MODELS:
        n, s = imp.normalised_saturation(m)
        ax.plot(u, n, color=COLORS[m], label=m)
        ax.fill_between(u, n - s, n + s, color=COLORS[m], alpha=0.15)
    ax.axhline(1.0, color="k", ls="--", label="smooth (calibrated at 0.91 m/s)")
    ax.axvline(0.91, color="0.6", lw=0.8)
    ax.axvspan(0.25, 0.91, color="0.9", zorder=0, label="shaker range")
    ax.set_xscale("log")
    ax.set(
        xlabel="impact velocity u (m/s)",
        ylabel="q∞ / q∞(0.91 m/s)",
        title=f"Saturation charge, {imp.surfaces} surfaces (mean ± std)",
    )
    ax.legend(fontsize=8)
    return _save(fig, path)


def plate_charging(ps: PlateStudy, path: Path) -> Path:
    """§3.2: saturation charge density vs Rq against glass, normalised at Rq = 0.18 µm."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    rq = ps.rq_m * 1e6
    for i, m in enumerate(ps.materials):
        ax.errorbar(
            rq * (1 + 0.02 * i),
            ps.normalised_mean[i],
            yerr=ps.normalised_std[i],
            marker="o",
            capsize=3,
            label=f"{m} / glass",
        )
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xticks(rq, [f"{v:.3g}" for v in rq])
    ax.minorticks_off()
    ax.set(
        xlabel="Rq (µm)",
        ylabel="σ∞(Rq) / σ∞(0.18 µm)",
        title=(
            f"Plates, macro model, {ps.pressure_Pa / 1e3:.3g} kPa on a "
            f"{ps.disk_radius_m * 1e6:.0f} µm disk, {ps.surfaces} surfaces"
        ),
    )
    ax.legend(fontsize=8)
    return _save(fig, path)


def roughness_charge(rs: RoughnessStudy, path: Path) -> Path:
    """Fig. "r": |Δq| of uncharged particles vs u (r = 400 µm) and vs r (u = 0.91 m/s)."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    cmap = plt.get_cmap("viridis")
    for k, rq in enumerate(rs.rq_m):
        c = cmap(k / max(1, rs.rq_m.size - 1))
        lab = f"Rq = {rq * 1e6:.3g} µm"
        for ax, x, q, s in (
            (ax1, rs.velocity_m_s, rs.charge_vs_velocity_C[k], rs.charge_vs_velocity_std_C[k]),
            (ax2, rs.radius_m * 1e6, rs.charge_vs_radius_C[k], rs.charge_vs_radius_std_C[k]),
        ):
            mean = np.abs(q) * 1e12
            ax.loglog(x, mean, color=c, marker=".", label=lab)
            ax.fill_between(
                x, np.maximum(mean - s * 1e12, mean * 1e-3), mean + s * 1e12, color=c, alpha=0.15
            )
    ax1.loglog(rs.velocity_m_s, np.abs(rs.smooth_vs_velocity_C) * 1e12, "k--", label="smooth")
    ax2.loglog(rs.radius_m * 1e6, np.abs(rs.smooth_vs_radius_C) * 1e12, "k--", label="smooth")
    ax1.set(xlabel="impact velocity u (m/s)", ylabel="|Δq| (pC)", title="(a) r = 400 µm")
    ax2.set(xlabel="particle radius r (µm)", ylabel="|Δq| (pC)", title="(b) u = 0.91 m/s")
    ax1.legend(fontsize=8)
    fig.suptitle(
        f"Impact charge of uncharged particles, macro model, {rs.surfaces} surfaces, "
        f"σ_q = {rs.charge_density_C_m2:.3g} C/m²",
        fontsize=9,
    )
    return _save(fig, path)


def _circles(
    ax: Any, x: Any, y: Any, r: Any, values: Any, cmap: str, vmin: float, vmax: float, **kw: Any
) -> Any:
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    coll = PatchCollection(
        [Circle((a, b), c) for a, b, c in zip(x, y, r, strict=True)], cmap=cmap, **kw
    )
    coll.set_array(np.asarray(values, dtype=float))
    coll.set_clim(vmin, vmax)
    ax.add_collection(coll)
    return coll


def reconstruction(maps: SurfaceMaps, path: Path) -> Path:
    """Fig. "Reconstruct": asperities after 1/10, 1/5 and all are seeded, coloured by apex."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6), layout="constrained")
    n = maps.order.size
    um = 1e6
    coll = None
    for ax, frac, title in zip(
        axes, (0.1, 0.2, 1.0), ("(a) 1/10 seeded", "(b) 1/5 seeded", "(c) all seeded"), strict=True
    ):
        sel = maps.order < max(1, round(frac * n))
        coll = _circles(
            ax,
            maps.x_m[sel] * um,
            maps.y_m[sel] * um,
            maps.radius_m[sel] * um,
            maps.apex_norm[sel],
            "viridis",
            0.0,
            1.0,
            edgecolor="none",
        )
        lim = maps.cap_radius_m * um
        ax.add_patch(plt.Circle((0, 0), lim, fill=False, color="0.5", lw=0.8))
        ax.set(
            xlim=(-lim, lim),
            ylim=(-lim, lim),
            aspect="equal",
            xlabel="x (µm)",
            ylabel="y (µm)",
            title=f"{title}: {int(sel.sum())} asperities",
        )
    fig.colorbar(coll, ax=axes, label="normalised apex height toward the wall", shrink=0.8)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def force_maps(maps: SurfaceMaps, path: Path) -> Path:
    """Fig. "ForceMaps": contact patches, force per asperity, micro area ratio, two separations."""
    plt = _plt()
    fig, axes = plt.subplots(
        len(maps.separations_m),
        3,
        figsize=(15, 4.6 * len(maps.separations_m)),
        squeeze=False,
        layout="constrained",
    )
    um = 1e6
    for row, (d, c) in enumerate(zip(maps.separations_m, maps.contact, strict=True)):
        on = c["in_contact"]
        reach = float(
            np.max(np.hypot(maps.x_m[on], maps.y_m[on]) + c["patch_radius_m"][on])
            if on.any()
            else maps.cap_radius_m / 4
        )
        lim = 1.15 * max(reach, c["core_patch_radius_m"]) * um
        x, y = maps.x_m * um, maps.y_m * um
        ax = axes[row, 0]
        ax.scatter(x, y, s=2, color="0.7")
        _circles(
            ax,
            x[on],
            y[on],
            c["patch_radius_m"][on] * um,
            np.zeros(int(on.sum())),
            "Greens",
            -1.0,
            0.0,
            facecolor="none",
            edgecolor="green",
        )
        if c["core_patch_radius_m"] > 0:
            ax.add_patch(
                plt.Circle((0, 0), c["core_patch_radius_m"] * um, fill=False, color="blue", lw=1.2)
            )
        ax.set_title(
            f"d = {d * um:+.2g} µm: {int(on.sum())} patches"
            + (", core in contact" if c["core_patch_radius_m"] > 0 else "")
        )
        ax = axes[row, 1]
        f = c["force_N"][on] * 1e3
        sc = ax.scatter(x[on], y[on], c=f, s=14, cmap="inferno")
        fig.colorbar(sc, ax=ax, label="asperity force (mN)")
        if c["core_force_N"] > 0:
            ax.add_patch(
                plt.Circle((0, 0), c["core_patch_radius_m"] * um, fill=False, color="red", lw=1.2)
            )
        ax.set_title(
            f"total force {c['force_total_N'] * 1e3:.3g} mN"
            + (f" (core {c['core_force_N'] * 1e3:.3g} mN)" if c["core_force_N"] > 0 else "")
        )
        ax = axes[row, 2]
        sc = ax.scatter(x[on], y[on], c=c["area_ratio"][on], s=14, cmap="viridis")
        fig.colorbar(sc, ax=ax, label="A_r,i / A_c,i (Persson)", format="%.4f")
        ax.set_title(f"real area {c['real_area_m2'] * 1e12:.3g} µm²")
        for ax in axes[row]:
            ax.set(
                xlim=(-lim, lim), ylim=(-lim, lim), aspect="equal", xlabel="x (µm)", ylabel="y (µm)"
            )
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def area_ratio_vs_slope(ss: SlopeStudy, path: Path) -> Path:
    """Smooth/rough area ratio against the micro slope h'_rms, both PSD readings marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    styles = ("-", "--", ":")
    for j, u in enumerate(ss.velocity_m_s):
        ls = styles[j % len(styles)]
        for m in ("pastewka", "persson"):
            ax.loglog(
                ss.rms_slope, ss.ratio[m][:, j], color=COLORS[m], ls=ls, label=f"{m}, {u:.3g} m/s"
            )
        ax.axhline(ss.macro_ratio[j], color=COLORS["macro"], ls=ls, lw=0.8)
    for name, s in ss.readings.items():
        ax.axvline(s, color="0.5", lw=0.8)
        ax.text(s, ax.get_ylim()[1], f" {name}", rotation=90, va="top", fontsize=7)
    ax.axhspan(3, 1000, color="0.9", zorder=0, label="paper: 3–1000")
    ax.set_xlabel("micro-roughness h'_rms (2D)")
    ax.set_ylabel("A_smooth / A_rough")
    ax.set_title(f"PE on steel, r = 400 µm, {ss.surfaces} surfaces (macro: thin lines)")
    ax.legend(fontsize=6, ncol=2)
    return _save(fig, path)
