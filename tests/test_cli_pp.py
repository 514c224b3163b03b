"""``roughcharge impact --collision particle-particle`` and ``roughcharge table query``."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from roughcharge.core.interpolation import charge_collisions, charge_pair_collisions
from roughcharge.service.cli import main
from roughcharge.service.pipeline.builder import build_table
from roughcharge.service.pipeline.tablefile import table_from_npz_bytes, table_to_npz_bytes

from tests.test_service_pp import PP_SPEC, PW_SPEC


def _impact(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    assert main(["impact", *args]) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


def test_impact_pp_prints_the_wall_keys_and_matches_hertz(
    capsys: pytest.CaptureFixture[str],
) -> None:
    common = ["--radius-m", "4e-4", "--velocity-m-s", "0.91", "--surfaces", "20"]
    wall = _impact(capsys, *common, "--model", "persson")
    pp = _impact(
        capsys,
        *common,
        "--model",
        "persson",
        "--collision",
        "particle-particle",
        "--radius-b-m",
        "6e-4",
        "--particle-b",
        "PE",
        "--roughness-b",
        "pe-nascent",
    )
    assert set(wall) - {"wall"} <= set(pp)
    assert pp["reduced_radius_m"] == pytest.approx(2.4e-4)
    smooth = _impact(
        capsys,
        *common,
        "--model",
        "smooth",
        "--collision",
        "particle-particle",
        "--radius-b-m",
        "4e-4",
        "--particle-b",
        "PE",
    )
    m = 4 / 3 * np.pi * 4e-4**3 * 970 / 2
    e = 1 / (2 * (1 - 0.4**2) / 500e6)
    delta = (15 * m * 0.91**2 / (16 * e * np.sqrt(2e-4))) ** 0.4
    assert smooth["max_compression_m"] == pytest.approx(delta, rel=1e-12)
    assert main(["impact", *common, "--radius-b-m", "4e-4"]) == 2
    assert "--radius-b-m" in capsys.readouterr().err
    assert main(["impact", *common, "--collision", "particle-particle", "--particle-b", "PE"]) == 2
    assert "--radius-b-m" in capsys.readouterr().err


def _write_csv(path: Path, cols: dict[str, np.ndarray]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        for i in range(next(iter(cols.values())).size):
            w.writerow([repr(float(c[i])) for c in cols.values()])


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    rows = list(csv.reader(path.read_text().splitlines()))
    return {h: np.array([float(r[j]) for r in rows[1:]]) for j, h in enumerate(rows[0])}


@pytest.mark.parametrize("spec", [PW_SPEC, PP_SPEC], ids=["particle-wall", "particle-particle"])
def test_table_query_csv_equals_the_library(
    spec: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    table = build_table(dict(spec), workers=1)
    path = tmp_path / "t.npz"
    path.write_bytes(table_to_npz_bytes(table))
    arrays = table_from_npz_bytes(path.read_bytes()).arrays
    rng = np.random.default_rng(8)
    n = 25
    cols = {
        "normal_velocity_m_s": rng.uniform(0.1, 2.0, n),
        "radius_m": rng.uniform(2e-4, 8e-4, n),
        "charge_C": rng.uniform(-1e-12, 1e-12, n),
    }
    pair = spec is PP_SPEC
    if pair:
        cols["radius_b_m"] = rng.uniform(3e-4, 6e-4, n)
        cols["charge_b_C"] = rng.uniform(-1e-12, 1e-12, n)
    _write_csv(tmp_path / "in.csv", cols)
    out_path = tmp_path / "out.csv"
    args = ["table", "query", str(path), "--input", str(tmp_path / "in.csv")]
    assert main([*args, "-o", str(out_path), "--mode", "sample", "--seed", "2"]) == 0
    got = _read_csv(out_path)
    if pair:
        want = charge_pair_collisions(arrays, mode="sample", seed=2, **cols)
    else:
        want = charge_collisions(arrays, mode="sample", seed=2, **cols)
    for key, value in want.items():
        np.testing.assert_array_equal(got[key], value, err_msg=key)
    for key, value in cols.items():
        np.testing.assert_array_equal(got[key], value)
    # stdout, and a missing column exits 2 naming it
    assert main(args) == 0
    assert capsys.readouterr().out.splitlines()[0].startswith("normal_velocity_m_s,radius_m")
    bad = {k: v for k, v in cols.items() if k != "radius_m"}
    _write_csv(tmp_path / "bad.csv", bad)
    assert main(["table", "query", str(path), "--input", str(tmp_path / "bad.csv")]) == 2
    assert "radius_m" in capsys.readouterr().err
