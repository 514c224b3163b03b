"""Table specification: the JSON document that defines one lookup table (issue 3).

The same document is accepted by ``roughcharge build-table`` and by ``POST /v1/tables``::

    {
      "particle": {"material": "PE"},
      "wall": {"material": "rigid"},
      "roughness": {"preset": "pe-nascent"},
      "model": "persson",
      "velocity_m_s": {"min": 0.05, "max": 5.0, "n": 40},
      "radius_m": {"min": 2e-4, "max": 1e-3, "n": 8},
      "surfaces": 2000,
      "seed": 0,
      "charging": {"reference": {"velocity_m_s": 0.91, "radius_m": 4.5e-4,
                                 "saturation_charge_C": -1.0e-11}}
    }

* ``particle`` / ``wall``: ``{"material": name}`` (built-in or user-registered) or inline
  ``{"youngs_modulus_Pa", "poisson_ratio", "density_kg_m3"}`` (optional ``"name"`` label).
* ``roughness``: ``{"preset": name}`` (optionally with fields overriding the preset) or inline
  ``{"ra_m", "rq_m", "shape"?, "coverage"?, "aspect_ratio"?, "rms_slope"?, "psd"?,
  "asperities"?}``; may be omitted for model ``"smooth"``.
* grids: ``{"min", "max", "n"}`` (log-spaced, both ends included) or an explicit strictly
  ascending list (m/s for velocity, m for the outer particle radius).
* ``charging``: ``{"reference": {...}}`` (one calibration experiment, PHYSICS.md §6) or
  ``{"charge_density_C_m2": σ_q}``.

:func:`validate_spec` checks structure and physics and raises
:class:`core.exceptions.ParameterError` naming the field path (e.g. ``"velocity_m_s.min"``).
:func:`normalized_spec_json` gives the canonical form whose hash (with
:data:`core.MODEL_VERSION`) is the table identity :func:`table_id`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    model_validator,
)

from core import MODEL_VERSION
from core.exceptions import ParameterError, UnknownNameError
from core.materials import ALIASES, BUILTIN_MATERIALS, Material, get_material
from core.roughness import (
    BUILTIN_ROUGHNESS,
    AsperityStatistics,
    PowerSpectrum,
    Roughness,
    get_roughness,
)
from service.tablefile import identity_hash

__all__ = [
    "MODELS",
    "ChargingSpec",
    "GridRange",
    "MaterialSpec",
    "Registry",
    "RoughnessSpec",
    "SpecLimits",
    "TableSpec",
    "material_from_dict",
    "normalized_spec",
    "normalized_spec_json",
    "roughness_from_dict",
    "spec_labels",
    "table_id",
    "validate_spec",
]

MODELS = ("smooth", "macro", "pastewka", "persson")
"""Contact models (PHYSICS.md §3-§4): smooth Hertz, macro-asperities, and the two
micro-roughness corrections."""

_STRICT = ConfigDict(extra="forbid", frozen=True)


# ---------------------------------------------------------------------------
# the JSON document
# ---------------------------------------------------------------------------



PAPER_CASE_SPEC: dict[str, Any] = {
    "particle": {"material": "PE"},
    "wall": {"material": "rigid"},
    "roughness": {"preset": "pe-nascent"},
    "model": "persson",
    "velocity_m_s": {"min": 0.05, "max": 5.0, "n": 40},
    "radius_m": {"min": 2e-4, "max": 1e-3, "n": 8},
    "surfaces": 2000,
    "seed": 0,
    "charging": {"reference": {"velocity_m_s": 0.91, "radius_m": 4.5e-4,
                               "saturation_charge_C": -1.0e-11}},
}
"""The issue's example spec: the paper's shaker case (PE, pe-nascent, 2000 surfaces, 40 × 8)."""

class MaterialSpec(BaseModel):
    """A particle or wall material: a name, or inline elastic constants (SI)."""

    model_config = _STRICT

    material: str | None = Field(None, description="built-in or registered material name")
    name: str | None = Field(None, description="label of an inline material (not hashed)")
    youngs_modulus_Pa: float | None = Field(None, description="Young's modulus E (Pa)")
    poisson_ratio: float | None = Field(None, description="Poisson's ratio ν")
    density_kg_m3: float | None = Field(None, description="density ρ (kg/m³)")

    @model_validator(mode="after")
    def _one_form(self) -> MaterialSpec:
        inline = (self.youngs_modulus_Pa, self.poisson_ratio, self.density_kg_m3)
        if self.material is not None:
            if any(v is not None for v in inline):
                raise ValueError("give either 'material' or the inline constants, not both")
        elif any(v is None for v in inline):
            raise ValueError(
                "give 'material' (a name) or all of youngs_modulus_Pa, poisson_ratio, "
                "density_kg_m3"
            )
        return self


class PSDSpec(BaseModel):
    """Self-affine power spectrum (2D isotropic, Persson convention; core.roughness)."""

    model_config = _STRICT

    hurst: float
    q_min_m_inv: float
    q_max_m_inv: float
    micro_q_min_m_inv: float | None = None
    magnification: float | None = None


class AsperitySpec(BaseModel):
    """Measured macro-asperity statistics (widths and heights in m)."""

    model_config = _STRICT

    widths_m: list[float]
    heights_m: list[float] | None = None
    number_density_m2: float | None = None


class RoughnessSpec(BaseModel):
    """A roughness preset (optionally with overrides) or inline descriptors (SI)."""

    model_config = _STRICT

    preset: str | None = Field(None, description="built-in or registered roughness preset")
    name: str | None = Field(None, description="label of inline roughness (not hashed)")
    ra_m: float | None = Field(None, description="average roughness Ra (m)")
    rq_m: float | None = Field(None, description="rms roughness Rq (m)")
    shape: Literal["hemisphere", "spheroid"] | None = None
    coverage: float | None = None
    aspect_ratio: float | None = None
    rms_slope: float | None = Field(None, description="micro rms gradient h'_rms (2D)")
    psd: PSDSpec | None = None
    asperities: AsperitySpec | None = None

    @model_validator(mode="after")
    def _one_form(self) -> RoughnessSpec:
        if self.preset is None and (self.ra_m is None or self.rq_m is None):
            raise ValueError("give 'preset' (a name) or inline 'ra_m' and 'rq_m'")
        return self


class GridRange(BaseModel):
    """Log-spaced grid ``geomspace(min, max, n)`` (both ends included)."""

    model_config = _STRICT

    min: float
    max: float
    n: int


def _grid_kind(value: Any) -> str:
    if isinstance(value, GridRange | dict):
        return "range"
    return "list"


Grid = Annotated[
    Annotated[GridRange, Tag("range")] | Annotated[list[float], Tag("list")],
    Discriminator(_grid_kind),
]


class ReferenceSpec(BaseModel):
    """One calibration experiment: saturation charge q_∞ (C) of radius r (m) at speed u (m/s)."""

    model_config = _STRICT

    velocity_m_s: float
    radius_m: float
    saturation_charge_C: float


class ChargingSpec(BaseModel):
    """Charge density σ_q of the material pair, given or calibrated (PHYSICS.md §6)."""

    model_config = _STRICT

    reference: ReferenceSpec | None = None
    charge_density_C_m2: float | None = None

    @model_validator(mode="after")
    def _one_form(self) -> ChargingSpec:
        if (self.reference is None) == (self.charge_density_C_m2 is None):
            raise ValueError("give exactly one of 'reference' and 'charge_density_C_m2'")
        return self


class TableSpec(BaseModel):
    """The table specification document (issue 3)."""

    model_config = _STRICT

    particle: MaterialSpec = Field(description="particle material (name or inline)")
    wall: MaterialSpec = Field(description="wall material (name or inline)")
    roughness: RoughnessSpec | None = Field(
        None, description="particle roughness (preset or inline); not needed for 'smooth'")
    model: Literal["smooth", "macro", "pastewka", "persson"] = Field(
        description="contact model: smooth Hertz, macro-asperities, or with the Pastewka & "
                    "Robbins / Persson micro-roughness correction")
    velocity_m_s: Grid = Field(
        description="normal impact velocities (m/s): {min, max, n} log-spaced or a list")
    radius_m: Grid = Field(
        description="particle (outer, mean-surface) radii (m): {min, max, n} or a list")
    surfaces: int = Field(2000, description="number of reconstructed surfaces per cell")
    seed: int = Field(0, description="seed of the reconstruction ensemble")
    charging: ChargingSpec = Field(
        description="charge density σ_q (C/m²) or a reference experiment to calibrate it")

    def to_ensemble_spec(self, registry: Registry | None = None) -> Any:
        """The core's :class:`core.ensemble.EnsembleSpec` for this (validated) spec."""
        from core.charging import ChargingCalibration
        from core.ensemble import EnsembleSpec

        reg = registry or Registry()
        particle = _resolve_material(self.particle, "particle", reg)
        wall = _resolve_material(self.wall, "wall", reg)
        roughness = None
        if self.model != "smooth" and self.roughness is not None:
            roughness = _resolve_roughness(self.roughness, reg)
        ch = self.charging
        if ch.reference is not None:
            charging = ChargingCalibration(
                reference_velocity_m_s=ch.reference.velocity_m_s,
                reference_radius_m=ch.reference.radius_m,
                reference_saturation_charge_C=ch.reference.saturation_charge_C,
            )
        else:
            charging = ChargingCalibration(charge_density_C_m2=ch.charge_density_C_m2)
        return EnsembleSpec(
            particle=particle,
            wall=wall,
            roughness=roughness,
            model=self.model,
            velocity_m_s=tuple(float(v) for v in grid_values(self.velocity_m_s)),
            radius_m=tuple(float(v) for v in grid_values(self.radius_m)),
            surfaces=self.surfaces,
            seed=self.seed,
            charging=charging,
        )


