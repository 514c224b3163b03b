"""Physics closed forms and invariants of core/."""

from __future__ import annotations

import math

import numpy as np
import pytest
from roughcharge.core import hertz
from roughcharge.core.charging import (
    ChargingCalibration,
    breakdown_limit_C,
    calibrate_charge_density,
    charge_after_impacts,
    impact_charge_C,
    saturation_charge_C,
)
from roughcharge.core.contact import (
    PERSSON_EQUIVALENT_KAPPA,
    load_sums,
    micro_model,
    pastewka_area_ratio,
    persson_area_ratio,
    wrap_on_core,
)
from roughcharge.core.ensemble import EnsembleSpec, build_ensemble, reduce_batches, simulate_batch
from roughcharge.core.impact import impact_state, leapfrog_impact, solve_max_plane
from roughcharge.core.materials import Material, effective_modulus_Pa, get_material
from roughcharge.core.reconstruction import reconstruct
from roughcharge.core.roughness import PE_NASCENT, Roughness
from scipy.integrate import quad

PE = get_material("PE")
RIGID = get_material("rigid")


@pytest.fixture(scope="module")
def pe_surfaces():
    return reconstruct(PE_NASCENT, cap_radius_m=150e-6, surfaces=12, seed=3)


# --- docs/model.md §5 table --------------------------------------------------------------
@pytest.mark.parametrize(
    ("nu", "wall_same", "delta_um", "a_um", "tc_us"),
    [
        (0.4, False, 3.103, 35.2, 10.04),
        (0.0, False, 3.327, 36.5, 10.76),
        (0.0, True, 4.390, 41.9, 14.20),
    ],
)
def test_smooth_impact_reproduces_physics_table(nu, wall_same, delta_um, a_um, tc_us):
    p = Material("PE-test", 500e6, nu, 970.0)
    w = p if wall_same else RIGID
    e = effective_modulus_Pa(p, w)
    r, u = 400e-6, 0.91
    m = float(hertz.mass_kg(r, 970.0))
    assert m == pytest.approx(2.60e-7, rel=2e-3)
    d = float(hertz.max_compression_m(m, u, r, e))
    a = math.sqrt(r * d)
    t = float(hertz.contact_time_s(m, u, r, e))
    # the table is printed to 3-4 digits: compare within 0.1 % or half a printed digit
    assert d * 1e6 == pytest.approx(delta_um, rel=1e-3, abs=5e-4)
    assert a * 1e6 == pytest.approx(a_um, rel=1e-3, abs=0.05)
    assert t * 1e6 == pytest.approx(tc_us, rel=1e-3, abs=5e-3)
    # and the CLI-level ensemble path gives the same closed form
    spec = EnsembleSpec(p, w, None, "smooth", (u,), (r,))
    out = build_ensemble(spec)
    assert out["max_compression_m_mean"][0, 0] == pytest.approx(d, rel=1e-12)
    assert out["real_contact_area_m2_mean"][0, 0] == pytest.approx(math.pi * r * d, rel=1e-12)


def test_hertz_time_constant_is_the_integral():
    integral = quad(lambda x: 1 / math.sqrt(1 - x**2.5), 0, 1)[0]
    assert hertz.HERTZ_TIME_CONSTANT == pytest.approx(2 * integral * (15 / 16) ** 0.4, rel=1e-9)


def test_paper_two_thirds_prefactor_for_same_material_wall():
    e_star = effective_modulus_Pa(PE, PE)
    paper = 2.0 / 3.0 * PE.youngs_modulus_Pa / (1 - PE.poisson_ratio**2)
    assert 4.0 / 3.0 * e_star == pytest.approx(paper, rel=1e-14)
    f = hertz.force_N(1e-6, 5e-6, e_star)
    assert f == pytest.approx(paper * math.sqrt(5e-6) * 1e-9, rel=1e-12)


def test_persson_equals_pastewka_at_kappa_sqrt_8_over_pi():
    rng = np.random.default_rng(0)
    sigma = rng.uniform(1e3, 5e8, 1000)
    e_star, slope = 6e8, 0.37
    per = persson_area_ratio(sigma, e_star, slope**2 / (2 * math.pi))
    pas = pastewka_area_ratio(sigma, e_star, slope, kappa=PERSSON_EQUIVALENT_KAPPA)
    np.testing.assert_allclose(per, pas, rtol=1e-12, atol=1e-12)
    # and with the default kappa = 2 they differ
    assert np.max(np.abs(pastewka_area_ratio(sigma, e_star, slope) - per)) > 1e-3


