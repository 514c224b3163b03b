"""``/v1/calibrations``: named, stored calibrations of the charge laws.

A calibration is a charge law (``condenser``, ``linear``, ``pp-condenser``;
:mod:`roughcharge.core.charging`) with its parameters and the conditions it was measured at
(relative humidity, temperature, source), so that users keep one per environment. It is
given directly (``parameters``) or calibrated from reference experiments (``reference``)
against a built table (``table_id``) whose stored contact mechanics supply the real contact
area at the reference: recalibrating never re-runs the contact solve. Queries select one with
``"calibration": name`` (JSON) or ``?calibration=name`` (binary) on
``POST /v1/tables/{id}/charge``.
"""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field
from roughcharge.core.charging import Calibration, charge_law_from_dict
from roughcharge.core.exceptions import ParameterError
from roughcharge.service.api.collisions import (
    KIND,
    MAX_TEMPERATURE_K,
    calibrate_law,
    calibration_from_doc,
    check_calibration_keys,
    check_law,
    read_calibration,
)
from roughcharge.service.api.deps import NAME_PATTERN, StateDep, WriteAuth
from roughcharge.service.api.tables import ready_table

router = APIRouter(prefix="/v1/calibrations", tags=["calibrations"])


class Conditions(BaseModel):
    """Conditions of the calibration experiment: labels stored with the calibration (so that
    one is kept per environment), not inputs of the charge law (strict: numbers only)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    relative_humidity: float | None = Field(
        None,
        ge=0.0,
        le=1.0,
        allow_inf_nan=False,
        description="relative humidity in [0, 1] (a label)",
    )
    temperature_K: float | None = Field(
        None,
        gt=0.0,
        le=MAX_TEMPERATURE_K,
        allow_inf_nan=False,
        description=f"temperature (K), in (0, {MAX_TEMPERATURE_K:g}] (a label)",
    )
    source: str = Field("", max_length=2000, description="where the numbers come from")


class CalibrationIn(BaseModel):
    """A calibration: parameters given, or reference experiments and a table to fit them on.
    Strict: numbers must be JSON numbers (no strings, no booleans), no unknown fields."""

    model_config = ConfigDict(extra="forbid", strict=True)

    name: str = Field(pattern=NAME_PATTERN, description="identifier used in charge queries")
    law: Literal["condenser", "linear", "pp-condenser"] = Field(description="charge law")
    parameters: dict[str, float] | None = Field(
        None, description="charge_density_C_m2 (C/m²), and beta for 'linear'"
    )
    reference: dict[str, float] | None = Field(
        None,
        description="reference experiment(s) to fit the law on table_id: condenser "
        "velocity_m_s, radius_m, saturation_charge_C; linear velocity_m_s, radius_m, "
        "uncharged_impact_charge_C, charge_C, impact_charge_C; pp-condenser velocity_m_s, "
        "radius_m, radius_b_m, impact_charge_C (SI: m/s, m, C)",
    )
    table_id: str | None = Field(None, description="table whose contact mechanics fit the law")
    conditions: Conditions = Field(
        default_factory=Conditions, description="labels of the experiment (not used in the law)"
    )


class CalibrationOut(BaseModel):
    """A stored calibration."""

    name: str
    law: str
    collision: str
    parameters: dict[str, float]
    conditions: dict[str, Any]
    table_id: str | None = None


@router.get("", summary="List calibrations", response_model=list[CalibrationOut])
def list_calibrations(state: StateDep) -> list[dict[str, Any]]:
    """Every stored calibration, by name."""
    out = []
    for name in state.store.list_json(KIND):
        if read_calibration(state.store, name) is None:
            continue  # unreadable document: skipped (and logged), as materials are
        doc = state.store.get_json(KIND, name)
        if doc is not None:
            out.append(doc)
    return out


@router.get(
    "/{name}",
    summary="One calibration",
    response_model=CalibrationOut,
    responses={404: {"description": "unknown calibration"}},
)
def get_calibration(name: str, state: StateDep) -> dict[str, Any]:
    """The stored calibration ``name``."""
    doc = state.store.get_json(KIND, name) if read_calibration(state.store, name) else None
    if doc is None:
        raise HTTPException(
            404, detail={"detail": f"unknown calibration {name!r}", "field": "name"}
        )
    out: dict[str, Any] = doc
    return out


@router.post(
    "",
    summary="Store a calibration",
    status_code=201,
    response_model=CalibrationOut,
    responses={
        401: {"description": "API key missing or wrong"},
        404: {"description": "unknown table_id"},
        409: {"description": "table not built yet"},
        422: {"description": "invalid value (field named)"},
    },
)
async def post_calibration(
    body: CalibrationIn, state: StateDep, _auth: WriteAuth
) -> dict[str, Any]:
    """Validate (or fit) and persist a calibration (replaces one of the same name)."""
    if (body.parameters is None) == (body.reference is None):
        raise ParameterError("parameters", "give exactly one of 'parameters' and 'reference'")
    check_calibration_keys(body.law, parameters=body.parameters, reference=body.reference)
    if body.parameters is not None:
        law = check_law(charge_law_from_dict(body.law, dict(body.parameters)))
    else:
        if body.table_id is None:
            raise ParameterError("table_id", "required to fit a law on reference experiments")
        table = await ready_table(state, body.table_id)
        law = calibrate_law(body.law, dict(body.reference or {}), table.arrays)
    cal = Calibration(
        name=body.name,
        law=law,
        relative_humidity=body.conditions.relative_humidity,
        temperature_K=body.conditions.temperature_K,
        source=body.conditions.source,
    )
    doc = cal.to_dict()
    doc["table_id"] = body.table_id
    calibration_from_doc(doc)  # the stored form reads back
    state.store.put_json(KIND, cal.name, doc)
    return doc