# ---------------------------------------------------------------------------
# limits and registry
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SpecLimits:
    """Bounds on a table spec (defaults keep one build well under a minute on 2 cores).

    Parameters
    ----------
    max_n : int
        Most grid points per axis.
    max_cells : int
        Most (radius × velocity) cells.
    max_surfaces : int
        Most reconstructed surfaces.
    max_surface_cells : int
        Most surfaces × cells (the builder's work).
    velocity_m_s : tuple of float
        Open-closed interval (low, high] of allowed impact velocities (m/s).
    radius_m : tuple of float
        Closed interval [low, high] of allowed particle radii (m).
    max_seed : int
        Largest seed.
    """

    max_n: int = 200
    max_cells: int = 10_000
    max_surfaces: int = 5000
    max_surface_cells: int = 10_000_000
    velocity_m_s: tuple[float, float] = (0.0, 100.0)
    radius_m: tuple[float, float] = (1e-6, 0.1)
    max_seed: int = 2**63 - 1


@dataclass
class Registry:
    """User-defined materials and roughness presets (plain dicts; the service persists them).

    ``materials[name]`` holds inline material fields (``youngs_modulus_Pa``,
    ``poisson_ratio``, ``density_kg_m3``, optional ``source``); ``roughness[name]`` holds
    inline roughness fields (as in a spec's ``roughness``). Built-in names cannot be
    redefined.
    """

    materials: dict[str, dict[str, Any]] = field(default_factory=dict)
    roughness: dict[str, dict[str, Any]] = field(default_factory=dict)

    def add_material(self, name: str, data: dict[str, Any]) -> Material:
        """Validate and register a material; returns it. Raises ParameterError."""
        if name in BUILTIN_MATERIALS or name in ALIASES:
            raise ParameterError("name", f"{name!r} is a built-in material")
        mat = material_from_dict(name, data)
        self.materials[name] = dict(data)
        return mat

    def add_roughness(self, name: str, data: dict[str, Any]) -> Roughness:
        """Validate and register a roughness preset; returns it. Raises ParameterError."""
        if name in BUILTIN_ROUGHNESS:
            raise ParameterError("name", f"{name!r} is a built-in roughness preset")
        rough = roughness_from_dict(name, data)
        self.roughness[name] = dict(data)
        return rough

    def material_table(self) -> dict[str, Material]:
        """User materials as :class:`Material` objects."""
        return {k: material_from_dict(k, v) for k, v in self.materials.items()}

    def roughness_table(self) -> dict[str, Roughness]:
        """User roughness presets as :class:`Roughness` objects."""
        return {k: roughness_from_dict(k, v) for k, v in self.roughness.items()}