def test_energy_is_integral_of_force(pe_surfaces):
    geom = wrap_on_core(pe_surfaces, 4e-4)
    e = effective_modulus_Pa(PE, RIGID)
    first = geom.first_contact_m()
    for s in range(3):
        p_end = first[s] + 4e-6
        cols = np.array([s])

        def force(p, cols=cols):
            return float(load_sums(geom, np.array([p]), e, columns=cols)[1][0])

        pts = np.sort(np.r_[geom.lowest_m[:, s][geom.lowest_m[:, s] < p_end], 0.0])
        pts = pts[(pts > first[s]) & (pts < p_end)]
        integral = quad(force, first[s], p_end, points=pts[:50], limit=500, epsabs=0, epsrel=1e-10)[
            0
        ]
        w = float(load_sums(geom, np.array([p_end]), e, columns=cols)[0][0])
        assert w == pytest.approx(integral, rel=1e-7)


def test_energy_solve_matches_leapfrog_on_rough_surfaces(pe_surfaces):
    geom = wrap_on_core(pe_surfaces, 4e-4)
    e = effective_modulus_Pa(PE, RIGID)
    m = float(hertz.mass_kg(4e-4, PE.density_kg_m3))
    for u in (0.1, 0.91, 3.0):
        res = impact_state(geom, m, np.array([u]), e, micro_model("macro", PE_NASCENT))
        lf = leapfrog_impact(geom, m, u, e)
        np.testing.assert_allclose(
            lf["max_compression_m"], res["max_compression_m"][:, 0], rtol=5e-3
        )
        np.testing.assert_allclose(lf["contact_time_s"], res["contact_time_s"][:, 0], rtol=5e-3)
        # the energy at the solved maximum equals the kinetic energy
        w, _ = load_sums(geom, res["plane_max_m"][:, 0], e)
        np.testing.assert_allclose(w, 0.5 * m * u * u, rtol=1e-9)


def test_newton_from_single_term_bound_is_exact_for_smooth_core():
    surf = reconstruct(PE_NASCENT, cap_radius_m=150e-6, surfaces=2, seed=0)
    geom = wrap_on_core(surf, 4e-4)
    # far above every asperity the core dominates; a tiny energy touches asperities only
    p = solve_max_plane(geom, 1e-15, 5e8)
    assert np.all(p > geom.first_contact_m())
    assert np.all(p < 0.0)


def test_rough_area_below_smooth_and_growing_with_velocity():
    u = tuple(np.geomspace(0.05, 5.0, 8))
    spec = EnsembleSpec(PE, RIGID, PE_NASCENT, "persson", u, (4e-4,), surfaces=16, seed=1)
    out = build_ensemble(spec)
    rough = out["real_contact_area_m2_mean"][0]
    smooth = out["smooth_contact_area_m2"][0]
    assert np.all(rough < smooth)
    assert np.all(np.diff(rough) > 0)
    assert np.all(np.diff(out["max_compression_m_mean"][0]) > 0)
    assert np.all(np.diff(out["impact_charge_C_mean"][0]) < 0)  # negative and growing in size
    # micro corrections can only remove area
    macro = out["macro_contact_area_m2_mean"]
    assert np.all(out["real_contact_area_m2_mean"] <= macro * (1 + 1e-12))


def test_impact_charge_monotone_trends_in_roughness_and_radius():
    # multi-asperity regime of the paper's Fig. "r". (With a single asperity in contact, at
    # the smallest radii and velocities, the Hertz area π r_i δ grows with the asperity size:
    # there |Δq| need not fall with Rq.)
    u = (0.5, 0.91)
    r = (3e-4, 4e-4, 6e-4)
    areas = []
    for rq in (0.6e-6, 1.2e-6, 2.1e-6):
        rough = Roughness(ra_m=rq * 1.8 / 2.1, rq_m=rq)
        spec = EnsembleSpec(
            PE,
            RIGID,
            rough,
            "macro",
            u,
            r,
            surfaces=24,
            seed=2,
            charging=ChargingCalibration(charge_density_C_m2=-1e-4),
        )
        out = build_ensemble(spec)
        areas.append(np.abs(out["impact_charge_C_mean"]))
        assert np.all(np.diff(np.abs(out["impact_charge_C_mean"]), axis=0) > 0)  # radius
    a = np.array(areas)
    assert np.all(np.diff(a, axis=0) < 0)  # |Δq| falls with roughness


