"""``/v1/roughness``: roughness presets (built-in and user-defined) and topography analysis.

``POST /v1/roughness`` stores descriptors as a named preset; ``POST /v1/roughness/analyze``
takes an uploaded profile (CSV) or instrument file and returns its descriptors (Ra, Rq,
rms slope, PSD fit, asperity statistics), optionally storing them as a preset. Presets
persist in the store (``store.put_json("roughness", name, ...)``) and can be named in
table specs (``{"roughness": {"preset": name}}``).
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, HTTPException, UploadFile
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field

from core.exceptions import ParameterError
from core.roughness import BUILTIN_ROUGHNESS, AsperityStatistics, PowerSpectrum, Roughness
from service.deps import StateDep, WriteAuth
from service.routes.materials import NAME_PATTERN

router = APIRouter(prefix="/v1/roughness", tags=["roughness"])


class PsdIn(BaseModel):
    """Self-affine power law C(q) = C0 q^(-2(H+1)), 2D isotropic Persson convention."""

    model_config = ConfigDict(extra="forbid")

    hurst: float = Field(description="Hurst exponent H")
    q_min_m_inv: float = Field(description="lower end of the fitted band (rad/m)")
    q_max_m_inv: float = Field(description="upper end of the fitted band (rad/m)")
    micro_q_min_m_inv: float | None = Field(default=None, description="q_l of Persson (rad/m)")
    magnification: float | None = Field(default=None, description="ξ of Persson")
    reported_k: float | None = Field(default=None, description="printed prefactor (unused)")


class AsperitiesIn(BaseModel):
    """Measured macro-asperity statistics (mean-line crossings)."""

    model_config = ConfigDict(extra="forbid")

    widths_m: list[float] = Field(min_length=2, max_length=100_000,
                                  description="base widths of the excursions (m)")
    heights_m: list[float] | None = Field(default=None, max_length=100_000,
                                          description="heights above the mean line (m)")
    number_density_m2: float | None = Field(default=None, description="asperities per m²")


class RoughnessIn(BaseModel):
    """Roughness descriptors of a named preset (SI units)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(pattern=NAME_PATTERN)
    ra_m: float = Field(description="average roughness Ra (m)")
    rq_m: float = Field(description="rms roughness Rq (m), > Ra")
    shape: Literal["hemisphere", "spheroid"] = "hemisphere"
    coverage: float = Field(default=0.5, description="fraction covered by asperities")
    aspect_ratio: float = Field(default=1.0, description="spheroid height/base radius")
    rms_slope: float | None = Field(default=None, description="micro rms gradient h'_rms")
    psd: PsdIn | None = None
    asperities: AsperitiesIn | None = None
    notes: str = Field(default="", max_length=4000)


def roughness_to_json(r: Roughness) -> dict[str, Any]:
    """JSON form of a :class:`core.roughness.Roughness` (tuples become lists)."""
    doc = dataclasses.asdict(r)
    asp = doc.get("asperities")
    if asp is not None:
        asp["widths_m"] = list(asp["widths_m"])
        if asp.get("heights_m") is not None:
            asp["heights_m"] = list(asp["heights_m"])
    return doc


def roughness_from_json(data: dict[str, Any], name: str | None = None) -> Roughness:
    """:class:`core.roughness.Roughness` from its JSON form (validated by the core).

    Raises
    ------
    core.exceptions.ParameterError
        Naming the invalid descriptor.
    """
    d = dict(data)
    psd = d.pop("psd", None)
    asp = d.pop("asperities", None)
    d.pop("builtin", None)
    if name is not None:
        d["name"] = name
    return Roughness(
        **d,
        psd=PowerSpectrum(**psd) if psd is not None else None,
        asperities=AsperityStatistics(
            widths_m=tuple(asp["widths_m"]),
            heights_m=tuple(asp["heights_m"]) if asp.get("heights_m") is not None else None,
            number_density_m2=asp.get("number_density_m2"),
        ) if asp is not None else None,
    )


def user_roughness(state: Any) -> dict[str, Roughness]:
    """User-defined presets persisted in the store, by name (unreadable entries skipped)."""
    out: dict[str, Roughness] = {}
    for name in state.store.list_json("roughness"):
        data = state.store.get_json("roughness", name)
        if not isinstance(data, dict):
            continue
        try:
            out[name] = roughness_from_json(data, name)
        except (KeyError, TypeError, ValueError):
            continue
    return out