def material_from_dict(name: str, data: dict[str, Any], where: str = "") -> Material:
    """Build a :class:`Material` from inline fields, naming the bad field on error.

    Parameters
    ----------
    name : str
        Material name.
    data : dict
        ``youngs_modulus_Pa`` (Pa), ``poisson_ratio``, ``density_kg_m3`` (kg/m³),
        optional ``source``.
    where : str
        Field-path prefix for error messages (e.g. ``"particle"``).
    """
    prefix = f"{where}." if where else ""
    allowed = {"youngs_modulus_Pa", "poisson_ratio", "density_kg_m3", "source", "name"}
    for key in data:
        if key not in allowed:
            raise ParameterError(f"{prefix}{key}", "unknown field")
    values: dict[str, float] = {}
    for key in ("youngs_modulus_Pa", "poisson_ratio", "density_kg_m3"):
        if data.get(key) is None:
            raise ParameterError(f"{prefix}{key}", "field required")
        try:
            values[key] = float(data[key])
        except (TypeError, ValueError):
            raise ParameterError(f"{prefix}{key}", f"must be a number, got {data[key]!r}") from None
    try:
        return Material(name, source=str(data.get("source", "user-defined")), **values)
    except ParameterError as exc:
        raise ParameterError(f"{prefix}{exc.parameter}", _reason(exc)) from None


