"""Particle–particle queries and stored calibrations on the charge route.

Kept apart from :mod:`roughcharge.service.api.routes.charge` (the wall hot path):

- :func:`compute_batch`: answers for any batch on any table: particle–wall with the table's
  condenser law (exactly :func:`~roughcharge.core.interpolation.charge_collisions`) or a stored
  calibration's law, particle–particle with
  :func:`~roughcharge.core.interpolation.charge_pair_collisions`. A calibration only changes
  the charge law's parameters: the table's contact mechanics (real contact areas, their
  quantiles, the mean area ratio) are reused as stored, never recomputed;
- :func:`load_calibration` / :func:`calibration_from_request`: the named calibrations of
  ``/v1/calibrations`` (persisted in the store as JSON documents of kind ``calibrations``).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from fastapi import HTTPException
from fastapi.concurrency import run_in_threadpool
from roughcharge.core import interp_kernels, wire
from roughcharge.core.charging import (
    Calibration,
    CondenserLaw,
    LinearLaw,
    PairCondenserLaw,
    breakdown_limit_C,
    charge_law_from_dict,
)
from roughcharge.core.exceptions import ParameterError, RoughChargeError
from roughcharge.core.interpolation import (
    InterpolationInputError,
    PairTableInterpolator,
    TableInterpolator,
    charge_collisions,
    charge_pair_collisions,
)
from roughcharge.service.api.deps import ServiceState
from roughcharge.service.pipeline.spec.text import printable
from roughcharge.service.pipeline.spec.validate import check_charge_density
from roughcharge.service.pipeline.tablefile import Table

log = logging.getLogger("roughcharge.service")

KIND = "calibrations"
"""Store kind of the calibration documents."""


def is_pair_table(arrays: Any) -> bool:
    """True for a particle–particle table (it has a ``radius_b_m`` axis)."""
    return "radius_b_m" in arrays


def check_kind(arrays: Any, batch: wire.ChargeBatch) -> None:
    """422 when the batch's collision kind is not the table's."""
    pair = is_pair_table(arrays)
    if pair and batch.collision != "particle-particle":
        raise ParameterError(
            "radius_b_m",
            "this table is particle-particle: give radius_b_m (binary: RCQ2 with collision 1)",
        )
    if not pair and batch.collision == "particle-particle":
        raise ParameterError("radius_b_m", "this table is particle-wall: radius_b_m not allowed")
    if not pair and batch.charge_b_C is not None:
        raise ParameterError("charge_b_C", "this table is particle-wall")


def _scaled_saturation(arrays: Any, sigma: float) -> np.ndarray:
    """q_∞ of the table for another σ (C): q_∞ ∝ σ per cell, then capped at air breakdown.

    Exact where the table's q_∞ was not breakdown-limited (``breakdown_limited_fraction``
    0, the usual case); where it was, the stored mean is of clipped values and the scaled
    value is an approximation.
    """
    sat = np.asarray(arrays["saturation_charge_C_mean"], dtype=np.float64)
    table_sigma = float(np.asarray(arrays["charge_density_C_m2"]).reshape(-1)[0])
    radius = np.asarray(arrays["radius_m"], dtype=np.float64)[:, None]
    cap = breakdown_limit_C(radius)
    return np.asarray(np.clip(sat * (sigma / table_sigma), -cap, cap))


def compute_batch(
    arrays: Any,
    batch: wire.ChargeBatch,
    calibration: Calibration | None = None,
    out: dict[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Answers of a batch on a table's arrays, with the table's law or a stored calibration.

    ``out`` (particle–particle only): preallocated answer arrays, e.g. the views of
    :func:`roughcharge.core.wire.response2_buffer`, filled in place.

    Raises
    ------
    ParameterError
        Invalid collisions (field and index named) or a calibration for the other collision
        kind.
    """
    check_kind(arrays, batch)
    law = None if calibration is None else calibration.law
    try:
        if is_pair_table(arrays):
            sigma = None
            assert batch.radius_b_m is not None  # check_kind: a PP batch
            if law is not None:
                if not isinstance(law, PairCondenserLaw):
                    raise ParameterError(
                        "calibration", f"law {law.name!r} is for particle-wall tables"
                    )
                sigma = law.charge_density_C_m2
            return charge_pair_collisions(
                arrays,
                normal_velocity_m_s=batch.normal_velocity_m_s,
                radius_m=batch.radius_m,
                radius_b_m=batch.radius_b_m,
                charge_C=batch.charge_C,
                charge_b_C=batch.charge_b_C,
                mode=batch.mode,
                seed=batch.seed,
                charge_density_C_m2=sigma,
                out=out,
                kernels=interp_kernels.get(),
            )
        if isinstance(law, PairCondenserLaw):
            raise ParameterError(
                "calibration", "law 'pp-condenser' is for particle-particle tables"
            )
        table: Any = arrays
        if isinstance(law, CondenserLaw):
            table = dict(arrays)
            table["charge_density_C_m2"] = np.asarray(law.charge_density_C_m2)
            table["saturation_charge_C_mean"] = _scaled_saturation(arrays, law.charge_density_C_m2)
        out = charge_collisions(
            table,
            normal_velocity_m_s=batch.normal_velocity_m_s,
            radius_m=batch.radius_m,
            charge_C=batch.charge_C if isinstance(law, CondenserLaw | None) else None,
            mode=batch.mode,
            seed=batch.seed,
            kernels=interp_kernels.get(),
        )
    except InterpolationInputError as exc:
        message = exc.message.split(": ", 1)[-1]
        raise ParameterError(exc.field, message, exc.index) from None
    if isinstance(law, LinearLaw):
        q = np.zeros(batch.n) if batch.charge_C is None else np.asarray(batch.charge_C)
        dq = law.transfer(out["real_contact_area_m2"], q, batch.radius_m)
        out = {
            "delta_charge_C": dq,
            "real_contact_area_m2": out["real_contact_area_m2"],
            "charge_after_C": q + dq,
        }
    return out


