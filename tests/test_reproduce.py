"""Reduced ``roughcharge reproduce``: outputs exist, claims table, monotone trends."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from roughcharge.service.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = (
    "fig1_impact_area.png",
    "fig2_saturation_charge.png",
    "fig3_plate_charging.png",
    "fig4_roughness_charge.png",
    "fig5a_reconstruction.png",
    "fig5b_force_maps.png",
    "fig6_area_ratio_vs_slope.png",
)
CLAIM_IDS = (
    "area_ratio",
    "smooth_error",
    "falls_with_rq",
    "grows_with_u",
    "grows_with_r",
    "models_agree",
    "plates",
    "reconstruction",
    "area_ratio@paper-literal",
    "smooth_error@paper-literal",
    "models_agree@paper-literal",
    "area_ratio_vs_slope",
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("repro") / "out"
    assert main(["reproduce", "-o", str(out), "--surfaces", "8", "--workers", "2"]) == 0
    return out


@pytest.fixture(scope="module")
def claims(run_dir: Path) -> dict[str, Any]:
    return dict(json.loads((run_dir / "claims.json").read_text(encoding="utf-8")))


def test_figures_are_png(run_dir: Path) -> None:
    for name in FIGURES:
        data = (run_dir / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 10_000, name  # a drawn figure, not an empty canvas


def test_claim_table_lists_every_claim(run_dir: Path, claims: dict[str, Any]) -> None:
    entries = {c["id"]: c for c in claims["claims"]}
    assert set(CLAIM_IDS) <= set(entries)
    md = (run_dir / "claims.md").read_text(encoding="utf-8")
    rows = [line for line in md.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(rows) == len(entries) + 1  # header + one row per claim
    for c in entries.values():
        assert c["measured"] and c["paper"] and c["holds"] in (True, False, None)
        assert f"**{c['id']}**" in md
    assert claims["meta"]["surfaces"].startswith("shaker 8")
    # the paper's 3-1000 is reported with the measured range, never silently matched
    ratio = entries["area_ratio"]["values"]["macro"]
    assert 1.0 < ratio["min"] < ratio["max"]


def test_charge_grows_with_velocity_and_radius(claims: dict[str, Any]) -> None:
    sweep = claims["data"]["roughness_sweep"]
    qv = np.abs(np.array(sweep["charge_vs_velocity_C"]))
    qr = np.abs(np.array(sweep["charge_vs_radius_C"]))
    assert qv.shape == (len(sweep["rq_m"]), len(sweep["velocity_m_s"]))
    assert np.all(np.diff(qv, axis=1) > 0)
    assert np.all(np.diff(qr, axis=1) > 0)


def test_charge_falls_with_roughness_in_the_multi_asperity_regime(claims: dict[str, Any]) -> None:
    sweep = claims["data"]["roughness_sweep"]
    n_min = sweep["multi_asperity_contacts"]
    checked = 0
    for q_key, n_key in (
        ("charge_vs_velocity_C", "contacts_vs_velocity"),
        ("charge_vs_radius_C", "contacts_vs_radius"),
    ):
        q = np.abs(np.array(sweep[q_key]))
        n = np.array(sweep[n_key])
        multi = np.all(n >= n_min, axis=0)
        assert np.all(np.diff(q[:, multi], axis=0) < 0)
        checked += int(multi.sum())
    assert checked >= 2  # the regime is reached on both sweeps' upper ends
    entries = {c["id"]: c for c in claims["claims"]}
    assert entries["falls_with_rq"]["holds"] is True


def test_smooth_saturation_is_the_calibrated_line(claims: dict[str, Any]) -> None:
    imp = claims["data"]["impact"]
    u = np.array(imp["velocity_m_s"])
    i = int(np.argmin(np.abs(u - 0.91)))
    for m in ("macro", "pastewka", "persson"):
        n = np.array(imp[f"{m}_saturation_normalised"])
        assert n[i] == pytest.approx(1.0)
        # rough particles charge more at higher impact velocity (Fig. "Mc")
        assert n[-1] > n[i] > n[0]


@pytest.mark.parametrize(
    "argv, name",
    [
        (["--surfaces", "0"], "--surfaces"),
        (["--seed", "-1"], "--seed"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_cli_rejects_bad_options(
    argv: list[str], name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["reproduce", "-o", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0]


def test_output_must_be_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "-o", str(f), "--surfaces", "1"]) == 2
    assert "--output" in capsys.readouterr().err


def test_both_psd_readings_are_reported(claims: dict[str, Any]) -> None:
    """docs/model.md §1: the paper-literal reading raises smooth/rough ~10x at 0.05 m/s."""
    entries = {c["id"]: c for c in claims["claims"]}
    slope = entries["area_ratio_vs_slope"]["values"]
    assert slope["rq-calibrated"]["rms_slope"] == pytest.approx(0.0297, abs=5e-4)
    assert slope["paper-literal"]["rms_slope"] == pytest.approx(2.95, abs=0.01)
    low = slope["rq-calibrated"]["persson_ratio"]["0.05"]
    high = slope["paper-literal"]["persson_ratio"]["0.05"]
    assert high > 5 * low
    sweep = claims["data"]["slope_sweep"]
    ratio = np.array(sweep["persson_ratio"])  # (slopes, velocities): grows with h'_rms
    assert np.all(np.diff(ratio, axis=0) >= -1e-9 * ratio[1:])
    lit = entries["area_ratio@paper-literal"]["values"]["persson"]["max"]
    assert lit == pytest.approx(high, rel=0.05)
    # the macro model does not depend on the reading
    assert (
        entries["area_ratio@paper-literal"]["values"]["macro"]
        == entries["area_ratio"]["values"]["macro"]
    )


# --- the figures are readable: distinct curves, distinct colorbar ticks, defined symbols --------


@pytest.fixture(scope="module")
def studies() -> dict[str, Any]:
    from roughcharge.service.validation.reproduce import experiments as ex

    return {
        "impact": ex.impact_study(8, 0),
        "maps": ex.surface_maps(0),
        "slopes": ex.slope_study(8, 0),
    }


def _colorbars(fig: Any) -> list[Any]:
    return [ax._colorbar for ax in fig.axes if getattr(ax, "_colorbar", None) is not None]


def _tick_texts(cbar: Any) -> list[str]:
    axis = cbar.ax.yaxis if cbar.orientation == "vertical" else cbar.ax.xaxis
    lo, hi = sorted(cbar.mappable.get_clim())
    texts = [t.get_text() for t, v in zip(axis.get_ticklabels(), axis.get_ticklocs(), strict=True)]
    locs = list(axis.get_ticklocs())
    return [t for t, v in zip(texts, locs, strict=True) if lo <= v <= hi and t]


def test_force_map_colorbars_have_distinct_tick_labels(studies: dict[str, Any]) -> None:
    from roughcharge.service.validation.reproduce import figures as fg

    fig = fg.force_maps_figure(studies["maps"])
    fig.canvas.draw()
    bars = _colorbars(fig)
    assert len(bars) == 2 * len(studies["maps"].separations_m)
    for cbar in bars:
        texts = _tick_texts(cbar)
        assert len(texts) >= 2 and len(set(texts)) == len(texts), texts
    # every symbol is defined: the separation d in each panel title and in the caption
    titles = [ax.get_title() for ax in fig.axes]
    assert sum("separation d =" in t for t in titles) == len(studies["maps"].separations_m)
    assert "d: separation of the wall plane" in fig._suptitle.get_text()
    fg._plt().close(fig)


def test_area_ratios_near_one_are_shown_as_their_shortfall() -> None:
    from roughcharge.service.validation.reproduce import figures as fg

    plt = fg._plt()
    fig, ax = plt.subplots()
    ratio = 1.0 - np.array([1e-9, 4e-9, 8.7e-9, 2e-9])  # all "1.0000" at four decimals
    fg._area_ratio_panel(fig, ax, np.arange(4.0), np.arange(4.0), ratio)
    fig.canvas.draw()
    (cbar,) = _colorbars(fig)
    assert cbar.ax.get_ylabel().startswith("1 − A_r,i / A_c,i")
    texts = _tick_texts(cbar)
    assert len(set(texts)) == len(texts) >= 2 and "1.0000" not in texts, texts
    plt.close(fig)


def _legend_styles(ax: Any) -> dict[str, tuple[Any, ...]]:
    from matplotlib.colors import to_hex

    leg = ax.get_legend()
    out = {}
    for handle, text in zip(leg.legend_handles, leg.get_texts(), strict=True):
        if hasattr(handle, "get_linestyle") and hasattr(handle, "get_marker"):
            out[text.get_text()] = (
                to_hex(handle.get_color()),
                handle.get_linestyle(),
                handle.get_marker(),
            )
    return out


def test_model_curves_have_distinct_styles_or_one_label(studies: dict[str, Any]) -> None:
    from roughcharge.service.validation.reproduce import figures as fg

    fig = fg.impact_area_figure(studies["impact"])
    for ax in fig.axes:
        styles = _legend_styles(ax)
        assert len(set(styles.values())) == len(styles), styles  # no two entries look alike
        models = [k for k in styles if not k.startswith("smooth")]
        drawn = {name for k in models for name in k.split(" (")[0].split(" = ")}
        assert drawn == {"macro", "pastewka", "persson"}  # each model in exactly one entry
        for k in models[1:]:
            assert "% from macro" in k or "identical" in k, k  # how far from the first
    fg._plt().close(fig)


def test_coinciding_curves_are_one_labelled_curve() -> None:
    from roughcharge.service.validation.reproduce import figures as fg

    base = np.array([1.0, 2.0, 4.0])
    groups = fg.model_labels({"macro": base, "pastewka": base * (1 + 1e-3), "persson": base * 1.2})
    assert [m for m, _ in groups] == ["macro", "persson"]
    assert groups[0][1] == "macro = pastewka (identical within 0.1 %)"
    assert groups[1][1] == "persson (at most 20 % from macro)"
    assert fg.group_label(["a", "b"], 0.0) == "a = b (identical)"


def test_slope_figure_labels_do_not_collide(studies: dict[str, Any]) -> None:
    from roughcharge.service.validation.reproduce import figures as fg

    fig = fg.area_ratio_vs_slope_figure(studies["slopes"])
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (ax,) = fig.axes
    boxes = [t.get_window_extent(renderer) for t in ax.texts]
    boxes += [ax.title.get_window_extent(renderer), ax.get_legend().get_window_extent(renderer)]
    assert len(ax.texts) == len(studies["slopes"].readings)
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.overlaps(b), (a, b)
    # the reading labels sit outside the plotting area: no curve runs under them
    frame = ax.get_window_extent(renderer)
    for t in ax.texts:
        assert t.get_window_extent(renderer).y0 >= frame.y1 - 1
    assert "h'_rms" in ax.get_xlabel() and "rms slope" in ax.get_xlabel()
    fg._plt().close(fig)


def test_quick_run_says_its_numbers_are_indicative(run_dir: Path) -> None:
    from roughcharge.service.validation.reproduce.run import quick_run_notice

    assert quick_run_notice(None) is None and quick_run_notice(2000) is None
    assert "shaker 2000" in (quick_run_notice(600) or "")
    assert "sweep" not in (quick_run_notice(600) or "")
    md = (run_dir / "claims.md").read_text(encoding="utf-8")
    assert "indicative only" in md  # the fixture's run used --surfaces 8