def roughness_from_dict(name: str, data: dict[str, Any], where: str = "roughness") -> Roughness:
    """Build a :class:`Roughness` from inline fields (the spec's ``roughness`` form)."""
    try:
        spec = RoughnessSpec.model_validate({**data, "preset": None, "name": name})
    except ValidationError as exc:
        raise _from_validation_error(exc, where) from None
    return _inline_roughness(spec, name, where)


# ---------------------------------------------------------------------------
# resolution and validation
# ---------------------------------------------------------------------------


def _reason(exc: ParameterError) -> str:
    msg = exc.message
    head = exc.parameter if exc.index is None else f"{exc.parameter}[{exc.index}]"
    return msg[len(head) + 2 :] if msg.startswith(head + ": ") else msg


def _resolve_material(spec: MaterialSpec, where: str, registry: Registry) -> Material:
    if spec.material is not None:
        try:
            return get_material(spec.material, registry.material_table())
        except UnknownNameError as exc:
            raise ParameterError(f"{where}.material", str(exc)) from None
    data = {
        "youngs_modulus_Pa": spec.youngs_modulus_Pa,
        "poisson_ratio": spec.poisson_ratio,
        "density_kg_m3": spec.density_kg_m3,
    }
    return material_from_dict(spec.name or "inline", data, where)


_ROUGH_FIELDS = ("ra_m", "rq_m", "shape", "coverage", "aspect_ratio", "rms_slope")


def _inline_roughness(spec: RoughnessSpec, name: str, where: str) -> Roughness:
    kwargs: dict[str, Any] = {k: getattr(spec, k) for k in _ROUGH_FIELDS}
    kwargs = {k: v for k, v in kwargs.items() if v is not None}
    return _make_roughness(Roughness, name, kwargs, spec, where)


def _make_roughness(
    base: Any, name: str, kwargs: dict[str, Any], spec: RoughnessSpec, where: str
) -> Roughness:
    try:
        if spec.psd is not None:
            kwargs["psd"] = PowerSpectrum(**spec.psd.model_dump())
        if spec.asperities is not None:
            a = spec.asperities
            kwargs["asperities"] = AsperityStatistics(
                widths_m=tuple(a.widths_m),
                heights_m=None if a.heights_m is None else tuple(a.heights_m),
                number_density_m2=a.number_density_m2,
            )
        if isinstance(base, Roughness):
            return base.with_updates(**kwargs)
        result: Roughness = base(name=name, **kwargs)
        return result
    except ParameterError as exc:
        raise ParameterError(f"{where}.{exc.parameter}", _reason(exc)) from None


