"""BEM cross-check of the contact models: closed forms, small cases, errors."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from roughcharge.core.exceptions import MissingExtraError
from roughcharge.service.cli import main

HAVE_TAMAAS = importlib.util.find_spec("tamaas") is not None


def _need_tamaas() -> None:
    if not HAVE_TAMAAS:
        if os.environ.get("CI"):
            pytest.fail("tamaas (the 'validation' extra) must be installed in CI")
        pytest.skip("tamaas not installed (pip install 'roughcharge[validation]')")


def _need_cm() -> None:
    if importlib.util.find_spec("ContactMechanics") is None:
        if os.environ.get("CI"):
            pytest.fail("ContactMechanics (the 'validation' extra) must be installed in CI")
        pytest.skip("ContactMechanics not installed (pip install 'roughcharge[validation]')")


R_HERTZ, E_HERTZ, F_HERTZ = 400e-6, 5.9e8, 0.05
A_HERTZ = (3 * F_HERTZ * R_HERTZ / (4 * E_HERTZ)) ** (1 / 3)


def _hertz_paraboloid(n: int = 128) -> tuple[np.ndarray, float]:
    """A sphere's paraboloid on an n² grid of side 4a (a: Hertz radius at F_HERTZ)."""
    side = 4 * A_HERTZ
    x = (np.arange(n) + 0.5) * (side / n) - side / 2
    xx, yy = np.meshgrid(x, x, indexing="ij")
    return -(xx**2 + yy**2) / (2 * R_HERTZ), side


def test_bem_reproduces_hertz_for_a_smooth_sphere() -> None:
    """The rasterisation-free path: a paraboloid on the grid gives the Hertz area πa²."""
    _need_tamaas()
    _need_cm()
    from roughcharge.service.validation.bem import bem_contact_area

    e_star, force, a = E_HERTZ, F_HERTZ, A_HERTZ
    h, side = _hertz_paraboloid()
    sol = bem_contact_area(h, side, e_star, force)
    assert sol.area_m2 / (math.pi * a * a) == pytest.approx(1.0, abs=0.06)
    # doubling the force grows the area by 2^(2/3) (Hertz), independently of the grid offset
    sol2 = bem_contact_area(h, side, e_star, 2 * force)
    assert sol2.area_m2 / sol.area_m2 == pytest.approx(2 ** (2 / 3), rel=0.06)


@pytest.mark.parametrize("solver", ["tamaas", "contactmechanics"])
def test_both_solvers_give_the_hertz_area_and_approach(solver: str) -> None:
    _need_tamaas()
    _need_cm()
    from roughcharge.service.validation.bem import bem_contact_area

    h, side = _hertz_paraboloid()
    sol = bem_contact_area(h, side, E_HERTZ, F_HERTZ, solver=solver)
    assert sol.area_m2 / (math.pi * A_HERTZ**2) == pytest.approx(1.0, abs=0.03)
    assert sol.approach_m / (A_HERTZ**2 / R_HERTZ) == pytest.approx(1.0, abs=0.01)


def test_exact_hemisphere_follows_sneddon_not_hertz() -> None:
    """One hemisphere on a flat base, pressed to δ/r ≈ 0.5: the BEM sees the exact sphere."""
    _need_tamaas()
    _need_cm()
    from roughcharge.core.coupled import CapGeometry, asperity_law
    from roughcharge.service.validation.bem import bem_contact_area, rasterise

    r, e_star = 10e-6, 5.9e8
    cap = CapGeometry(
        np.zeros(1), np.zeros(1), np.full(1, r), np.full(1, r), math.inf, "hemisphere"
    )
    f, _, a, _ = asperity_law(np.array([0.5 * r]), np.array([r]), np.ones(1), e_star)
    side, n = 2.4 * r, 128
    sol = bem_contact_area(rasterise(cap, n, side), side, e_star, float(f[0]), solver="tamaas")
    assert sol.approach_m / (0.5 * r) == pytest.approx(1.0, abs=0.03)
    assert sol.area_m2 / (math.pi * a[0] ** 2) == pytest.approx(1.0, abs=0.06)
    # Hertz at the same force overestimates the area by > 15 %
    a_hertz = (3 * float(f[0]) * r / (4 * e_star)) ** (1 / 3)
    assert math.pi * a_hertz**2 / sol.area_m2 > 1.15
    # the paraboloid drawing of the same asperity gives Hertz instead
    par = bem_contact_area(rasterise(cap, n, side, "paraboloid"), side, e_star, float(f[0]))
    assert par.area_m2 / (math.pi * a_hertz**2) == pytest.approx(1.0, abs=0.06)