def _listing(r: Roughness, builtin: bool) -> dict[str, Any]:
    doc = roughness_to_json(r)
    doc["builtin"] = builtin
    return doc


def _store_preset(state: Any, roughness: Roughness) -> dict[str, Any]:
    if roughness.name in BUILTIN_ROUGHNESS:
        raise HTTPException(409, detail={"detail": f"{roughness.name!r} is a built-in preset",
                                         "field": "name"})
    doc = roughness_to_json(roughness)
    state.store.put_json("roughness", roughness.name, doc)
    state.invalidate_registry()
    return _listing(roughness, False)


@router.get("", summary="List roughness presets")
def list_roughness(state: StateDep) -> list[dict[str, Any]]:
    """Built-in presets (``pe-nascent``), then user-defined ones."""
    out = [_listing(r, True) for r in BUILTIN_ROUGHNESS.values()]
    out += [_listing(r, False) for r in user_roughness(state).values()]
    return out


@router.get("/{name}", summary="One roughness preset",
            responses={404: {"description": "unknown preset"}})
def get_roughness(name: str, state: StateDep) -> dict[str, Any]:
    """A built-in or user-defined preset."""
    if name in BUILTIN_ROUGHNESS:
        return _listing(BUILTIN_ROUGHNESS[name], True)
    user = user_roughness(state)
    if name in user:
        return _listing(user[name], False)
    known = sorted([*BUILTIN_ROUGHNESS, *user])
    raise HTTPException(404, detail={"detail": f"unknown roughness preset {name!r}; known: "
                                     f"{', '.join(known)}", "field": "name", "known": known})


@router.post("", summary="Define a roughness preset", status_code=201,
             responses={401: {"description": "API key missing or wrong"},
                        409: {"description": "name of a built-in preset"},
                        422: {"description": "invalid descriptor (field named)"}})
def post_roughness(body: RoughnessIn, state: StateDep, _auth: WriteAuth) -> dict[str, Any]:
    """Validate descriptors (Rq > Ra, coverage, PSD band, ...) and persist them as a preset."""
    roughness = roughness_from_json(body.model_dump())
    return _store_preset(state, roughness)


@router.post("/analyze", summary="Analyse an uploaded profile or instrument file",
             responses={401: {"description": "API key missing or wrong"},
                        422: {"description": "unreadable or invalid topography"}})
async def analyze(
    state: StateDep,
    _auth: WriteAuth,
    file: Annotated[UploadFile, File(description="CSV profile (x_m,z_m or z_m) or an "
                                                 "instrument file (.x3p, .vk4, .sur, ...)")],
    spacing_m: Annotated[float | None, Form(description="sampling step (m) of a one-column "
                                                        "profile")] = None,
    name: Annotated[str | None, Form(pattern=NAME_PATTERN, description="store the result as "
                                     "this preset")] = None,
) -> dict[str, Any]:
    """Descriptors of the uploaded topography (``ra_m``, ``rq_m``, ``rms_slope``, ``psd``,
    ``asperities``); with ``name``, also stored as a roughness preset (``preset`` in the
    answer)."""
    from service import topography_io

    if spacing_m is not None and not spacing_m > 0:
        raise ParameterError("spacing_m", f"must be > 0, got {spacing_m}")
    data = await file.read()
    if not data:
        raise ParameterError("file", "the uploaded file is empty")
    filename = file.filename or "upload.csv"
    result: dict[str, Any] = await run_in_threadpool(
        topography_io.analyze_bytes, data, filename, spacing_m)
    if name is not None:
        roughness = await run_in_threadpool(_descriptors_to_roughness, data, filename,
                                            spacing_m, name)
        result["preset"] = _store_preset(state, roughness)
    return result


def _descriptors_to_roughness(data: bytes, filename: str, spacing_m: float | None,
                              name: str) -> Roughness:
    from service import topography_io

    descriptors = topography_io.descriptors_from_bytes(data, filename, spacing_m)
    roughness: Roughness = descriptors.to_roughness(name)
    return roughness
