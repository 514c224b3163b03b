"""BEM cross-check of the macro contact model (issue 7): small case, Hertz check, errors."""

from __future__ import annotations

import importlib.util
import math
import os
import sys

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


def test_bem_reproduces_hertz_for_a_smooth_sphere() -> None:
    """The rasterisation-free path: a paraboloid on the grid gives the Hertz area πa²."""
    _need_tamaas()
    from roughcharge.service.validation.bem import bem_contact_area

    r, e_star, force = 400e-6, 5.9e8, 0.05
    a = (3 * force * r / (4 * e_star)) ** (1 / 3)
    side, n = 4 * a, 128
    x = (np.arange(n) + 0.5) * (side / n) - side / 2
    xx, yy = np.meshgrid(x, x, indexing="ij")
    sol = bem_contact_area(-(xx**2 + yy**2) / (2 * r), side, e_star, force)
    assert sol.area_m2 / (math.pi * a * a) == pytest.approx(1.0, abs=0.06)
    # doubling the force grows the area by 2^(2/3) (Hertz), independently of the grid offset
    sol2 = bem_contact_area(-(xx**2 + yy**2) / (2 * r), side, e_star, 2 * force)
    assert sol2.area_m2 / sol.area_m2 == pytest.approx(2 ** (2 / 3), rel=0.06)


def test_rasterised_cap_touches_first_at_the_lowest_asperity() -> None:
    from roughcharge.core.contact import wrap_on_core
    from roughcharge.core.reconstruction import reconstruct
    from roughcharge.core.roughness import PE_NASCENT
    from roughcharge.service.validation.bem import rasterise_cap

    surf = reconstruct(PE_NASCENT, cap_radius_m=120e-6, surfaces=1, seed=3)
    geom = wrap_on_core(surf, 400e-6)
    side, n = 160e-6, 512
    h = rasterise_cap(surf, 0, 400e-6, n, side)
    assert h.shape == (n, n) and float(h.max()) == 0.0 and np.all(np.isfinite(h))
    # the highest grid point lies at (about) the lowest asperity of the contact geometry
    i, j = np.unravel_index(int(np.argmax(h)), h.shape)
    x = (np.arange(n) + 0.5) * (side / n) - side / 2
    rho_grid = math.hypot(x[i], x[j])
    assert rho_grid == pytest.approx(float(geom.rho_m[0, 0]), abs=2 * side / n + 1e-7)
    # relief between the first touch and the core pole: -l_0 (asperity protrusion)
    centre = h[n // 2, n // 2] if abs(x[n // 2]) < side / n else h[n // 2 - 1, n // 2 - 1]
    assert -float(centre) <= -float(geom.lowest_m[0, 0]) + 1e-9


def test_small_bem_case_against_macro_model() -> None:
    """The CI case: one surface, two velocities, 128² and 256²."""
    _need_tamaas()
    from roughcharge.service.validation.bem import report_lines, validate_bem

    cases = validate_bem(surfaces=1, velocities_m_s=(0.25, 0.91), grids=(128, 256), seed=0)
    assert len(cases) == 2
    for c in cases:
        for g in (128, 256):
            assert math.isfinite(c.bem_area_m2[g]) and c.bem_area_m2[g] > 0
        assert math.isfinite(c.macro_area_m2) and c.macro_area_m2 > 0
        ratio = c.macro_area_m2 / c.bem_area_m2[256]
        # neglecting interaction and the grid may cost tens of %, not a factor 2
        assert 0.5 < ratio < 2.0
        # resolution study: the two grids agree to within 25 %
        assert c.bem_area_m2[128] / c.bem_area_m2[256] == pytest.approx(1.0, abs=0.25)
        assert c.macro_time_s < c.bem_time_s[256]
    # a faster impact has the larger force and area in both models
    slow, fast = sorted(cases, key=lambda c: c.velocity_m_s)
    assert fast.force_N > slow.force_N
    assert fast.bem_area_m2[256] > slow.bem_area_m2[256]
    lines = report_lines(cases)
    assert len(lines) == 3 and lines[-1].startswith("grid convergence")


def test_cli_small_case_prints_ratio_and_timings(capsys: pytest.CaptureFixture[str]) -> None:
    _need_tamaas()
    assert (
        main(["validate-bem", "--surfaces", "1", "--velocities", "0.91", "--grid", "64", "128"])
        == 0
    )
    out = capsys.readouterr().out
    assert "A_macro/A_BEM(128²)" in out and "time per solve" in out
    assert "grid convergence" in out


@pytest.mark.parametrize(
    "argv, name",
    [
        (["--grid", "8"], "--grid"),
        (["--velocities", "-1"], "--velocities"),
        (["--surfaces", "0"], "--surfaces"),
        (["--domain-factor", "0.5"], "--domain-factor"),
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