def result_keys(batch: wire.ChargeBatch) -> tuple[str, ...]:
    """The answer arrays of a batch's collision kind."""
    return wire.PAIR_RESULT_KEYS if batch.collision == "particle-particle" else wire.RESULT_KEYS


# ---------------------------------------------------------------------------------------
# calibrations
# ---------------------------------------------------------------------------------------


MAX_TEMPERATURE_K = 1000.0
"""Highest accepted calibration temperature (K): far above where any polymer particle melts."""
MAX_ABS_BETA = 100.0
"""Largest accepted |β| of the ``linear`` law: measured values are of order 0.1 to 1
(Jantač & Grosshans 2026); |β| > 2 already makes repeated impacts diverge in one step."""
REFERENCE_FIELDS = {
    "condenser": ("velocity_m_s", "radius_m", "saturation_charge_C"),
    "linear": (
        "velocity_m_s",
        "radius_m",
        "uncharged_impact_charge_C",
        "charge_C",
        "impact_charge_C",
    ),
    "pp-condenser": ("velocity_m_s", "radius_m", "radius_b_m", "impact_charge_C"),
}
"""The fields of each law's reference experiment(s) (``POST /v1/calibrations``)."""


def check_law(law: Any, where: str = "parameters") -> Any:
    """The one validation of a charge law's parameters, shared by the direct and the fitted
    (reference) forms of ``POST /v1/calibrations``, stored documents and table specs (whose σ
    follows the same rule,
    :func:`~roughcharge.service.pipeline.spec.validate.check_charge_density`).

    Raises
    ------
    ParameterError
        Naming ``where.charge_density_C_m2`` or ``where.beta``.
    """
    check_charge_density(
        f"{where}.charge_density_C_m2",
        law.charge_density_C_m2,
        allow_zero=isinstance(law, PairCondenserLaw),
    )
    if isinstance(law, LinearLaw) and not abs(law.beta) <= MAX_ABS_BETA:
        raise ParameterError(f"{where}.beta", f"must be finite with |β| <= {MAX_ABS_BETA}")
    return law


def _conditions(cond: Any) -> tuple[float | None, float | None, str]:
    if not isinstance(cond, dict):
        raise ParameterError("conditions", "must be an object")
    extra = set(cond) - {"relative_humidity", "temperature_K", "source"}
    if extra:
        raise ParameterError(f"conditions.{sorted(extra)[0]}", "not a field of conditions")
    rh, t = cond.get("relative_humidity"), cond.get("temperature_K")
    if rh is not None:
        rh = _number("conditions.relative_humidity", rh)
    if t is not None:
        t = _positive("conditions.temperature_K", t)
        if t > MAX_TEMPERATURE_K:
            raise ParameterError("conditions.temperature_K", f"must be <= {MAX_TEMPERATURE_K} K")
    source = cond.get("source") or ""
    if not isinstance(source, str):
        raise ParameterError("conditions.source", "must be a string")
    return rh, t, source


def calibration_from_doc(doc: Any) -> Calibration:
    """A :class:`~roughcharge.core.charging.Calibration` from its document (posted or stored),
    validated: strict numbers, no unknown keys, :func:`check_law`.

    Raises
    ------
    ParameterError
        Naming the bad field.
    """
    if not isinstance(doc, dict):
        raise ParameterError("calibration", "must be a JSON object")
    for key in ("name", "law"):
        if not isinstance(doc.get(key), str):
            raise ParameterError(key, "required (a string)")
    params = doc.get("parameters")
    if not isinstance(params, dict):
        raise ParameterError("parameters", "required (an object)")
    rh, t, source = _conditions(doc.get("conditions") or {})
    return Calibration(
        name=doc["name"],
        law=check_law(charge_law_from_dict(doc["law"], dict(params))),
        relative_humidity=rh,
        temperature_K=t,
        source=source,
    )