def test_batches_are_bit_identical_for_any_split():
    spec = EnsembleSpec(
        PE, RIGID, PE_NASCENT, "pastewka", (0.3, 0.91, 2.0), (3e-4, 5e-4), surfaces=7, seed=11
    )
    whole = reduce_batches(spec, [simulate_batch(spec, 0, 7)])
    parts = reduce_batches(
        spec,
        [
            simulate_batch(spec, 5, 6),
            simulate_batch(spec, 0, 2),
            simulate_batch(spec, 2, 5),
            simulate_batch(spec, 6, 7),
        ],
    )
    for key in whole:
        assert np.array_equal(whole[key], parts[key]), key


# --- charging ---------------------------------------------------------------------------
def test_relaxation_closed_form_matches_iteration():
    sigma, area, q_inf = -1e-4, 3e-10, -2e-11
    q = 0.0
    qs = []
    for _ in range(50):
        q += float(impact_charge_C(sigma, area, q, q_inf))
        qs.append(q)
    closed = charge_after_impacts(np.arange(1, 51), sigma * area, q_inf)
    np.testing.assert_allclose(qs, closed, rtol=1e-12)
    assert abs(qs[-1]) < abs(q_inf) and abs(qs[-1]) > abs(qs[0])


def test_calibration_reproduces_reference_and_smooth_line_is_flat():
    ref = ChargingCalibration(
        reference_velocity_m_s=0.91, reference_radius_m=4e-4, reference_saturation_charge_C=-1e-11
    )
    spec = EnsembleSpec(PE, RIGID, None, "smooth", (0.25, 0.5, 0.91, 2.0), (4e-4,), charging=ref)
    out = build_ensemble(spec)
    np.testing.assert_allclose(out["saturation_charge_C_mean"][0], -1e-11, rtol=1e-12)
    rough = EnsembleSpec(
        PE, RIGID, PE_NASCENT, "macro", (0.5, 0.91), (4e-4,), surfaces=10, seed=0, charging=ref
    )
    out = build_ensemble(rough)
    assert out["saturation_charge_C_mean"][0, 1] == pytest.approx(-1e-11, rel=1e-12)
    assert abs(out["saturation_charge_C_mean"][0, 0]) < 1e-11
    sigma = calibrate_charge_density(-1e-11, 4e-4, 0.5)
    assert float(saturation_charge_C(sigma, 1.0, 2.0, 4e-4)) == pytest.approx(-1e-11)


def test_breakdown_guardrail():
    r = 4e-4
    limit = float(breakdown_limit_C(r))
    assert limit == pytest.approx(8.8541878128e-12 * 3e6 * 4 * math.pi * r * r)
    assert float(saturation_charge_C(-1.0, 1.0, 1.0, r)) == pytest.approx(-limit)
    with pytest.raises(ValueError, match="air-breakdown"):
        ChargingCalibration(
            reference_velocity_m_s=1, reference_radius_m=r, reference_saturation_charge_C=-2 * limit
        )


def test_static_load_solve_on_flat_plate():
    from roughcharge.core.contact import contact_state
    from roughcharge.core.impact import solve_plane_for_load

    surf = reconstruct(PE_NASCENT, cap_radius_m=150e-6, surfaces=4, seed=0)
    geom = wrap_on_core(surf, None)
    e = effective_modulus_Pa(PE, get_material("glass"))
    loads = [1e-3, 1e-2, 1e-1]
    areas = []
    for load in loads:
        p = solve_plane_for_load(geom, load, e)
        st = contact_state(geom, p, e, micro_model("macro", PE_NASCENT))
        np.testing.assert_allclose(st["force_N"], load, rtol=1e-9)
        areas.append(st["real_area_m2"])
    assert np.all(np.diff(np.array(areas), axis=0) > 0)


def test_saturated_erf_is_scipys_erf() -> None:
    """The area ratios skip erf where it is exactly 1: scipy gives 1.0 there, bit for bit."""
    from roughcharge.core.contact import ERF_ONE_FROM, _erf
    from scipy.special import erf

    high = np.concatenate([np.linspace(ERF_ONE_FROM, 40.0, 2_000_001), [1e300, np.inf]])
    assert np.all(erf(high) == 1.0)
    x = np.concatenate([np.random.default_rng(5).uniform(-1.0, 12.0, 100_000), [np.nan, 0.0]])
    assert np.array_equal(_erf(x), erf(x), equal_nan=True)
    assert np.array_equal(_erf(x.reshape(2, -1)), erf(x.reshape(2, -1)), equal_nan=True)
    assert _erf(7.0) == 1.0 and _erf(0.5) == erf(0.5)
