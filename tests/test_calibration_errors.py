"""``POST /v1/calibrations`` names every missing and unknown key of a law's ``parameters`` or
``reference`` in one 422; each law's documented reference keys fit it; ``conditions`` are
labels (they do not change a charge)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from roughcharge.service.api.app import create_app
from roughcharge.service.api.collisions import PARAMETER_KEYS, REFERENCE_KEYS
from roughcharge.service.api.settings import get_settings

from tests.helpers import small_spec, wait_ready
from tests.test_service_pp import PP_SPEC

REFERENCES: dict[str, dict[str, float]] = {
    "condenser": {"velocity_m_s": 0.9, "radius_m": 4e-4, "saturation_charge_C": -2e-11},
    "linear": {
        "velocity_m_s": 0.9,
        "radius_m": 4e-4,
        "uncharged_impact_charge_C": -2e-14,
        "charge_C": -1e-12,
        "impact_charge_C": -1.5e-14,
    },
    "pp-condenser": {
        "velocity_m_s": 0.9,
        "radius_m": 4e-4,
        "radius_b_m": 4e-4,
        "impact_charge_C": -3e-15,
    },
}
PARAMETERS = {
    "condenser": {"charge_density_C_m2": -1e-5},
    "linear": {"charge_density_C_m2": -1e-5, "beta": -0.1},
    "pp-condenser": {"charge_density_C_m2": 2e-5},
}


@pytest.fixture(scope="module")
def service(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[tuple[TestClient, dict[str, str]]]:
    app = create_app(get_settings(store=tmp_path_factory.mktemp("cal-store"), workers=0))
    with TestClient(app) as tc:
        ids = {}
        for kind, spec in (("wall", small_spec(surfaces=8)), ("pp", PP_SPEC)):
            ids[kind] = tc.post("/v1/tables", json=spec).json()["id"]
            assert wait_ready(tc, ids[kind])["status"] == "ready"
        yield tc, ids


def _table(ids: dict[str, str], law: str) -> str:
    return ids["pp" if law == "pp-condenser" else "wall"]


def test_the_key_tables_are_the_laws(service: tuple[TestClient, dict[str, str]]) -> None:
    tc, ids = service
    assert set(REFERENCES) == set(REFERENCE_KEYS) == set(PARAMETER_KEYS)
    for law, ref in REFERENCES.items():
        assert tuple(ref) == REFERENCE_KEYS[law] and tuple(PARAMETERS[law]) == PARAMETER_KEYS[law]
        body = {"name": f"ref-{law}", "law": law, "reference": ref, "table_id": _table(ids, law)}
        r = tc.post("/v1/calibrations", json=body)
        assert r.status_code == 201, r.text
        given = {"name": f"par-{law}", "law": law, "parameters": PARAMETERS[law]}
        r = tc.post("/v1/calibrations", json=given)
        assert r.status_code == 201, r.text
        for key in ref:  # each key alone missing: named
            less = {k: v for k, v in ref.items() if k != key}
            r = tc.post("/v1/calibrations", json={**body, "reference": less})
            assert r.status_code == 422 and key in r.json()["detail"], r.text
            assert [e["loc"] for e in r.json()["errors"]] == [["reference", key]]


def test_every_missing_and_unknown_key_in_one_answer(
    service: tuple[TestClient, dict[str, str]],
) -> None:
    tc, ids = service
    r = tc.post(
        "/v1/calibrations",
        json={
            "name": "bad",
            "law": "linear",
            "table_id": ids["wall"],
            "reference": {"velocity_m_s": 0.9, "radius": 4e-4, "charge_C": -1e-12, "q": 0.0},
        },
    )
    assert r.status_code == 422
    doc = r.json()
    assert doc["field"] == "reference.radius_m"
    locs = [tuple(e["loc"]) for e in doc["errors"]]
    assert locs == [
        ("reference", "radius_m"),
        ("reference", "uncharged_impact_charge_C"),
        ("reference", "impact_charge_C"),
        ("reference", "q"),
        ("reference", "radius"),
    ]
    for key in ("radius_m", "uncharged_impact_charge_C", "impact_charge_C", "'q'", "radius"):
        assert key.strip("'") in doc["detail"]
    assert "velocity_m_s, radius_m, uncharged_impact_charge_C" in doc["detail"]
    r = tc.post(
        "/v1/calibrations",
        json={"name": "bad", "law": "linear", "parameters": {"sigma": 1e-5}},
    )
    locs = [tuple(e["loc"]) for e in r.json()["errors"]]
    assert r.status_code == 422 and locs == [
        ("parameters", "charge_density_C_m2"),
        ("parameters", "beta"),
        ("parameters", "sigma"),
    ]
    assert tc.get("/v1/calibrations/bad").status_code == 404


def test_conditions_are_labels(service: tuple[TestClient, dict[str, str]]) -> None:
    tc, ids = service
    answers = []
    for name, rh in (("dry-label", 0.05), ("humid-label", 0.9)):
        body: dict[str, Any] = {
            "name": name,
            "law": "linear",
            "parameters": PARAMETERS["linear"],
            "conditions": {"relative_humidity": rh, "temperature_K": 300.0, "source": "label"},
        }
        assert tc.post("/v1/calibrations", json=body).status_code == 201
        batch = {"normal_velocity_m_s": [0.5, 1.5], "radius_m": [3e-4, 6e-4], "calibration": name}
        answers.append(tc.post(f"/v1/tables/{ids['wall']}/charge", json=batch).json())
    assert answers[0] == answers[1]