def _resolve_roughness(spec: RoughnessSpec, registry: Registry) -> Roughness:
    if spec.preset is None:
        return _inline_roughness(spec, spec.name or "", "roughness")
    try:
        preset = get_roughness(spec.preset, registry.roughness_table())
    except UnknownNameError as exc:
        raise ParameterError("roughness.preset", str(exc)) from None
    overrides: dict[str, Any] = {k: getattr(spec, k) for k in _ROUGH_FIELDS}
    overrides = {k: v for k, v in overrides.items() if v is not None}
    return _make_roughness(preset, preset.name, overrides, spec, "roughness")


def grid_values(grid: GridRange | list[float]) -> np.ndarray:
    """The grid's nodes as a float64 array (log-spaced for a range; ends exact)."""
    if isinstance(grid, GridRange):
        values = np.geomspace(grid.min, grid.max, grid.n)
        values[0], values[-1] = grid.min, grid.max
        return values
    return np.asarray(grid, dtype=np.float64)


def _check_grid(name: str, grid: GridRange | list[float], bounds: tuple[float, float],
                lower_open: bool, limits: SpecLimits) -> np.ndarray:
    lo, hi = bounds
    lo_txt = f"({lo}" if lower_open else f"[{lo}"

    def in_bounds(v: float) -> bool:
        return math.isfinite(v) and (v > lo if lower_open else v >= lo) and v <= hi

    if isinstance(grid, GridRange):
        for key in ("min", "max"):
            v = getattr(grid, key)
            if not in_bounds(v):
                raise ParameterError(f"{name}.{key}", f"must be in {lo_txt}, {hi}], got {v}")
        if not grid.min < grid.max:
            raise ParameterError(f"{name}.min", f"must be < max ({grid.max}), got {grid.min}")
        if not 2 <= grid.n <= limits.max_n:
            raise ParameterError(f"{name}.n", f"must be in [2, {limits.max_n}], got {grid.n}")
    else:
        if not 1 <= len(grid) <= limits.max_n:
            raise ParameterError(
                name, f"must have 1 to {limits.max_n} values, got {len(grid)}"
            )
        for i, v in enumerate(grid):
            if not in_bounds(v):
                raise ParameterError(name, f"must be in {lo_txt}, {hi}], got {v}", i)
            if i and not v > grid[i - 1]:
                raise ParameterError(name, f"must be strictly ascending, got {v}", i)
    return grid_values(grid)


def _loc_to_path(loc: tuple[int | str, ...], prefix: str = "") -> tuple[str, int | None]:
    parts: list[str] = [prefix] if prefix else []
    index: int | None = None
    for item in loc:
        if item in ("range", "list") and parts and parts[-1] in ("velocity_m_s", "radius_m"):
            continue
        if isinstance(item, int):
            index = item
            continue
        parts.append(str(item))
    return ".".join(parts) or "spec", index


def _from_validation_error(exc: ValidationError, prefix: str = "") -> ParameterError:
    errors = exc.errors(include_url=False)
    first = errors[0]
    path, index = _loc_to_path(tuple(first["loc"]), prefix)
    msg = str(first["msg"])
    if first["type"] == "extra_forbidden":
        msg = "unknown field"
    elif first["type"] == "missing":
        msg = "field required"
    elif msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if "input" in first and first["type"] not in ("missing", "extra_forbidden"):
        shown = repr(first["input"])
        if len(shown) <= 60 and "got" not in msg:
            msg = f"{msg}, got {shown}"
    if len(errors) > 1:
        msg = f"{msg} (and {len(errors) - 1} more error(s))"
    return ParameterError(path, msg, index)