def read_calibration(store: Any, name: str) -> Calibration | None:
    """The stored calibration ``name``, or None when none is stored or its document no longer
    validates (written by another version, damaged): such a document is skipped with a
    warning, as the materials and roughness presets are."""
    try:
        doc = store.get_json(KIND, name)
    except (OSError, ValueError) as exc:
        log.warning("skipping stored calibration %r: %s", name, exc)
        return None
    if doc is None:
        return None
    try:
        return calibration_from_doc(doc)
    except (RoughChargeError, TypeError, ValueError, KeyError) as exc:
        log.warning("skipping stored calibration %r: %s", name, exc)
        return None


def load_calibration(store: Any, name: str) -> Calibration:
    """The stored calibration ``name``.

    Raises
    ------
    ParameterError
        (field ``calibration``) when no valid calibration of that name is stored.
    """
    cal = read_calibration(store, name) if isinstance(name, str) else None
    if cal is None:
        raise ParameterError("calibration", f"unknown calibration {name!r}")
    return cal


def _positive(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(where, "must be a number")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(where, f"must be finite and > 0, got {value!r}")
    return v


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(where, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(where, "must be finite")
    return v


def _table_area(arrays: Any, ref: dict[str, Any], pair: bool) -> float:
    """Ensemble-mean real contact area (m²) of a stored table at the reference conditions."""
    u = _positive("reference.velocity_m_s", ref.get("velocity_m_s"))
    r = _positive("reference.radius_m", ref.get("radius_m"))
    if pair:
        rb = _positive("reference.radius_b_m", ref.get("radius_b_m"))
        interp = PairTableInterpolator(
            arrays["radius_m"],
            arrays["radius_b_m"],
            arrays["velocity_m_s"],
            {"A": arrays["real_contact_area_m2_mean"]},
            out_of_range="error",
        )
        return float(interp(r, rb, u)["A"])
    interp2 = TableInterpolator(
        arrays["radius_m"],
        arrays["velocity_m_s"],
        {"A": arrays["real_contact_area_m2_mean"]},
        out_of_range="error",
    )
    return float(interp2(r, u)["A"])


PARAMETER_KEYS: dict[str, tuple[str, ...]] = {
    "condenser": ("charge_density_C_m2",),
    "linear": ("charge_density_C_m2", "beta"),
    "pp-condenser": ("charge_density_C_m2",),
}
"""The ``parameters`` of each law (:func:`roughcharge.core.charging.charge_law_from_dict`)."""

REFERENCE_KEYS: dict[str, tuple[str, ...]] = {
    "condenser": ("velocity_m_s", "radius_m", "saturation_charge_C"),
    "linear": (
        "velocity_m_s",
        "radius_m",
        "uncharged_impact_charge_C",
        "charge_C",
        "impact_charge_C",
    ),
    "pp-condenser": ("velocity_m_s", "radius_m", "radius_b_m", "impact_charge_C"),
}
"""The ``reference`` keys of each law (:func:`calibrate_law`)."""


def check_calibration_keys(
    law: str, *, parameters: dict[str, Any] | None, reference: dict[str, Any] | None
) -> None:
    """One 422 naming every missing and every unknown key of ``parameters`` / ``reference``.

    Raises
    ------
    fastapi.HTTPException
        422 with ``detail`` (all problems in one line), ``field`` (the first key at fault, e.g.
        ``reference.radius_m``)
        and ``errors`` (one entry per key: ``loc``, ``msg``, ``type``).
    """
    errors: list[dict[str, Any]] = []
    parts: list[str] = []
    for block, given, table in (
        ("parameters", parameters, PARAMETER_KEYS),
        ("reference", reference, REFERENCE_KEYS),
    ):
        if given is None or law not in table:
            continue
        wanted = table[law]
        missing = [k for k in wanted if k not in given]
        unknown = sorted(k for k in given if k not in wanted)
        errors += [
            {"loc": [block, k], "msg": f"required by law {law!r}", "type": "missing"}
            for k in missing
        ]
        errors += [
            {"loc": [block, k], "msg": f"not a key of law {law!r}", "type": "extra_forbidden"}
            for k in unknown
        ]
        if missing:
            parts.append(f"{block} lacks {', '.join(missing)}")
        if unknown:
            parts.append(f"{block} has unknown {', '.join(unknown)}")
        if missing or unknown:
            parts[-1] += f" (law {law!r} takes {block} {', '.join(wanted)})"
    if errors:
        raise HTTPException(
            422,
            detail={
                "detail": "; ".join(parts),
                "field": ".".join(errors[0]["loc"]),
                "errors": errors,
            },
        )


def calibrate_law(law_name: str, reference: dict[str, Any], arrays: Any) -> Any:
    """A law calibrated from reference experiments against a stored table's contact mechanics.

    ``condenser``: ``{velocity_m_s, radius_m, saturation_charge_C}`` (paper §3.1, one
    experiment); ``linear``: ``{velocity_m_s, radius_m, uncharged_impact_charge_C, charge_C,
    impact_charge_C}`` (two impacts); ``pp-condenser``: ``{velocity_m_s, radius_m, radius_b_m,
    impact_charge_C}`` (one uncharged contact). The table supplies ⟨A_r⟩ (and for the
    condenser the mean A_r/A_app) at the reference by interpolation: nothing is re-solved.

    Raises
    ------
    ParameterError
        Naming the missing or bad reference field, or a reference outside the table grid.
    """
    pair = is_pair_table(arrays)
    known = REFERENCE_FIELDS.get(law_name, ())
    for key in reference:
        if key not in known:
            raise ParameterError(f"reference.{printable(str(key))}", f"not a field of {law_name!r}")
    return check_law(_calibrate_law(law_name, reference, arrays, pair), "reference")


def _calibrate_law(law_name: str, reference: dict[str, Any], arrays: Any, pair: bool) -> Any:
    if (law_name == "pp-condenser") != pair:
        kind = "particle-particle" if pair else "particle-wall"
        raise ParameterError("table_id", f"law {law_name!r} does not apply to a {kind} table")
    try:
        if law_name == "pp-condenser":
            area = _table_area(arrays, reference, True)
            return PairCondenserLaw.calibrate(
                _number("reference.impact_charge_C", reference.get("impact_charge_C")), area
            )
        if law_name == "linear":
            area = _table_area(arrays, reference, False)
            return LinearLaw.calibrate(
                area,
                _number(
                    "reference.uncharged_impact_charge_C",
                    reference.get("uncharged_impact_charge_C"),
                ),
                _number("reference.charge_C", reference.get("charge_C")),
                _number("reference.impact_charge_C", reference.get("impact_charge_C")),
            )
        if law_name == "condenser":
            u = _positive("reference.velocity_m_s", reference.get("velocity_m_s"))
            r = _positive("reference.radius_m", reference.get("radius_m"))
            q = _number("reference.saturation_charge_C", reference.get("saturation_charge_C"))
            sigma = float(np.asarray(arrays["charge_density_C_m2"]).reshape(-1)[0])
            radius = np.asarray(arrays["radius_m"], dtype=np.float64)
            ratio = np.asarray(arrays["saturation_charge_C_mean"]) / (
                sigma * 4.0 * math.pi * radius[:, None] ** 2
            )
            interp = TableInterpolator(
                radius, arrays["velocity_m_s"], {"ratio": ratio}, out_of_range="error"
            )
            return CondenserLaw.calibrate(q, r, float(interp(r, u)["ratio"]))
    except InterpolationInputError as exc:
        raise ParameterError(f"reference.{exc.field}", exc.message.split(": ", 1)[-1]) from None
    raise ParameterError("law", f"unknown law {law_name!r}")


def check_finite(out: dict[str, np.ndarray], batch: wire.ChargeBatch) -> None:
    """422 when an answer overflows (a charge far beyond physical ones), naming the collision."""
    for key in result_keys(batch):
        finite = np.isfinite(out[key])
        if not finite.all():
            i = int(np.argmin(finite))
            field = "charge_C" if batch.charge_C is not None else "normal_velocity_m_s"
            raise ParameterError(field, f"the charge rule overflows ({key} is not finite)", i)


async def answer_batch(
    state: ServiceState,
    table: Table,
    batch: wire.ChargeBatch,
    calibration: str | None,
    out: dict[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """:func:`compute_batch` on a loaded table (in a worker thread when large), counted in the
    metrics. ``calibration`` names a stored calibration (None: the table's own law); ``out`` as
    for :func:`compute_batch`."""
    cal = None if calibration is None else load_calibration(state.store, calibration)
    arrays = state.prepared_table(table)
    if not is_pair_table(arrays):
        out = None
    if batch.n > 20_000:
        out = await run_in_threadpool(compute_batch, arrays, batch, cal, out)
    else:
        out = compute_batch(arrays, batch, cal, out)
    check_finite(out, batch)
    state.metrics.collisions_answered(batch.mode, batch.n)
    return out


EXTENDED_FIELDS = ("calibration", "radius_b_m", "charge_b_C")
"""JSON fields that route a query to :func:`answer_batch` (with a particle–particle table)."""