def test_rasterised_cap_touches_first_at_the_lowest_asperity() -> None:
    from roughcharge.core.contact import wrap_on_core
    from roughcharge.core.reconstruction import reconstruct
    from roughcharge.core.roughness import PE_NASCENT
    from roughcharge.service.validation.bem import rasterise_cap

    surf = reconstruct(PE_NASCENT, cap_radius_m=120e-6, surfaces=1, seed=3)
    geom = wrap_on_core(surf, 400e-6)
    side, n = 160e-6, 512
    for drawing in ("exact", "paraboloid"):
        h = rasterise_cap(surf, 0, 400e-6, n, side, drawing)
        assert h.shape == (n, n) and np.all(np.isfinite(h))
        # 0 is the analytic first touch: the grid stays below it, within a pixel's sag
        assert -1e-7 < float(h.max()) <= 1e-15
        i, j = np.unravel_index(int(np.argmax(h)), h.shape)
        x = (np.arange(n) + 0.5) * (side / n) - side / 2
        rho_grid = math.hypot(x[i], x[j])
        assert rho_grid == pytest.approx(float(geom.rho_m[0, 0]), abs=2 * side / n + 1e-7)
    exact = rasterise_cap(surf, 0, 400e-6, n, side, "exact")
    par = rasterise_cap(surf, 0, 400e-6, n, side, "paraboloid")
    # spheres lie above (farther from the wall than) their osculating paraboloids
    assert np.all(exact <= par + 1e-12) and float(np.min(par - exact)) >= -1e-12
    assert float(np.max(par - exact)) > 1e-7


def test_curve_integration_is_exact_for_a_power_law() -> None:
    from roughcharge.service.validation.bem import impact_from_curve

    k, c = 3.0e6, 2.0e-4  # F = k d^1.5, A = c d
    d = np.array([1e-7, 3e-7, 1e-6, 2e-6])
    for energy in (1e-9, 2e-8, 1e-7):  # inside, and past the last point
        pt = impact_from_curve(d, k * d**1.5, c * d, energy)
        d_max = (2.5 * energy / k) ** 0.4
        assert pt.approach_m == pytest.approx(d_max, rel=1e-10)
        assert pt.force_N == pytest.approx(k * d_max**1.5, rel=1e-10)
        assert pt.area_m2 == pytest.approx(c * d_max, rel=1e-10)


def test_surface_files_json_and_csv(tmp_path: Path) -> None:
    from roughcharge.core.exceptions import ParameterError
    from roughcharge.service.validation.bem import load_surface_file

    rows = [
        {"x_m": 0.0, "y_m": 0.0, "base_radius_m": 5e-6, "height_m": 5e-6},
        {"x_m": 12e-6, "y_m": -3e-6, "base_radius_m": 4e-6, "height_m": 4e-6},
    ]
    js = tmp_path / "s.json"
    js.write_text(json.dumps({"core_radius_m": 3.95e-4, "shape": "hemisphere", "asperities": rows}))
    cv = tmp_path / "s.csv"
    cv.write_text(
        "# core_radius_m = 3.95e-4\n# shape = hemisphere\nx_m,y_m,base_radius_m,height_m\n"
        + "\n".join(",".join(str(r[k]) for k in rows[0]) for r in rows)
    )
    a, b = load_surface_file(js), load_surface_file(cv)
    for cap in (a, b):
        assert cap.core_radius_m == 3.95e-4 and cap.shape == "hemisphere"
        np.testing.assert_array_equal(cap.base_radius_m, [5e-6, 4e-6])
        np.testing.assert_array_equal(cap.x_m, [0.0, 12e-6])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"core_radius_m": 1e-3, "asperities": [{"x_m": 0.0}]}))
    with pytest.raises(ParameterError, match=r"asperities\[0\]\.y_m"):
        load_surface_file(bad)
    bad.write_text(json.dumps({"asperities": rows}))
    with pytest.raises(ParameterError, match="core_radius_m"):
        load_surface_file(bad)


