"""Regression guard: the physics of a small reference ensemble is pinned to MODEL_VERSION.

Table ids hash the normalised spec and ``roughcharge.core.MODEL_VERSION`` only, so a store would
keep
serving old tables after a change of the physics. This test fails when the numbers of a
small seeded ensemble change while MODEL_VERSION does not: bump the version (and update
the reference values below) with every change of results.
"""

from __future__ import annotations

import numpy as np
from roughcharge.core import MODEL_VERSION
from roughcharge.core.ensemble import EnsembleSpec, build_ensemble
from roughcharge.core.materials import get_material
from roughcharge.core.roughness import PE_NASCENT

REFERENCE = {
    "1.0.0": {
        "real_contact_area_m2_mean": [
            [2.535856017e-11, 3.6059111685e-10, 1.67485225615e-09],
            [9.762062125e-11, 1.77155314771e-09, 1.034053810953e-08],
        ],
        "max_compression_m_mean": [
            [7.6783082410274e-07, 3.27998391388808e-06, 6.22159500310397e-06],
            [1.53139462614717e-06, 5.11730126897617e-06, 9.21371880450028e-06],
        ],
        "saturation_charge_C_mean": [
            [-9.417769e-13, -3.33665338e-12, -8.0621442e-12],
            [-4.79176268e-12, -2.147936927e-11, -6.931009724e-11],
        ],
        "contact_time_s_mean": [
            [2.228217183052038e-05, 9.77367148057279e-06, 5.47494008194362e-06],
            [4.275367011235876e-05, 1.47326112724781e-05, 8.02975151345443e-06],
        ],
        "charge_density_C_m2": -5.191190376053587e-05,
    },
    "1.1.0": {  # contact time by 4-point instead of 5-point quadrature; nothing else moved
        "real_contact_area_m2_mean": [
            [2.5358560174528572e-11, 3.6059111685087824e-10, 1.6748522561520582e-09],
            [9.762062124565469e-11, 1.7715531477060012e-09, 1.0340538109528361e-08],
        ],
        "max_compression_m_mean": [
            [7.678308241027385e-07, 3.279983913888085e-06, 6.2215950031039695e-06],
            [1.5313946261471703e-06, 5.1173012689761725e-06, 9.213718804500276e-06],
        ],
        "saturation_charge_C_mean": [
            [-9.41776896228877e-13, -3.3366533841397656e-12, -8.062144200309244e-12],
            [-4.79176268142888e-12, -2.147936926630137e-11, -6.931009724313153e-11],
        ],
        "contact_time_s_mean": [
            [2.2285418193905833e-05, 9.77334255655073e-06, 5.4753819515857745e-06],
            [4.275976683294223e-05, 1.4732020193875528e-05, 8.028261054031955e-06],
        ],
        "charge_density_C_m2": -5.191190376053587e-05,
    },
    "1.2.0": {  # tables gain beyond_hertz_load_fraction_mean in place of
        # flattened_asperities_mean; the pinned quantities did not move
        "real_contact_area_m2_mean": [
            [2.5358560174528572e-11, 3.6059111685087824e-10, 1.6748522561520582e-09],
            [9.762062124565469e-11, 1.7715531477060012e-09, 1.0340538109528361e-08],
        ],
        "max_compression_m_mean": [
            [7.678308241027385e-07, 3.279983913888085e-06, 6.2215950031039695e-06],
            [1.5313946261471703e-06, 5.1173012689761725e-06, 9.213718804500276e-06],
        ],
        "saturation_charge_C_mean": [
            [-9.41776896228877e-13, -3.3366533841397656e-12, -8.062144200309244e-12],
            [-4.79176268142888e-12, -2.147936926630137e-11, -6.931009724313153e-11],
        ],
        "contact_time_s_mean": [
            [2.2285418193905833e-05, 9.77334255655073e-06, 5.4753819515857745e-06],
            [4.275976683294223e-05, 1.4732020193875528e-05, 8.028261054031955e-06],
        ],
        "charge_density_C_m2": -5.191190376053587e-05,
        "beyond_hertz_load_fraction_mean": [
            [0.0, 0.9306940505192239, 0.9905828066349609],
            [0.6703745321017691, 0.9670134554562816, 0.967889204574306],
        ],
    },
}


def test_reference_ensemble_matches_model_version():
    assert MODEL_VERSION in REFERENCE, f"add reference values for MODEL_VERSION {MODEL_VERSION}"
    spec = EnsembleSpec(
        get_material("PE"),
        get_material("stainless-steel"),
        PE_NASCENT,
        "persson",
        (0.1, 0.91, 3.0),
        (3e-4, 6e-4),
        surfaces=6,
        seed=42,
    )
    out = build_ensemble(spec)
    for key, expected in REFERENCE[MODEL_VERSION].items():
        # values are pinned, not bits: a different BLAS/libm may move the last digits
        np.testing.assert_allclose(out[key], expected, rtol=1e-8, err_msg=key)
