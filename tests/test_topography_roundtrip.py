"""``roughcharge analyze`` output feeds the rest as is: its ``roughness`` block is accepted by
``build-table``, ``POST /v1/tables`` and ``POST /v1/roughness`` unchanged; CSV gaps (``nan`` or
an empty height cell) are undefined points, as masked pixels of instrument files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pytest import approx
from roughcharge.core.exceptions import ParameterError
from roughcharge.service.api.app import create_app
from roughcharge.service.api.settings import get_settings
from roughcharge.service.cli import main
from roughcharge.service.pipeline.topography_io import analyze_bytes, parse_profile_csv, preset_name

from tests.helpers import wait_ready
from tests.test_topography import self_affine_profile


def _profile(n: int = 4096, seed: int = 3) -> tuple[np.ndarray, float]:
    """A rough line profile (m): self-affine, H = 0.6, Rq = 1 µm, dx = 0.5 µm."""
    return self_affine_profile(n, 0.5e-6, 0.6, seed=seed), 0.5e-6


def _analyze(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert main(["analyze", *argv]) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


def _spec(roughness: dict[str, Any]) -> dict[str, Any]:
    return {
        "particle": {"material": "PE"},
        "wall": {"material": "stainless-steel"},
        "roughness": roughness,
        "model": "persson",
        "velocity_m_s": {"min": 0.1, "max": 2.0, "n": 3},
        "radius_m": {"min": 3e-4, "max": 6e-4, "n": 2},
        "surfaces": 8,
        "seed": 1,
        "charging": {"charge_density_C_m2": -2e-5},
    }


def test_roughness_block_is_accepted_as_is(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    z, dx = _profile()
    path = tmp_path / "PE scan #3.csv"
    path.write_text("x_m,z_m\n" + "\n".join(f"{i * dx:.17g},{v:.17g}" for i, v in enumerate(z)))
    result = _analyze(capsys, str(path), "--detrend", "linear")
    block = result["roughness"]
    assert block["name"] == "PE-scan-3" == preset_name(str(path))
    # every excursion of the scan but the sub-nanometre noise crossings (2 here)
    heights = np.array(block["asperities"]["heights_m"])
    assert 2 <= heights.size < result["asperities"]["count"] and heights.min() >= 1e-9
    assert len(block["asperities"]["widths_m"]) == heights.size
    assert block["ra_m"] == result["ra_m"] and block["rq_m"] == result["rq_m"]
    # build-table takes the block inline
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(_spec(block)))
    assert main(["build-table", str(spec_path), "-o", str(tmp_path / "t.npz"), "--quiet"]) == 0
    capsys.readouterr()
    assert (tmp_path / "t.npz").stat().st_size > 0
    app = create_app(get_settings(store=tmp_path / "store", workers=0))
    with TestClient(app) as tc:
        r = tc.post("/v1/tables", json=_spec(block))
        assert r.status_code in (200, 202), r.text
        assert wait_ready(tc, r.json()["id"])["status"] == "ready"
        r = tc.post("/v1/roughness", json=block)
        assert r.status_code == 201, r.text
        stored = tc.get(f"/v1/roughness/{block['name']}").json()
        assert stored["rq_m"] == block["rq_m"]
        assert stored["asperities"]["widths_m"] == block["asperities"]["widths_m"]
        r = tc.post("/v1/tables", json=_spec({"preset": block["name"]}))
        assert r.status_code in (200, 202), r.text
        assert wait_ready(tc, r.json()["id"])["status"] == "ready"


def test_csv_gaps_are_undefined_points(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    z, dx = _profile(2048, seed=9)
    gaps = np.zeros(z.size, dtype=bool)
    gaps[[0, 17, 18, 19, 500, 1333, 2047]] = True
    rows = []
    for i, v in enumerate(z):
        if not gaps[i]:
            rows.append(f"{i * dx:.17g},{v:.17g}")
        else:
            rows.append(f"{i * dx:.17g}," if i % 2 else f"{i * dx:.17g},NaN")
    text = "x_m,z_m\n" + "\n".join(rows) + "\n"
    loaded = parse_profile_csv(text)
    assert loaded.undefined_pixels == gaps.sum()
    assert np.array_equal(np.isnan(loaded.heights_m), gaps)
    result = analyze_bytes(text.encode(), "gappy.csv", None)
    x = np.arange(z.size)[~gaps]
    zm = z[~gaps]
    residual = zm - np.polyval(np.polyfit(x, zm, 1), x)  # the line fitted to measured points
    assert result["form"]["kind"] == "line"
    assert result["n_measured"] == int((~gaps).sum())
    assert result["rq_m"] == approx(float(np.sqrt(np.mean(residual**2))), rel=1e-9)
    assert result["ra_m"] == approx(float(np.mean(np.abs(residual))), rel=1e-9)
    assert result["undefined"]["count"] == gaps.sum()
    # a one-column profile: "nan" lines; the first data row may be a gap (not a header)
    one = "z_m\n\n" + "\n".join("nan" if g else f"{v:.17g}" for v, g in zip(z, gaps, strict=True))
    assert parse_profile_csv(one, dx).undefined_pixels == gaps.sum()
    path = tmp_path / "one.csv"
    path.write_text(one)
    out = _analyze(capsys, str(path), "--spacing-m", f"{dx:.17g}", "--detrend", "linear")
    assert out["rq_m"] == approx(result["rq_m"], rel=1e-9)
    # infinite heights and missing x stay errors; too many gaps are refused as for maps
    with pytest.raises(ParameterError, match="z_m"):
        parse_profile_csv("x_m,z_m\n0,1e-6\n1e-6,inf\n2e-6,0\n")
    with pytest.raises(ParameterError, match="line 3"):
        parse_profile_csv("x_m,z_m\n0,1e-6\n,1e-6\n2e-6,0\n")
    sparse = "\n".join("nan" if i % 3 else f"{v:.17g}" for i, v in enumerate(z))
    with pytest.raises(ParameterError, match="undefined"):
        analyze_bytes(sparse.encode(), "sparse.csv", dx)
