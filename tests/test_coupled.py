"""Coupled contact variant: exact sphere law, bulk coupling, energy identity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from roughcharge.core import hertz
from roughcharge.core.contact import micro_model
from roughcharge.core.coupled import (
    CapGeometry,
    asperity_law,
    coupled_at_load,
    coupled_impact,
    coupled_system,
    solve_coupled,
    sphere_contact_radius_ratio,
)
from roughcharge.core.ensemble import EnsembleSpec, build_ensemble
from roughcharge.core.materials import get_material
from roughcharge.core.reconstruction import reconstruct
from roughcharge.core.roughness import PE_NASCENT

E = 5.9e8
MACRO = micro_model("macro", None)


def test_sphere_law_is_hertz_at_small_depth_and_softer_at_large() -> None:
    r = 1e-5
    d = np.array([1e-10, 1e-8, 1.5e-6, 5e-6])
    f, k, a, w = asperity_law(d, np.full(4, r), np.ones(4), E)
    fh = hertz.force_N(d, r, E)
    assert f[0] / fh[0] == pytest.approx(1.0, rel=1e-6)
    assert f[1] / fh[1] == pytest.approx(1.0, rel=1e-3)
    assert w[1] / hertz.energy_J(d[1], r, E) == pytest.approx(1.0, rel=1e-3)
    # at δ/r = 0.15 Sneddon's area is 4.9 % below Hertz's (the stated Hertz-range limit)
    assert (a[2] ** 2 / (r * d[2])) == pytest.approx(0.9505, abs=0.0005)
    assert np.all(f[2:] < fh[2:]) and np.all(a[2:] ** 2 < r * d[2:])
    # dF/dδ = 2 E* a and dW/dδ = F (central differences)
    h = 1e-11
    fp, _, _, wp = asperity_law(d[2:] + h, np.full(2, r), np.ones(2), E)
    fm, _, _, wm = asperity_law(d[2:] - h, np.full(2, r), np.ones(2), E)
    np.testing.assert_allclose((fp - fm) / (2 * h), k[2:], rtol=1e-5)
    np.testing.assert_allclose((wp - wm) / (2 * h), f[2:], rtol=1e-5)


def test_sphere_contact_radius_inverts_sneddon() -> None:
    x = np.array([0.0, 1e-6, 0.01, 0.5, 0.9, 0.999])
    np.testing.assert_allclose(sphere_contact_radius_ratio(x * np.arctanh(x)), x, atol=1e-12)


def test_spheroid_law_scales_with_the_aspect_ratio() -> None:
    d = np.array([2e-6])
    f1, _, a1, w1 = asperity_law(d / 2, np.array([1e-5]), np.array([1.0]), E)
    f2, _, a2, w2 = asperity_law(d, np.array([1e-5]), np.array([2.0]), E)
    assert f2[0] == pytest.approx(2 * f1[0]) and a2[0] == pytest.approx(a1[0])
    assert w2[0] == pytest.approx(4 * w1[0])


def _two_asperities(dist_m: float) -> CapGeometry:
    return CapGeometry(
        np.array([0.0, dist_m]),
        np.array([0.0, 0.0]),
        np.full(2, 1e-5),
        np.full(2, 1e-5),
        math.inf,
        "hemisphere",
    )


def test_two_asperities_couple_by_boussinesq() -> None:
    cap = _two_asperities(30e-6)
    sys_ = coupled_system(cap, E, 1.0)
    p = -1e-5 + 2e-6  # 2 µm past first touch (both touch at -r)
    st = solve_coupled(sys_, p)
    f = st.force_N
    assert f[0] == pytest.approx(f[1], rel=1e-10)
    # δ = free approach - F_other/(π E* d), self-consistently
    assert st.delta_m[0] == pytest.approx(2e-6 - f[1] / (math.pi * E * 30e-6), rel=1e-9)
    single = asperity_law(np.array([2e-6]), np.array([1e-5]), np.ones(1), E)[0][0]
    assert f[0] < single
    # far apart: no coupling
    far = solve_coupled(coupled_system(_two_asperities(1.0), E, 1.0), p)
    assert far.force_N[0] == pytest.approx(single, rel=1e-5)


def test_energy_identity_and_stiffness_of_a_reconstructed_cap() -> None:
    surf = reconstruct(PE_NASCENT, cap_radius_m=120e-6, surfaces=1, seed=4)
    cap = CapGeometry.from_surface_set(surf, 0, 400e-6)
    sys_ = coupled_system(cap, E, 3e-6)
    p, h = 2e-6, 1e-10
    st = solve_coupled(sys_, p)
    up, dn = solve_coupled(sys_, p + h), solve_coupled(sys_, p - h)
    assert np.sum(st.delta_m > 0) > 5
    assert (up.energy_J - dn.energy_J) / (2 * h) == pytest.approx(np.sum(st.force_N), rel=1e-6)
    stiff = (np.sum(up.force_N) - np.sum(dn.force_N)) / (2 * h)
    assert stiff == pytest.approx(st.stiffness_N_m, rel=1e-6)


def test_impact_and_load_agree_and_are_softer_than_the_macro_model() -> None:
    surf = reconstruct(PE_NASCENT, cap_radius_m=150e-6, surfaces=1, seed=1)
    cap = CapGeometry.from_surface_set(surf, 0, 400e-6)
    m = float(hertz.mass_kg(400e-6, 970.0))
    imp = coupled_impact(cap, m, 0.91, E, MACRO)
    assert 0 <= imp["beyond_hertz_fraction"] <= 1
    static = coupled_at_load(cap, imp["force_N"], E, MACRO)
    assert static["approach_m"] == pytest.approx(imp["max_compression_m"], rel=1e-6)
    assert static["macro_area_m2"] == pytest.approx(imp["macro_area_m2"], rel=1e-6)
    # contact time between the Hertz time of the core and 3× it
    core = 400e-6 - float(surf.mean_height_m[0])
    t_h = float(hertz.contact_time_s(m, 0.91, core, E))
    assert t_h < imp["contact_time_s"] < 3 * t_h


def test_coupled_ensemble_table_and_paper_models_unchanged() -> None:
    args = (get_material("PE"), get_material("stainless-steel"), PE_NASCENT)
    grid = ((0.2, 2.0), (4e-4,))
    paper = build_ensemble(EnsembleSpec(*args, "macro", *grid, surfaces=2, seed=3))
    coupled = build_ensemble(EnsembleSpec(*args, "macro-coupled", *grid, surfaces=2, seed=3))
    for out in (paper, coupled):
        f = out["beyond_hertz_load_fraction_mean"]
        assert f.shape == (1, 2) and np.all((f >= 0) & (f <= 1))
        assert "flattened_asperities_mean" not in out
    # softer: more compression, less force at the same impact energy
    assert np.all(coupled["max_compression_m_mean"] > paper["max_compression_m_mean"])
    assert np.all(coupled["max_force_N_mean"] < paper["max_force_N_mean"])


def test_newton_converges_with_the_core_deep_in_contact() -> None:
    """Asperities inside the core's contact circle: the core's field slope is in the Jacobian."""
    phi = np.linspace(0, 2 * math.pi, 6, endpoint=False)
    cap = CapGeometry(
        40e-6 * np.cos(phi),
        40e-6 * np.sin(phi),
        np.full(6, 5e-6),
        np.full(6, 5e-6),
        395e-6,
        "hemisphere",
    )
    sys_ = coupled_system(cap, E, 20e-6)
    for p in (2e-6, 6e-6, 12e-6):
        st = solve_coupled(sys_, p)
        assert st.iterations < 30
        assert solve_coupled(sys_, p, start=st.delta_m).iterations == 0
    # at 12 µm the core's contact radius (≈ 65 µm) covers the ring of asperities at 40 µm
    assert math.sqrt(395e-6 * st.delta_m[0]) > 45e-6
    assert np.all(st.delta_m[1:] > 0)


def test_pair_tables_accept_the_coupled_variants() -> None:
    """The coupled variants run for particle-particle pairs (energy solve only)."""
    from roughcharge.core.exceptions import ParameterError
    from roughcharge.core.pair_ensemble import PairCharging, PairEnsembleSpec, single_pair_impact

    pe = get_material("PE")
    spec = PairEnsembleSpec(
        pe, pe, PE_NASCENT, None, "macro-coupled", (1.0,), (4e-4,), (4e-4,), surfaces=1,
        charging=PairCharging(charge_density_C_m2=-1e-5),
    )  # fmt: skip
    assert single_pair_impact(spec)["per_surface"]["real_area_m2"][0] > 0  # type: ignore[index]
    with pytest.raises(ParameterError, match="integrator"):
        single_pair_impact(spec, integrator="leapfrog")
