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