def validate_spec(
    data: dict[str, Any] | TableSpec,
    limits: SpecLimits | None = None,
    registry: Registry | None = None,
) -> TableSpec:
    """Validate a table spec document: structure, bounds, names and physics.

    Parameters
    ----------
    data : dict or TableSpec
        The JSON document (parsed) or an already-parsed model.
    limits : SpecLimits, optional
        Bounds (defaults: :class:`SpecLimits`).
    registry : Registry, optional
        User materials and roughness presets for name resolution.

    Returns
    -------
    TableSpec
        The parsed spec.

    Raises
    ------
    ParameterError
        With ``parameter`` the field path (e.g. ``"velocity_m_s.min"``, ``"particle.material"``)
        and a reason.
    """
    lim = limits or SpecLimits()
    reg = registry or Registry()
    if isinstance(data, TableSpec):
        spec = data
    else:
        if not isinstance(data, dict):
            raise ParameterError("spec", f"must be a JSON object, got {type(data).__name__}")
        try:
            spec = TableSpec.model_validate(data)
        except ValidationError as exc:
            raise _from_validation_error(exc) from None
    velocity = _check_grid("velocity_m_s", spec.velocity_m_s, lim.velocity_m_s, True, lim)
    radius = _check_grid("radius_m", spec.radius_m, lim.radius_m, False, lim)
    cells = velocity.size * radius.size
    if cells > lim.max_cells:
        raise ParameterError("radius_m", f"grid has {cells} cells, at most {lim.max_cells}")
    if not 1 <= spec.surfaces <= lim.max_surfaces:
        raise ParameterError(
            "surfaces", f"must be in [1, {lim.max_surfaces}], got {spec.surfaces}"
        )
    if spec.surfaces * cells > lim.max_surface_cells:
        raise ParameterError(
            "surfaces",
            f"surfaces x cells = {spec.surfaces * cells} exceeds {lim.max_surface_cells}; "
            "use fewer surfaces or a coarser grid",
        )
    if not 0 <= spec.seed <= lim.max_seed:
        raise ParameterError("seed", f"must be in [0, {lim.max_seed}], got {spec.seed}")
    particle = _resolve_material(spec.particle, "particle", reg)
    wall = _resolve_material(spec.wall, "wall", reg)
    if particle.rigid or math.isinf(particle.density_kg_m3):
        raise ParameterError("particle", "must be deformable with a finite density")
    if particle.rigid and wall.rigid:
        raise ParameterError("wall", "particle and wall cannot both be rigid")
    if spec.model != "smooth":
        if spec.roughness is None:
            raise ParameterError("roughness", f"required for model {spec.model!r}")
        rough = _resolve_roughness(spec.roughness, reg)
        if spec.model in ("pastewka", "persson") and rough.micro_rms_slope() is None:
            raise ParameterError(
                "roughness.psd",
                f"model {spec.model!r} needs the micro-roughness: give 'psd' or 'rms_slope'",
            )
    else:
        if spec.roughness is not None:
            _resolve_roughness(spec.roughness, reg)  # still reject a broken roughness
    ch = spec.charging
    if ch.reference is not None:
        ref = ch.reference
        if not (math.isfinite(ref.velocity_m_s) and ref.velocity_m_s > 0):
            raise ParameterError("charging.reference.velocity_m_s", "must be finite and > 0")
        if not (math.isfinite(ref.radius_m) and ref.radius_m > 0):
            raise ParameterError("charging.reference.radius_m", "must be finite and > 0")
        if not (math.isfinite(ref.saturation_charge_C) and ref.saturation_charge_C != 0):
            raise ParameterError(
                "charging.reference.saturation_charge_C", "must be finite and non-zero"
            )
    elif ch.charge_density_C_m2 is not None and not (
        math.isfinite(ch.charge_density_C_m2) and ch.charge_density_C_m2 != 0
    ):
        raise ParameterError("charging.charge_density_C_m2", "must be finite and non-zero")
    # the core's own checks (calibration bounds, roughness vs. the smallest radius, ...)
    from core.ensemble import cap_radius_m

    ensemble = spec.to_ensemble_spec(reg)
    if spec.model != "smooth":
        cap_radius_m(ensemble)
    return spec


# ---------------------------------------------------------------------------
# canonical form and identity
# ---------------------------------------------------------------------------


def _num(value: float | None) -> float | None:
    """Canonical float: Python float (JSON repr), ``inf`` → ``None`` (JSON null)."""
    if value is None:
        return None
    v = float(value)
    if math.isinf(v):
        return None
    if v == 0.0:
        return 0.0  # no -0.0
    return v


def _material_dict(m: Material) -> dict[str, Any]:
    return {
        "youngs_modulus_Pa": _num(m.youngs_modulus_Pa),
        "poisson_ratio": _num(m.poisson_ratio),
        "density_kg_m3": _num(m.density_kg_m3),
    }