def test_small_bem_case_against_both_models() -> None:
    """The CI accuracy table: one surface, two velocities, 64² and 128² (exact drawing)."""
    _need_tamaas()
    _need_cm()
    from roughcharge.service.validation.bem import case_errors, report_lines, validate_bem

    cases = validate_bem(surfaces=1, velocities_m_s=(0.25, 2.5), grids=(64, 128), seed=0)
    assert len(cases) == 2
    for c in cases:
        for g in (64, 128):
            assert math.isfinite(c.bem_area_m2[g]) and c.bem_area_m2[g] > 0
            assert c.bem_approach_m[g] > 0
        err = case_errors(c)
        # the coupled model's approach and impact force are within 3 % of the BEM's (they do
        # not depend on resolving the patch edges); the macro model's are not at 2.5 m/s
        assert abs(err["coupled_approach_F"]) < 0.03
        assert abs(err["coupled_force_u"]) < 0.03
        assert abs(err["coupled_compression_u"]) < 0.03
        assert abs(err["coupled_approach_F"]) <= abs(err["macro_approach_F"])
        assert c.coupled_time_s < c.bem_time_s[128]
    fast = max(cases, key=lambda c: c.velocity_m_s)
    err = case_errors(fast)
    assert err["macro_approach_F"] < -0.2 and err["macro_force_u"] > 0.2
    lines = report_lines(cases)
    assert len(lines) == 9 and lines[-1].startswith("grid convergence")


def test_cli_small_case_prints_errors_and_timings(capsys: pytest.CaptureFixture[str]) -> None:
    _need_tamaas()
    _need_cm()
    argv = ["validate-bem", "--surfaces", "1", "--velocities", "0.91", "--grid", "32", "64"]
    assert main([*argv, "--no-curve", "--json", "--markdown"]) == 0
    out = capsys.readouterr().out
    assert "coupled  error" in out and "time per impact solve" in out
    assert "grid convergence" in out and "area_u" not in out
    rows = [line for line in out.splitlines() if line.startswith("| 400 | 0.91 | 1 |")]
    assert len(rows) == 2 and "tamaas, exact, 64²" in rows[0] and rows[1].count("–") == 3
    doc = json.loads(out.strip().splitlines()[-1])
    assert doc["radius_m"] == 4e-4 and "coupled_area_F" in doc["errors"]


def test_cli_contactmechanics_on_a_surface_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _need_cm()
    rows = [
        {"x_m": 0.0, "y_m": 0.0, "base_radius_m": 5e-6, "height_m": 5e-6},
        {"x_m": 11e-6, "y_m": 0.0, "base_radius_m": 5e-6, "height_m": 5e-6},
    ]
    f = tmp_path / "two.json"
    f.write_text(json.dumps({"core_radius_m": 3.95e-4, "asperities": rows}))
    argv = ["validate-bem", "--surface-file", str(f), "--solver", "contactmechanics"]
    assert main([*argv, "--velocities", "0.05", "--grid", "32", "64", "--no-curve"]) == 0
    out = capsys.readouterr().out
    assert "ContactMechanics" in out and str(f) in out


@pytest.mark.parametrize(
    "argv, name",
    [
        (["--grid", "8"], "--grid"),
        (["--velocities", "-1"], "--velocities"),
        (["--surfaces", "0"], "--surfaces"),
        (["--domain-factor", "0.5"], "--domain-factor"),
        (["--radius-m", "-1"], "--radius-m"),
        (["--surface-file", "/nonexistent.json"], "--surface-file"),
    ],
)
def test_cli_rejects_bad_options(
    argv: list[str], name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    _need_tamaas()
    assert main(["validate-bem", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0]


def test_missing_tamaas_names_the_extra(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from roughcharge.service.validation import bem

    monkeypatch.setitem(sys.modules, "tamaas", None)  # import now raises ImportError
    with pytest.raises(MissingExtraError, match=r"roughcharge\[validation\]"):
        bem.validate_bem(surfaces=1, velocities_m_s=(0.91,), grids=(32,))
    assert main(["validate-bem", "--surfaces", "1"]) == 2
    assert "validation" in capsys.readouterr().err


def test_validate_bem_pair_mode(capsys: pytest.CaptureFixture[str]) -> None:
    """``--pair``: the PP models vs a BEM of the summed gap (coarse grids, one member): the
    coupled model's approach at equal force within 3 %, its area within 20 %, three grids give
    an order; the wall mode takes ``--wall``."""
    _need_tamaas()
    from roughcharge.core.roughness import PE_NASCENT
    from roughcharge.service.validation.bem_pair import validate_bem_pair

    cases = validate_bem_pair(
        roughness=PE_NASCENT, roughness_b=PE_NASCENT, velocities_m_s=(0.91,), surfaces=1,
        grids=(64, 96, 128),
    )  # fmt: skip
    (case,) = cases
    r = case.ratios()
    assert abs(r["persson-coupled|F|approach"] - 1) < 0.03
    assert abs(r["persson-coupled|F|area"] - 1) < 0.2
    assert set(case.bem_area_m2) == {64, 96, 128}
    code = main(
        ["validate-bem", "--pair", "--surfaces", "1", "--grid", "64", "--velocities", "0.91",
         "--roughness-b", "none", "--particle-b", "glass"]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and "persson-coupled" in out and "glass (none" in out
