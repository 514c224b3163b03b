"""roughcharge.service.pipeline.spec: parsing, validation messages naming the field, canonical form
and identity."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from roughcharge.core import MODEL_VERSION
from roughcharge.core.exceptions import ParameterError
from roughcharge.service.pipeline.spec import (
    PAPER_CASE_SPEC,
    Registry,
    SpecLimits,
    TableSpec,
    grid_values,
    normalized_spec,
    normalized_spec_json,
    table_id,
    to_ensemble_spec,
    validate_spec,
)

PAPER: dict[str, Any] = dict(PAPER_CASE_SPEC)


def _with(mutate: Callable[[dict[str, Any]], Any]) -> dict[str, Any]:
    d = copy.deepcopy(PAPER)
    mutate(d)
    return d


def test_the_paper_example_is_valid_and_keeps_its_grids_as_given() -> None:
    spec = validate_spec(PAPER)
    assert isinstance(spec, TableSpec)
    norm = normalized_spec(spec)
    # the identity holds the spec's own numbers, never computed nodes
    assert norm["velocity_m_s"] == {"min": 0.05, "max": 5.0, "n": 40}
    assert norm["radius_m"] == {"min": 2e-4, "max": 1e-3, "n": 8}
    nodes = grid_values(spec.velocity_m_s)
    assert len(nodes) == 40 and nodes[0] == 0.05 and nodes[-1] == 5.0
    np.testing.assert_allclose(np.diff(np.log(nodes)), np.log(100) / 39, rtol=1e-12)
    assert norm["particle"] == {
        "youngs_modulus_Pa": 5e8,
        "poisson_ratio": 0.4,
        "density_kg_m3": 970.0,
    }
    assert norm["wall"]["youngs_modulus_Pa"] is None  # rigid: inf → null
    assert norm["roughness"]["ra_m"] == 1.8e-6
    text = normalized_spec_json(spec)
    assert json.loads(text) == norm
    assert text == json.dumps(norm, sort_keys=True, separators=(",", ":"))


def test_equivalent_specs_have_one_identity() -> None:
    base = validate_spec(PAPER)
    grid = [float(v) for v in grid_values(base.velocity_m_s)]
    same = [
        _with(
            lambda d: d.update(
                particle={
                    "youngs_modulus_Pa": 500e6,
                    "poisson_ratio": 0.4,
                    "density_kg_m3": 970,
                    "name": "my PE",
                }
            )
        ),
        _with(lambda d: d["particle"].update(material="polyethylene")),
        _with(
            lambda d: d.update(
                roughness={
                    "ra_m": 1.8e-6,
                    "rq_m": 2.1e-6,
                    "psd": {
                        "hurst": 1.13,
                        "q_min_m_inv": 2 * np.pi / 500e-6,
                        "q_max_m_inv": np.pi / 0.691e-6,
                        "micro_q_min_m_inv": 2 * np.pi / 10e-6,
                    },
                }
            )
        ),
        _with(lambda d: d["velocity_m_s"].update(min=5e-2, n=40.0)),
    ]
    tid = table_id(base)
    assert len(tid) == 32 and int(tid, 16) >= 0
    for doc in same:
        assert table_id(validate_spec(doc)) == tid, doc
    different = [
        _with(lambda d: d.update(seed=1)),
        _with(lambda d: d.update(surfaces=1999)),
        _with(lambda d: d.update(model="pastewka")),
        _with(lambda d: d["velocity_m_s"].update(n=41)),
        # a list of the range's nodes is another spec: ids come from the numbers a spec gives
        _with(lambda d: d.update(velocity_m_s=grid)),
        _with(lambda d: d["roughness"].update(coverage=0.4)),
        _with(lambda d: d.update(charging={"charge_density_C_m2": -1e-5})),
    ]
    ids = {table_id(validate_spec(doc)) for doc in different}
    assert tid not in ids and len(ids) == len(different)


def test_identity_includes_the_model_version(monkeypatch: pytest.MonkeyPatch) -> None:
    import roughcharge.service.pipeline.spec.identity as spec_module

    spec = validate_spec(PAPER)
    before = table_id(spec)
    monkeypatch.setattr(spec_module, "MODEL_VERSION", MODEL_VERSION + ".post1")
    assert table_id(spec) != before


def test_smooth_needs_no_roughness_and_ignores_it() -> None:
    smooth = _with(lambda d: (d.pop("roughness"), d.update(model="smooth")))
    with_rough = _with(lambda d: d.update(model="smooth"))
    reseeded = _with(lambda d: d.update(model="smooth", seed=5, surfaces=10))
    assert table_id(validate_spec(smooth)) == table_id(validate_spec(with_rough))
    assert table_id(validate_spec(smooth)) == table_id(validate_spec(reseeded))
    norm = normalized_spec(validate_spec(smooth))
    assert norm["roughness"] is None and (norm["surfaces"], norm["seed"]) == (1, 0)


BAD: list[tuple[Callable[[dict[str, Any]], Any], str, str]] = [
    (lambda d: d["velocity_m_s"].update(min=6.0), "velocity_m_s.min", "< max"),
    (lambda d: d["velocity_m_s"].update(min=0.0), "velocity_m_s.min", "(1e-06, 100.0]"),
    (lambda d: d["velocity_m_s"].update(max=500.0), "velocity_m_s.max", "100"),
    (lambda d: d["velocity_m_s"].update(n=1000), "velocity_m_s.n", "[2, 200]"),
    (lambda d: d["radius_m"].update(n=1), "radius_m.n", "[2, 200]"),
    (lambda d: d["radius_m"].update(min=1e-8), "radius_m.min", "1e-06"),
    (lambda d: d["radius_m"].update(max="big"), "radius_m.max", "number"),
    (lambda d: d["velocity_m_s"].update(step=2), "velocity_m_s.step", "unknown field"),
    (lambda d: d.update(velocity_m_s=[1.0, 0.5]), "velocity_m_s[1]", "ascending"),
    (lambda d: d.update(velocity_m_s=[]), "velocity_m_s", "1 to 200"),
    (lambda d: d.update(velocity_m_s="fast"), "velocity_m_s", "list"),
    (
        lambda d: d["particle"].update(material="unobtainium"),
        "particle.material",
        "unknown material",
    ),
    (lambda d: d["wall"].update(material="kryptonite"), "wall.material", "known: PE"),
    (lambda d: d.update(particle={"youngs_modulus_Pa": 1e9}), "particle", "poisson_ratio"),
    (
        lambda d: d.update(
            particle={"youngs_modulus_Pa": 1e9, "poisson_ratio": 0.7, "density_kg_m3": 1000}
        ),
        "particle.poisson_ratio",
        "0.5",
    ),
    (lambda d: d.update(particle={"material": "rigid"}), "particle", "deformable"),
    (lambda d: d["roughness"].update(preset="sandpaper"), "roughness.preset", "unknown"),
    (lambda d: d.update(roughness={"ra_m": 2e-6, "rq_m": 1e-6}), "roughness.rq_m", "> ra_m"),
    (lambda d: d.update(roughness={"ra_m": 2e-6}), "roughness", "rq_m"),
    (lambda d: d["roughness"].update(coverage=0.95), "roughness.coverage", "0.7"),
    (
        lambda d: d.update(roughness={"ra_m": 1e-6, "rq_m": 1.2e-6}),
        "roughness.psd",
        "micro-roughness",
    ),
    (lambda d: d.pop("roughness"), "roughness", "required"),
    (lambda d: d.update(model="fem"), "model", "persson"),
    (lambda d: d.update(surfaces=100000), "surfaces", "[1, 5000]"),
    (lambda d: d.update(surfaces=0), "surfaces", "[1, 5000]"),
    (lambda d: d.update(seed=-1), "seed", "[0, "),
    (lambda d: d.pop("charging"), "charging", "required"),
    (lambda d: d.update(charging={}), "charging", "exactly one"),
    (
        lambda d: d["charging"]["reference"].update(saturation_charge_C=0.0),
        "charging.reference.saturation_charge_C",
        "non-zero",
    ),
    (
        lambda d: d["charging"]["reference"].update(saturation_charge_C=-1.0),
        "charging.reference.saturation_charge_C",
        "breakdown",
    ),
    (lambda d: d.update(colour="blue"), "colour", "unknown field"),
]


@pytest.mark.parametrize(
    ("mutate", "field", "reason"), BAD, ids=[f"{i}-{b[1]}" for i, b in enumerate(BAD)]
)
def test_bad_specs_name_the_field(
    mutate: Callable[[dict[str, Any]], Any], field: str, reason: str
) -> None:
    with pytest.raises(ParameterError) as info:
        validate_spec(_with(mutate))
    msg = str(info.value)
    assert msg.startswith(field + ":"), msg
    assert reason in msg, msg
    assert "\n" not in msg


def test_limits_are_configurable() -> None:
    tight = SpecLimits(max_n=10, max_surfaces=100, max_surface_cells=1000)
    with pytest.raises(ParameterError, match=r"velocity_m_s\.n"):
        validate_spec(PAPER, tight)
    small = _with(
        lambda d: (d["velocity_m_s"].update(n=10), d["radius_m"].update(n=5), d.update(surfaces=50))
    )
    with pytest.raises(ParameterError, match="surfaces x cells"):
        validate_spec(small, tight)
    validate_spec(
        _with(lambda d: d.update(surfaces=20, velocity_m_s=[0.5, 1.0], radius_m=[5e-4])), tight
    )
    with pytest.raises(ParameterError, match="cells"):
        validate_spec(PAPER, SpecLimits(max_cells=100))


def test_registry_resolves_user_entries_and_protects_builtins() -> None:
    reg = Registry()
    reg.add_material(
        "soft-PE", {"youngs_modulus_Pa": 2e8, "poisson_ratio": 0.45, "density_kg_m3": 950}
    )
    reg.add_roughness("smoothish", {"ra_m": 0.5e-6, "rq_m": 0.6e-6, "rms_slope": 0.3})
    doc = _with(
        lambda d: (
            d["particle"].update(material="soft-PE"),
            d["roughness"].update(preset="smoothish"),
        )
    )
    spec = validate_spec(doc, registry=reg)
    norm = normalized_spec(spec, reg)
    assert norm["particle"]["youngs_modulus_Pa"] == 2e8
    assert norm["roughness"]["rms_slope"] == 0.3
    with pytest.raises(ParameterError, match=r"particle\.material"):
        validate_spec(doc)  # not without the registry
    with pytest.raises(ParameterError, match="built-in"):
        reg.add_material(
            "PE", {"youngs_modulus_Pa": 1e9, "poisson_ratio": 0.3, "density_kg_m3": 1000}
        )
    with pytest.raises(ParameterError, match="built-in"):
        reg.add_roughness("pe-nascent", {"ra_m": 1e-6, "rq_m": 1.2e-6})
    with pytest.raises(ParameterError, match="poisson_ratio"):
        reg.add_material("odd", {"youngs_modulus_Pa": 1e9, "density_kg_m3": 1000})
    with pytest.raises(ParameterError, match=r"roughness\.coverage"):
        reg.add_roughness("odd", {"ra_m": 1e-6, "rq_m": 1.2e-6, "coverage": 2})


def test_preset_with_overrides() -> None:
    spec = validate_spec(_with(lambda d: d["roughness"].update(coverage=0.4, shape="spheroid")))
    ens = to_ensemble_spec(spec)
    assert ens.roughness is not None
    assert ens.roughness.coverage == 0.4 and ens.roughness.shape == "spheroid"
    assert ens.roughness.ra_m == 1.8e-6


def test_to_ensemble_spec() -> None:
    ens = to_ensemble_spec(validate_spec(PAPER))
    assert ens.model == "persson" and ens.surfaces == 2000 and ens.seed == 0
    assert ens.particle.name == "PE" and ens.wall.rigid
    assert isinstance(ens.velocity_m_s, tuple) and len(ens.velocity_m_s) == 40
    assert ens.charging.is_reference
    direct = _with(lambda d: d.update(charging={"charge_density_C_m2": -2e-5}))
    assert to_ensemble_spec(validate_spec(direct)).charging.charge_density_C_m2 == -2e-5