def _roughness_dict(r: Roughness) -> dict[str, Any]:
    psd = None
    if r.psd is not None:
        psd = {
            "hurst": _num(r.psd.hurst),
            "q_min_m_inv": _num(r.psd.q_min_m_inv),
            "q_max_m_inv": _num(r.psd.q_max_m_inv),
            "micro_q_min_m_inv": _num(r.psd.micro_band_m_inv[0]),
            "micro_q_max_m_inv": _num(r.psd.micro_band_m_inv[1]),
        }
    asp = None
    if r.asperities is not None:
        a = r.asperities
        asp = {
            "widths_m": [_num(w) for w in a.widths_m],
            "heights_m": None if a.heights_m is None else [_num(h) for h in a.heights_m],
            "number_density_m2": _num(a.number_density_m2),
        }
    return {
        "ra_m": _num(r.ra_m),
        "rq_m": _num(r.rq_m),
        "shape": r.shape,
        "coverage": _num(r.coverage),
        "aspect_ratio": _num(r.aspect_ratio),
        "rms_slope": _num(r.rms_slope),
        "psd": psd,
        "asperities": asp,
    }


def normalized_spec(spec: TableSpec, registry: Registry | None = None) -> dict[str, Any]:
    """The canonical, fully resolved spec as plain JSON-able data.

    Materials and roughness are inlined (names dropped: two specs naming different but
    identical materials are the same table), grids expanded to explicit lists, floats as
    Python floats (``inf`` → ``None``). For model ``"smooth"`` the roughness is ``None`` and
    surfaces/seed are 1/0: they do not change a closed-form table.
    """
    reg = registry or Registry()
    rough = None
    if spec.model != "smooth" and spec.roughness is not None:
        rough = _roughness_dict(_resolve_roughness(spec.roughness, reg))
    ch = spec.charging
    charging: dict[str, Any]
    if ch.reference is not None:
        charging = {
            "reference": {
                "velocity_m_s": _num(ch.reference.velocity_m_s),
                "radius_m": _num(ch.reference.radius_m),
                "saturation_charge_C": _num(ch.reference.saturation_charge_C),
            }
        }
    else:
        charging = {"charge_density_C_m2": _num(ch.charge_density_C_m2)}
    return {
        "particle": _material_dict(_resolve_material(spec.particle, "particle", reg)),
        "wall": _material_dict(_resolve_material(spec.wall, "wall", reg)),
        "roughness": rough,
        "model": spec.model,
        "velocity_m_s": [_num(v) for v in grid_values(spec.velocity_m_s)],
        "radius_m": [_num(v) for v in grid_values(spec.radius_m)],
        # a smooth table is closed-form: ensemble size and seed do not change it
        "surfaces": 1 if spec.model == "smooth" else int(spec.surfaces),
        "seed": 0 if spec.model == "smooth" else int(spec.seed),
        "charging": charging,
    }


def normalized_spec_json(spec: TableSpec, registry: Registry | None = None) -> str:
    """Canonical JSON of :func:`normalized_spec`: sorted keys, compact, ``repr`` floats."""
    return json.dumps(
        normalized_spec(spec, registry), sort_keys=True, separators=(",", ":"), allow_nan=False
    )


def spec_labels(spec: TableSpec) -> dict[str, str]:
    """Human-readable names of the particle, wall and roughness (not part of the identity)."""

    def mat(m: MaterialSpec) -> str:
        return m.material or m.name or "inline"

    rough = ""
    if spec.roughness is not None and spec.model != "smooth":
        rough = spec.roughness.preset or spec.roughness.name or "inline"
    return {"particle": mat(spec.particle), "wall": mat(spec.wall), "roughness": rough}


def table_id(spec: TableSpec, registry: Registry | None = None) -> str:
    """Table identity: first 32 hex digits of sha256(normalised spec JSON + model version)."""
    return identity_hash(normalized_spec_json(spec, registry), MODEL_VERSION)


def load_spec_file(text: str, limits: SpecLimits | None = None,
                   registry: Registry | None = None) -> TableSpec:
    """Parse and validate a spec from JSON text (ParameterError on bad JSON or content)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterError("spec", f"not valid JSON: {exc.msg} (line {exc.lineno})") from None
    return validate_spec(data, limits, registry)

