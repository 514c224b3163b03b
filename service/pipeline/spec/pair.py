"""Particle–particle table specs (``"collision": "particle-particle"``, issue 11).

A PP spec names two bodies instead of a particle and a wall::

    {
      "collision": "particle-particle",
      "particle": {"material": "PE"}, "roughness": {"preset": "pe-nascent"},
      "particle_b": {"material": "PE"}, "roughness_b": {"preset": "pe-nascent"},
      "model": "persson",
      "velocity_m_s": {"min": 0.05, "max": 5.0, "n": 40},
      "radius_m": {"min": 2e-4, "max": 1e-3, "n": 8},
      "radius_b_m": {"min": 2e-4, "max": 1e-3, "n": 8},
      "surfaces": 2000, "seed": 0,
      "charging": {"charge_density_C_m2": 0.0}
    }

``roughness_b`` omitted is a smooth b. ``charging`` is σ_ab of the ``pp-condenser`` law
(:class:`roughcharge.core.charging.PairCondenserLaw`; 0 allowed) or a ``pair_reference``
contact. The table's axes are (radius_m, radius_b_m, velocity_m_s), see
:mod:`roughcharge.service.pipeline.tablefile`.
"""

from __future__ import annotations

import math

from roughcharge.core.exceptions import ParameterError
from roughcharge.core.pair_ensemble import PairCharging, PairEnsembleSpec, pair_cap_radius_m
from roughcharge.service.pipeline.spec.registry import (
    Registry,
    resolve_material,
    resolve_roughness,
)
from roughcharge.service.pipeline.spec.schema import TableSpec, grid_values
from roughcharge.service.pipeline.spec.validate import SpecLimits, _check_grid


def to_pair_ensemble_spec(spec: TableSpec, registry: Registry | None = None) -> PairEnsembleSpec:
    """The core's :class:`~roughcharge.core.pair_ensemble.PairEnsembleSpec` of a PP spec."""
    reg = registry or Registry()
    if spec.particle_b is None:
        raise ParameterError("particle_b", "required for collision 'particle-particle'")
    if spec.radius_b_m is None:
        raise ParameterError("radius_b_m", "required for collision 'particle-particle'")
    a = resolve_material(spec.particle, "particle", reg)
    b = resolve_material(spec.particle_b, "particle_b", reg)
    rough_a = rough_b = None
    if spec.model != "smooth":
        if spec.roughness is not None:
            rough_a = resolve_roughness(spec.roughness, reg)
        if spec.roughness_b is not None:
            rough_b = resolve_roughness(spec.roughness_b, reg)
    ch = spec.charging
    if ch.reference is not None:
        raise ParameterError(
            "charging.reference", "particle-particle tables use 'pair_reference' or σ_ab"
        )
    if ch.pair_reference is not None:
        ref = ch.pair_reference
        charging = PairCharging(
            reference_velocity_m_s=ref.velocity_m_s,
            reference_radius_m=ref.radius_m,
            reference_radius_b_m=ref.radius_b_m,
            reference_impact_charge_C=ref.impact_charge_C,
        )
    else:
        charging = PairCharging(charge_density_C_m2=ch.charge_density_C_m2)
    return PairEnsembleSpec(
        particle=a,
        particle_b=b,
        roughness=rough_a,
        roughness_b=rough_b,
        model=spec.model,
        velocity_m_s=tuple(float(v) for v in grid_values(spec.velocity_m_s)),
        radius_m=tuple(float(v) for v in grid_values(spec.radius_m)),
        radius_b_m=tuple(float(v) for v in grid_values(spec.radius_b_m)),
        surfaces=spec.surfaces,
        seed=spec.seed,
        charging=charging,
    )


def validate_pair_spec(spec: TableSpec, lim: SpecLimits, reg: Registry) -> TableSpec:
    """Checks of a particle–particle spec (called by :func:`validate_spec`).

    Raises
    ------
    ParameterError
        Naming the field path.
    """
    if spec.wall is not None:
        raise ParameterError("wall", "not used by collision 'particle-particle' (use particle_b)")
    if spec.particle_b is None:
        raise ParameterError("particle_b", "required for collision 'particle-particle'")
    if spec.radius_b_m is None:
        raise ParameterError("radius_b_m", "required for collision 'particle-particle'")
    velocity = _check_grid("velocity_m_s", spec.velocity_m_s, lim.velocity_m_s, True, lim)
    radius = _check_grid("radius_m", spec.radius_m, lim.radius_m, False, lim)
    radius_b = _check_grid("radius_b_m", spec.radius_b_m, lim.radius_m, False, lim)
    cells = velocity.size * radius.size * radius_b.size
    if cells > lim.max_cells * lim.max_n:
        raise ParameterError(
            "radius_b_m", f"grid has {cells} cells, at most {lim.max_cells * lim.max_n}"
        )
    if not 1 <= spec.surfaces <= lim.max_surfaces:
        raise ParameterError("surfaces", f"must be in [1, {lim.max_surfaces}], got {spec.surfaces}")
    if spec.surfaces * cells > lim.max_surface_cells * 16:
        raise ParameterError(
            "surfaces",
            f"surfaces x cells = {spec.surfaces * cells} exceeds {lim.max_surface_cells * 16}",
        )
    if not 0 <= spec.seed <= lim.max_seed:
        raise ParameterError("seed", f"must be in [0, {lim.max_seed}], got {spec.seed}")
    for where, m in (("particle", spec.particle), ("particle_b", spec.particle_b)):
        mat = resolve_material(m, where, reg)
        if mat.rigid or math.isinf(mat.density_kg_m3):
            raise ParameterError(where, "must be deformable with a finite density")
    if spec.model != "smooth":
        if spec.roughness is None and spec.roughness_b is None:
            raise ParameterError("roughness", f"required for model {spec.model!r}")
        for where, r in (("roughness", spec.roughness), ("roughness_b", spec.roughness_b)):
            if r is not None and spec.model in ("pastewka", "persson"):
                if resolve_roughness(r, reg).micro_rms_slope() is None:
                    raise ParameterError(
                        f"{where}.psd",
                        f"model {spec.model!r} needs the micro-roughness: "
                        "give 'psd' or 'rms_slope'",
                    )
    ch = spec.charging
    if ch.charge_density_C_m2 is not None and not math.isfinite(ch.charge_density_C_m2):
        raise ParameterError("charging.charge_density_C_m2", "must be finite")
    ensemble = to_pair_ensemble_spec(spec, reg)
    if spec.model != "smooth":
        pair_cap_radius_m(ensemble)
    return spec
