"""Reconstruction: target roughness, determinism, no overlaps; typed errors and CLI exits."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from roughcharge.core.contact import micro_model, wrap_on_core
from roughcharge.core.exceptions import ParameterError, ReconstructionError, UnknownNameError
from roughcharge.core.materials import Material, get_material
from roughcharge.core.reconstruction import calibrate_size_model, layer_moments, reconstruct
from roughcharge.core.roughness import PE_NASCENT, AsperityStatistics, Roughness, get_roughness
from roughcharge.service.cli import main


@pytest.fixture(scope="module")
def pe_set():
    return reconstruct(PE_NASCENT, cap_radius_m=250e-6, surfaces=40, seed=0)


def test_pe_preset_ra_rq_within_5_percent(pe_set):
    assert np.mean(pe_set.achieved_ra_m) == pytest.approx(PE_NASCENT.ra_m, rel=0.05)
    assert np.mean(pe_set.achieved_rq_m) == pytest.approx(PE_NASCENT.rq_m, rel=0.05)
    # every single surface, not just the mean
    assert np.all(np.abs(pe_set.achieved_ra_m / PE_NASCENT.ra_m - 1) < 0.05)
    assert np.all(np.abs(pe_set.achieved_rq_m / PE_NASCENT.rq_m - 1) < 0.05)


def test_no_overlaps_and_inside_the_cap(pe_set):
    for s in range(0, pe_set.n_surfaces, 7):
        v = pe_set.valid[:, s]
        x, y, b = pe_set.x_m[v, s], pe_set.y_m[v, s], pe_set.base_radius_m[v, s]
        d = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
        np.fill_diagonal(d, np.inf)
        assert np.all(d >= b[:, None] + b[None, :])
        assert np.all(np.hypot(x, y) + b <= pe_set.cap_radius_m * (1 + 1e-12))


def test_largest_first(pe_set):
    for s in range(3):
        v = pe_set.valid[:, s]
        order = pe_set.order[v, s]
        b = pe_set.base_radius_m[v, s]
        assert np.all(np.diff(b[np.argsort(order)]) <= 0)


def test_same_seed_identical_other_seed_differs():
    a = reconstruct(PE_NASCENT, cap_radius_m=120e-6, surfaces=3, seed=5)
    b = reconstruct(PE_NASCENT, cap_radius_m=120e-6, surfaces=3, seed=5)
    c = reconstruct(PE_NASCENT, cap_radius_m=120e-6, surfaces=3, seed=6)
    for f in ("x_m", "y_m", "base_radius_m", "achieved_ra_m"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.x_m, c.x_m)
    # surface k is the same whether built alone or inside a batch
    d = reconstruct(PE_NASCENT, cap_radius_m=120e-6, surfaces=1, seed=5, first_index=2)
    n = int(d.valid[:, 0].sum())
    assert np.array_equal(d.x_m[:n, 0], a.x_m[:n, 2])


def test_layer_moments_closed_form_against_raster():
    rng = np.random.default_rng(1)
    b = np.array([3e-6, 2e-6, 1.5e-6])
    a = np.array([3e-6, 1e-6, 2.5e-6])
    centres = np.array([[-5e-6, 0], [4e-6, 3e-6], [3e-6, -4e-6]])
    half = 10e-6
    n = 1200
    g = (np.arange(n) + 0.5) / n * 2 * half - half
    xx, yy = np.meshgrid(g, g)
    h = np.zeros_like(xx)
    for (cx, cy), bi, ai in zip(centres, b, a, strict=True):
        rr = ((xx - cx) ** 2 + (yy - cy) ** 2) / bi**2
        h = np.maximum(h, np.where(rr < 1, ai * np.sqrt(np.clip(1 - rr, 0, None)), 0))
    mean, ra, rq = layer_moments(b, a, (2 * half) ** 2)
    assert float(mean) == pytest.approx(h.mean(), rel=2e-3)
    assert float(rq) == pytest.approx(h.std(), rel=2e-3)
    assert float(ra) == pytest.approx(np.mean(np.abs(h - h.mean())), rel=2e-3)
    del rng


def test_spheroids_and_measured_sizes():
    widths = tuple(np.random.default_rng(4).uniform(4e-6, 14e-6, 80))
    heights = tuple(np.array(widths) * 0.3)
    r = Roughness(
        ra_m=1.0e-6, rq_m=1.25e-6, shape="spheroid", asperities=AsperityStatistics(widths, heights)
    )
    model = calibrate_size_model(r)
    assert model.kind == "empirical"
    s = reconstruct(r, cap_radius_m=200e-6, surfaces=6, seed=0)
    assert np.mean(s.achieved_rq_m) == pytest.approx(1.25e-6, rel=0.05)
    geom = wrap_on_core(s, 5e-4)
    assert np.all(geom.tip_radius_m[geom.base_radius_m > 0] > 0)
    g = Roughness(ra_m=1.7e-6, rq_m=2.1e-6, shape="spheroid", aspect_ratio=0.5)
    s2 = reconstruct(g, cap_radius_m=200e-6, surfaces=4, seed=0)
    assert np.mean(s2.achieved_rq_m) == pytest.approx(2.1e-6, rel=0.05)


def test_flat_core_for_plates():
    s = reconstruct(PE_NASCENT, cap_radius_m=100e-6, surfaces=2, seed=0)
    geom = wrap_on_core(s, None)
    assert geom.flat
    np.testing.assert_allclose(geom.lowest_m[np.isfinite(geom.lowest_m)] <= 0, True)


# --- typed errors ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("factory", "param"),
    [
        (lambda: Material("x", -1.0, 0.3, 1000.0), "youngs_modulus_Pa"),
        (lambda: Material("x", 1e9, 0.5, 1000.0), "poisson_ratio"),
        (lambda: Material("x", 1e9, 0.3, float("nan")), "density_kg_m3"),
        (lambda: Roughness(ra_m=-1e-6, rq_m=2e-6), "ra_m"),
        (lambda: Roughness(ra_m=2e-6, rq_m=1e-6), "rq_m"),
        (lambda: Roughness(ra_m=1e-6, rq_m=1.2e-6, coverage=0.9), "coverage"),
        (lambda: reconstruct(PE_NASCENT, cap_radius_m=-1.0, surfaces=1, seed=0), "cap_radius_m"),
        (lambda: reconstruct(PE_NASCENT, cap_radius_m=1e-4, surfaces=0, seed=0), "surfaces"),
        (
            lambda: wrap_on_core(
                reconstruct(PE_NASCENT, cap_radius_m=1e-4, surfaces=1, seed=0), -2e-4
            ),
            "radius_m",
        ),
        (lambda: micro_model("pastewka", Roughness(ra_m=1e-6, rq_m=1.2e-6)), "roughness.rms_slope"),
    ],
)
def test_invalid_parameters_raise_typed_error_naming_them(factory, param):
    with pytest.raises(ParameterError) as info:
        factory()
    assert info.value.parameter == param
    assert param in str(info.value)


def test_unknown_names_and_unreachable_roughness():
    with pytest.raises(UnknownNameError, match=r"known: .*PE"):
        get_material("unobtainium")
    with pytest.raises(UnknownNameError):
        get_roughness("nope")
    with pytest.raises(UnknownNameError):
        micro_model("greenwood", PE_NASCENT)
    with pytest.raises(ReconstructionError):
        calibrate_size_model(Roughness(ra_m=1e-6, rq_m=1.01e-6))


# --- CLI contract -------------------------------------------------------------------------
def test_cli_impact_json_contract(capsys):
    assert (
        main(
            [
                "impact",
                "--particle",
                "PE",
                "--radius-m",
                "4e-4",
                "--velocity-m-s",
                "0.91",
                "--model",
                "persson",
                "--roughness",
                "pe-nascent",
                "--surfaces",
                "8",
                "--seed",
                "0",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    for key in (
        "max_compression_m",
        "contact_time_s",
        "apparent_contact_area_m2",
        "achieved_ra_m",
        "achieved_rq_m",
    ):
        assert math.isfinite(out[key])
    assert set(out["real_contact_area_m2"]) >= {"mean", "std"}
    assert (
        main(
            [
                "impact",
                "--youngs-modulus-pa",
                "5e8",
                "--poisson-ratio",
                "0.4",
                "--density-kg-m3",
                "970",
                "--radius-m",
                "4e-4",
                "--velocity-m-s",
                "0.91",
                "--model",
                "smooth",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["max_compression_m"] == pytest.approx(3.103e-6, rel=1e-3)


def test_cli_leapfrog_agrees_with_energy(capsys):
    args = [
        "impact",
        "--radius-m",
        "4e-4",
        "--velocity-m-s",
        "0.91",
        "--model",
        "macro",
        "--surfaces",
        "6",
    ]
    main(args)
    energy = json.loads(capsys.readouterr().out)
    main([*args, "--integrator", "leapfrog"])
    lf = json.loads(capsys.readouterr().out)
    assert lf["max_compression_m"] == pytest.approx(energy["max_compression_m"], rel=5e-3)
    assert lf["real_contact_area_m2"]["mean"] == pytest.approx(
        energy["real_contact_area_m2"]["mean"], rel=5e-3
    )


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["impact", "--radius-m", "-1", "--velocity-m-s", "1"], "--radius-m"),
        (["impact", "--radius-m", "nan", "--velocity-m-s", "1"], "--radius-m"),
        (["impact", "--radius-m", "4e-4", "--velocity-m-s", "0"], "--velocity-m-s"),
        (["impact", "--radius-m", "4e-4", "--velocity-m-s", "1", "--particle", "xx"], "xx"),
        (["impact", "--radius-m", "4e-4", "--velocity-m-s", "1", "--model", "bad"], "--model"),
        (
            [
                "impact",
                "--radius-m",
                "4e-4",
                "--velocity-m-s",
                "1",
                "--poisson-ratio",
                "0.6",
                "--youngs-modulus-pa",
                "1e9",
                "--density-kg-m3",
                "1000",
            ],
            "poisson_ratio",
        ),
        (["impact", "--radius-m", "4e-4", "--velocity-m-s", "1", "--ra-m", "1e-6"], "--ra-m"),
        (["impact", "--velocity-m-s", "1"], "--radius-m"),
        (["impact", "--radius-m", "4e-4", "--velocity-m-s", "1", "--surfaces", "0"], "--surfaces"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert needle in err
