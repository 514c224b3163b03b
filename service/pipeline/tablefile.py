"""The canonical table file (``.npz``) and its exports (JSON, CSV, OpenFOAM).

A table is a set of arrays over (radius, velocity) produced by
:func:`roughcharge.core.ensemble.build_ensemble`, plus its normalised spec, identity, versions and a
checksum. The ``.npz`` is written deterministically (fixed member order, fixed zip
timestamps, no compression, ``.npy`` format 1.0), so the same spec and seed give a
byte-identical file. Every read verifies the checksum (:class:`TableCorruptError`).

Axes: axis 0 of every 2-D array is the particle (outer, mean-surface) radius ``radius_m``
(m), axis 1 the normal impact velocity ``velocity_m_s`` (m/s). In the OpenFOAM export
**x = radius_m** (outer list) and **y = normal impact velocity** (inner lists).

Particle–particle tables (spec ``"collision": "particle-particle"``) have one more
axis, ``radius_b_m`` (m, particle b's radius), and their fields are plain C-ordered float64
arrays of shape (A, B, V) = (len(radius_m), len(radius_b_m), len(velocity_m_s)): element
[i, j, k] is the ensemble statistic for a of radius radius_m[i] meeting b of radius
radius_b_m[j] at normal relative velocity velocity_m_s[k]. ``real_contact_area_m2_quantiles``
is (A, B, V, Q); ``reduced_radius_m`` and ``reduced_mass_kg`` are (A, B); scalars
``charge_density_C_m2`` (σ_ab of the pp-condenser law) and ``effective_modulus_Pa``. The
field list is :func:`roughcharge.core.pair_ensemble.reduce_pair_batches`; the interpolation is
:class:`roughcharge.core.interpolation.PairTableInterpolator` (trilinear in the logarithms).
A table is particle–particle exactly when it has a ``radius_b_m`` array. They are exported as
``.npz``, JSON and ``rctable`` (:mod:`roughcharge.service.pipeline.rctable`, collision kind 1);
CSV and OpenFOAM exports are wall-only (OpenFOAM has no per-pair hook).
"""

from __future__ import annotations

import csv
import gzip
import hashlib
import io
import json
import math
import re
import tarfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from roughcharge.core.exceptions import ParameterError, RoughChargeError
from roughcharge.core.interpolation import InterpolationInputError, check_axis

__all__ = [
    "FORMAT_VERSION",
    "Table",
    "TableCorruptError",
    "check_table_axes",
    "check_wall_table",
    "compute_checksum",
    "export_csv",
    "export_json",
    "export_openfoam",
    "export_openfoam_archive",
    "identity_hash",
    "make_table",
    "parse_csv",
    "parse_openfoam_table",
    "table_from_json",
    "table_from_npz_bytes",
    "table_to_npz_bytes",
    "unit_of",
]

FORMAT_VERSION = "1"
"""Version of the table file layout (part of ``versions``)."""

META_KEYS = ("spec_json", "table_id", "versions_json", "labels_json", "checksum")
"""Non-data members of the ``.npz`` (0-d unicode arrays)."""

REQUIRED_ARRAYS = ("radius_m", "velocity_m_s")

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class TableCorruptError(RoughChargeError):
    """A table file cannot be read or fails its checksum; it must not be served."""


def identity_hash(spec_json: str, model_version: str) -> str:
    """Table identity: first 32 hex digits of sha256(normalised spec JSON + model version)."""
    payload = spec_json + "\nmodel_version=" + model_version
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()[:32]


def _canonical_array(value: Any) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind == "O":
        raise TypeError("object arrays cannot be stored in a table")
    if arr.dtype.byteorder == ">":
        arr = arr.astype(arr.dtype.newbyteorder("<"))
    # not np.ascontiguousarray: it turns 0-d arrays into shape (1,)
    return arr if arr.flags.c_contiguous else np.array(arr, order="C")


def _meta_json(obj: Mapping[str, Any]) -> str:
    return json.dumps(dict(obj), sort_keys=True, separators=(",", ":"))


def compute_checksum(arrays: Mapping[str, Any], meta: Mapping[str, str] | None = None) -> str:
    """sha256 (hex) over the data arrays in sorted key order, then the metadata strings.

    Each array contributes its name, dtype, shape and little-endian C-order bytes, so any
    change in data, layout or metadata changes the checksum.

    Parameters
    ----------
    arrays : mapping of str to array_like
        The data arrays (not the metadata).
    meta : mapping of str to str, optional
        ``spec_json``, ``table_id``, ``versions_json``, ``labels_json``.
    """
    h = hashlib.sha256()
    for key in sorted(arrays):
        arr = _canonical_array(arrays[key])
        h.update(f"{key}\0{arr.dtype.str}\0{arr.shape}\0".encode())
        h.update(arr.tobytes())
    for key in sorted(meta or {}):
        h.update(f"meta:{key}\0".encode())
        h.update((meta or {})[key].encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


TABLE_AXES = ("radius_m", "radius_b_m", "velocity_m_s")
"""Names of the grid axes a table file may hold (``radius_b_m``: particle–particle only)."""


def check_table_axes(arrays: Mapping[str, Any], where: str) -> None:
    """Refuse a table whose axes the interpolator cannot use (equal log nodes, ...).

    Raises
    ------
    TableCorruptError
        Naming ``where``, the axis and the first offending node.
    """
    for key in TABLE_AXES:
        if key in arrays:
            try:
                check_axis(key, np.asarray(arrays[key]).reshape(-1))
            except InterpolationInputError as exc:
                raise TableCorruptError(f"{where}: axis {exc.message}") from None


@dataclass(frozen=True, eq=False)
class Table:
    """One lookup table: arrays over (radius, velocity) plus identity and provenance.

    Attributes
    ----------
    arrays : dict of str to ndarray
        Data arrays (contract names, SI units in the names).
    spec_json : str
        Normalised spec (:func:`roughcharge.service.pipeline.spec.normalized_spec_json`).
    table_id : str
        Identity (hash of spec and model version).
    versions : dict of str to str
        ``model_version``, ``format_version``, ``roughcharge``.
    checksum : str
        :func:`compute_checksum` of arrays and metadata.
    labels : dict of str to str
        Human-readable names of particle, wall, roughness (not part of the identity).
    """

    arrays: Mapping[str, np.ndarray]
    spec_json: str
    table_id: str
    versions: Mapping[str, str]
    checksum: str
    labels: Mapping[str, str] = field(default_factory=dict)

    @property
    def radius_m(self) -> np.ndarray:
        """Particle radii (m), axis 0."""
        return self.arrays["radius_m"]

    @property
    def velocity_m_s(self) -> np.ndarray:
        """Normal impact velocities (m/s), axis 1."""
        return self.arrays["velocity_m_s"]

    @property
    def spec(self) -> dict[str, Any]:
        """The normalised spec as a dict."""
        out: dict[str, Any] = json.loads(self.spec_json)
        return out

    def meta(self) -> dict[str, str]:
        """Metadata strings covered by the checksum."""
        return {
            "spec_json": self.spec_json,
            "table_id": self.table_id,
            "versions_json": _meta_json(self.versions),
            "labels_json": _meta_json(self.labels),
        }

    @property
    def collision(self) -> str:
        """``"particle-particle"`` for a table with a ``radius_b_m`` axis, else
        ``"particle-wall"``."""
        return "particle-particle" if "radius_b_m" in self.arrays else "particle-wall"

    def grid_fields(self) -> list[str]:
        """Names of the (R, V) arrays (particle–particle: (A, B, V)), sorted."""
        shape: tuple[int, ...] = (self.radius_m.size, self.velocity_m_s.size)
        if self.collision == "particle-particle":
            shape = (self.radius_m.size, np.size(self.arrays["radius_b_m"]), self.velocity_m_s.size)
        return sorted(k for k, v in self.arrays.items() if np.shape(v) == shape)

    def verify(self) -> None:
        """Raise :class:`TableCorruptError` unless the checksum matches and every axis is one
        the interpolator accepts (:func:`roughcharge.core.interpolation.check_axis`: finite,
        positive, strictly ascending logarithms)."""
        actual = compute_checksum(self.arrays, self.meta())
        if actual != self.checksum:
            raise TableCorruptError(
                f"table {self.table_id}: checksum mismatch (stored {self.checksum[:12]}…, "
                f"data {actual[:12]}…)"
            )
        check_table_axes(self.arrays, f"table {self.table_id}")

    def summary(self) -> dict[str, Any]:
        """A JSON-able overview: identity, axes, per-quantity ranges, achieved roughness."""
        r, u = self.radius_m, self.velocity_m_s
        quantities: dict[str, Any] = {}
        for key in self.grid_fields():
            v = np.asarray(self.arrays[key], dtype=float)
            finite = v[np.isfinite(v)]
            quantities[key] = {
                "unit": unit_of(key),
                "min": float(finite.min()) if finite.size else None,
                "max": float(finite.max()) if finite.size else None,
            }
        spec = self.spec
        out: dict[str, Any] = {
            "table_id": self.table_id,
            "checksum": self.checksum,
            "versions": dict(self.versions),
            "labels": dict(self.labels),
            "model": spec.get("model"),
            "surfaces": spec.get("surfaces"),
            "seed": spec.get("seed"),
            "axes": {
                "radius_m": {"min": float(r[0]), "max": float(r[-1]), "n": int(r.size)},
                "velocity_m_s": {"min": float(u[0]), "max": float(u[-1]), "n": int(u.size)},
                "layout": "arrays are (radius, velocity); OpenFOAM x = radius_m, y = velocity",
            },
            "quantities": quantities,
        }
        if self.collision == "particle-particle":
            rb = np.asarray(self.arrays["radius_b_m"], dtype=float)
            out["collision"] = "particle-particle"
            out["axes"]["radius_b_m"] = {
                "min": float(rb[0]),
                "max": float(rb[-1]),
                "n": int(rb.size),
            }
            out["axes"]["layout"] = "arrays are (radius_m, radius_b_m, velocity)"
        if "charge_density_C_m2" in self.arrays:
            out["charge_density_C_m2"] = float(np.asarray(self.arrays["charge_density_C_m2"]))
        if "beyond_hertz_load_fraction_mean" in self.arrays:
            out["validity"] = validity_summary(self.arrays["beyond_hertz_load_fraction_mean"])
        for key in ("achieved_ra_m", "achieved_rq_m"):
            if key in self.arrays and np.size(self.arrays[key]):
                a = np.asarray(self.arrays[key], dtype=float)
                out[key] = {"mean": float(a.mean()), "std": float(a.std()), "n": int(a.size)}
        return out


VALIDITY_WARN_FRACTION = 0.5
"""Cells where more than this fraction of the load is beyond the Hertz range are listed."""


def validity_summary(fraction: Any) -> dict[str, Any]:
    """Where a table leaves the Hertz range: from ``beyond_hertz_load_fraction_mean`` (R, V).

    Returns the largest fraction, the number of cells above :data:`VALIDITY_WARN_FRACTION`
    and the criterion (δ/r_tip > :data:`roughcharge.core.contact.HERTZ_RANGE_LIMIT` or δ > a;
    docs/model.md §3).
    """
    from roughcharge.core.contact import HERTZ_RANGE_LIMIT

    f = np.asarray(fraction, dtype=float)
    return {
        "beyond_hertz_load_fraction_max": float(np.max(f)) if f.size else 0.0,
        "cells_beyond_half_load": int(np.sum(f > VALIDITY_WARN_FRACTION)),
        "cells": int(f.size),
        "criterion": f"asperity delta/r_tip > {HERTZ_RANGE_LIMIT} or delta > height",
    }


def make_table(
    arrays: Mapping[str, Any],
    spec_json: str,
    table_id: str,
    versions: Mapping[str, str],
    labels: Mapping[str, str] | None = None,
) -> Table:
    """Assemble a :class:`Table`, canonicalising the arrays and computing the checksum.

    Raises
    ------
    ValueError
        If ``radius_m`` / ``velocity_m_s`` are missing or a key collides with metadata.
    """
    for key in REQUIRED_ARRAYS:
        if key not in arrays:
            raise ValueError(f"table arrays need {key!r}")
    for key in arrays:
        if key in META_KEYS:
            raise ValueError(f"array name {key!r} is reserved for metadata")
    data = {k: _canonical_array(v) for k, v in sorted(arrays.items())}
    for v in data.values():
        v.setflags(write=False)
    table = Table(data, spec_json, table_id, dict(versions), "", dict(labels or {}))
    checksum = compute_checksum(data, table.meta())
    return Table(data, spec_json, table_id, dict(versions), checksum, dict(labels or {}))


# ---------------------------------------------------------------------------
# .npz
# ---------------------------------------------------------------------------


def _zipinfo(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_STORED
    info.create_system = 3
    info.external_attr = 0o644 << 16
    return info


def table_to_npz_bytes(table: Table) -> bytes:
    """Deterministic ``.npz`` bytes: data arrays (sorted), then metadata, then checksum.

    Loadable with ``numpy.load`` (``allow_pickle=False``).
    """
    members: list[tuple[str, np.ndarray]] = [
        (k, _canonical_array(table.arrays[k])) for k in sorted(table.arrays)
    ]
    for key, text in table.meta().items():
        members.append((key, np.array(text)))
    members.append(("checksum", np.array(table.checksum)))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for key, arr in members:
            member = io.BytesIO()
            np.lib.format.write_array(member, arr, version=(1, 0), allow_pickle=False)
            zf.writestr(_zipinfo(f"{key}.npy"), member.getvalue())
    return buf.getvalue()


def _str_member(members: dict[str, np.ndarray], key: str) -> str:
    if key not in members:
        raise TableCorruptError(f"table file lacks {key!r}")
    arr = members[key]
    if arr.shape != () or arr.dtype.kind != "U":
        raise TableCorruptError(f"table member {key!r} is not a string")
    return str(arr[()])


def table_from_npz_bytes(data: bytes) -> Table:
    """Parse ``.npz`` bytes and verify the checksum (and that the id matches the spec).

    Raises
    ------
    TableCorruptError
        On any unreadable member, a missing key, or a checksum mismatch.
    """
    members: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            for name in zf.namelist():
                if not name.endswith(".npy"):
                    raise TableCorruptError(f"unexpected member {name!r} in table file")
                with zf.open(name) as fh:
                    members[name[:-4]] = np.lib.format.read_array(fh, allow_pickle=False)
    except TableCorruptError:
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError, TypeError) as exc:
        raise TableCorruptError(f"unreadable table file: {exc}") from None
    meta = {key: _str_member(members, key) for key in META_KEYS}
    try:
        versions = json.loads(meta["versions_json"])
        labels = json.loads(meta["labels_json"])
        json.loads(meta["spec_json"])
    except json.JSONDecodeError as exc:
        raise TableCorruptError(f"table metadata is not JSON: {exc}") from None
    arrays = {k: v for k, v in members.items() if k not in META_KEYS}
    for key in REQUIRED_ARRAYS:
        if key not in arrays:
            raise TableCorruptError(f"table file lacks {key!r}")
    for v in arrays.values():
        v.setflags(write=False)
    table = Table(arrays, meta["spec_json"], meta["table_id"], versions, meta["checksum"], labels)
    table.verify()
    model_version = versions.get("model_version")
    if model_version is not None:
        expected = identity_hash(table.spec_json, str(model_version))
        if expected != table.table_id:
            raise TableCorruptError(
                f"table id {table.table_id} does not match its spec (expected {expected})"
            )
    return table


# ---------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------


def _json_value(x: float) -> float | str:
    if math.isfinite(x):
        return x
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


def _to_nested(arr: np.ndarray) -> Any:
    if arr.dtype.kind == "U":
        return arr.tolist()
    if arr.dtype.kind in "biu":
        return arr.tolist()
    flat = [_json_value(float(x)) for x in arr.reshape(-1)]
    if arr.ndim == 0:
        return flat[0]
    out: Any = flat
    for dim in reversed(arr.shape[1:]):
        out = [out[i : i + dim] for i in range(0, len(out), dim)]
    return out


def export_json(table: Table) -> bytes:
    """The whole table as JSON (UTF-8).

    Layout: ``{"format", "table_id", "checksum", "versions", "labels", "spec", "axes",
    "arrays": {name: {"dtype", "shape", "unit", "data"}}}``; 2-D ``data`` is a list over
    radius of lists over velocity. Non-finite numbers are the strings ``"nan"``, ``"inf"``,
    ``"-inf"``. :func:`table_from_json` reads it back exactly (same checksum).
    """
    arrays = {
        key: {
            "dtype": table.arrays[key].dtype.str,
            "shape": list(table.arrays[key].shape),
            "unit": unit_of(key),
            "data": _to_nested(np.asarray(table.arrays[key])),
        }
        for key in sorted(table.arrays)
    }
    doc = {
        "format": "roughcharge-table",
        "format_version": FORMAT_VERSION,
        "table_id": table.table_id,
        "checksum": table.checksum,
        "versions": dict(table.versions),
        "labels": dict(table.labels),
        "spec": table.spec,
        "axes": {"axis0": "radius_m", "axis1": "velocity_m_s"},
        "arrays": arrays,
    }
    return json.dumps(doc, sort_keys=True, indent=1, allow_nan=False).encode("utf-8")


def _from_json_value(x: Any) -> Any:
    if isinstance(x, list):
        return [_from_json_value(v) for v in x]
    if isinstance(x, str) and x in ("nan", "inf", "-inf"):
        return float(x)
    return x


def table_from_json(data: bytes | str) -> Table:
    """Read :func:`export_json` output back into a verified :class:`Table`.

    Raises
    ------
    TableCorruptError
        If the document is malformed or its checksum does not match.
    """
    try:
        doc = json.loads(data)
        arrays = {
            key: np.array(_from_json_value(entry["data"]), dtype=np.dtype(entry["dtype"])).reshape(
                tuple(entry["shape"])
            )
            for key, entry in doc["arrays"].items()
        }
        spec_json = json.dumps(doc["spec"], sort_keys=True, separators=(",", ":"))
        table = Table(
            arrays, spec_json, doc["table_id"], doc["versions"], doc["checksum"], doc["labels"]
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise TableCorruptError(f"malformed table JSON: {exc}") from None
    table.verify()
    return table


# ---------------------------------------------------------------------------
# CSV (long form)
# ---------------------------------------------------------------------------


def check_wall_table(table: Table, fmt: str) -> None:
    """Refuse a wall-only export of a particle–particle table (naming the format)."""
    if table.collision == "particle-particle":
        raise ParameterError(
            "format", f"{fmt!r} export is for particle-wall tables; use npz or json"
        )


def export_csv(table: Table) -> bytes:
    """Long-form CSV: one row per (radius, velocity) cell.

    Columns: ``radius_m``, ``velocity_m_s``, then every (R, V) quantity in sorted order
    (SI units as in the names). Floats are written with ``repr`` (exact round trip).
    Per-surface arrays and the quantile cube are not included (use JSON or ``.npz``).
    """
    check_wall_table(table, "csv")
    names = table.grid_fields()
    r, u = table.radius_m, table.velocity_m_s
    columns = [np.asarray(table.arrays[k], dtype=float) for k in names]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["radius_m", "velocity_m_s", *names])
    for i in range(r.size):
        for j in range(u.size):
            writer.writerow(
                [repr(float(r[i])), repr(float(u[j]))] + [repr(float(c[i, j])) for c in columns]
            )
    return out.getvalue().encode("utf-8")


def parse_csv(data: bytes | str) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Read :func:`export_csv` output: ``(radius_m, velocity_m_s, {quantity: (R, V)})``.

    Raises
    ------
    ValueError
        If the rows do not form a full radius × velocity grid.
    """
    text = data.decode("utf-8") if isinstance(data, bytes) else data
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], rows[1:]
    if header[:2] != ["radius_m", "velocity_m_s"]:
        raise ValueError("CSV must start with columns radius_m, velocity_m_s")
    values = np.array([[float(x) for x in row] for row in body], dtype=float)
    radius = np.unique(values[:, 0])
    velocity = np.unique(values[:, 1])
    if values.shape[0] != radius.size * velocity.size:
        raise ValueError("CSV rows do not form a radius x velocity grid")
    order = np.lexsort((values[:, 1], values[:, 0]))
    values = values[order]
    fields = {
        name: values[:, k + 2].reshape(radius.size, velocity.size)
        for k, name in enumerate(header[2:])
    }
    return radius, velocity, fields


# ---------------------------------------------------------------------------
# OpenFOAM
# ---------------------------------------------------------------------------

_UNITS = (
    ("_m2", "m^2"),
    ("_m_s", "m/s"),
    ("_C", "C"),
    ("_N", "N"),
    ("_s", "s"),
    ("_m", "m"),
)


def unit_of(name: str) -> str:
    """SI unit of a table quantity from its name (``..._m2`` → ``m^2``); ``"1"`` if none."""
    base = re.sub(r"_(mean|std|q\d+|quantiles)$", "", name)
    if base.endswith("_C_m2"):
        return "C/m^2"
    for suffix, unit in _UNITS:
        if base.endswith(suffix):
            return unit
    return "1"


_BANNER = r"""/*--------------------------------*- C++ -*----------------------------------*\
  =========                 |
  \\      /  F ield         | OpenFOAM: The Open Source CFD Toolbox
   \\    /   O peration     |
    \\  /    A nd           | roughcharge lookup table export
     \\/     M anipulation  |
\*---------------------------------------------------------------------------*/
"""

_FOOTER = "\n// ************************************************************************* //\n"


def _foam_number(x: float) -> str:
    return repr(float(x))


def _table_body(x: np.ndarray, y: np.ndarray, values: np.ndarray) -> str:
    lines = ["("]
    for i in range(x.size):
        pairs = " ".join(
            f"({_foam_number(y[j])} {_foam_number(values[i, j])})" for j in range(y.size)
        )
        lines.append(f"    ({_foam_number(x[i])} ({pairs}))")
    lines.append(")")
    return "\n".join(lines)


def export_openfoam(table: Table) -> dict[str, bytes]:
    """OpenFOAM ``interpolation2DTable`` files, one per (R, V) quantity, plus ``tableInfo``.

    Each quantity file is the list ``((x0 ((y0 v) (y1 v) ...)) (x1 (...)) ...)`` with
    **x = particle radius (m)** and **y = normal impact velocity (m/s)**, both ascending,
    preceded by the usual OpenFOAM banner and a comment block (units, axes, id, a usage
    example). The header is a comment, not a ``FoamFile`` dictionary, because OpenFOAM's
    ``openFoamTableReader`` reads the file with ``IFstream(file)() >> data`` (a bare list).
    ``tableInfo`` is an ordinary OpenFOAM dictionary (with ``FoamFile`` header) holding
    ``charge_density_C_m2``, the axes, the units and the table id. Quantities containing
    non-finite values are left out and listed under ``skipped``.
    """
    check_wall_table(table, "openfoam")
    x, y = table.radius_m, table.velocity_m_s
    files: dict[str, bytes] = {}
    skipped: list[str] = []
    entries: list[str] = []
    for name in table.grid_fields():
        values = np.asarray(table.arrays[name], dtype=float)
        if not np.all(np.isfinite(values)):
            skipped.append(name)
            continue
        unit = unit_of(name)
        header = (
            f"// roughcharge table {table.table_id} (model version "
            f"{table.versions.get('model_version', '?')})\n"
            f"// quantity: {name} [{unit}]\n"
            "// x (outer list): particle radius r [m]; "
            "y (inner lists): normal impact velocity u [m/s]\n"
            "// format: interpolation2DTable ((x0 ((y0 v) (y1 v) ...)) (x1 (...)) ...)\n"
            "// usage, e.g. in a dictionary read by interpolation2DTable<scalar>:\n"
            f'//     file        "<constant>/roughcharge/{name}";\n'
            "//     outOfBounds clamp;\n"
        )
        files[name] = (_BANNER + header + "\n" + _table_body(x, y, values) + "\n" + _FOOTER).encode(
            "ascii"
        )
        entries.append(
            f'    {name}\n    {{\n        file "{name}";\n        unit "{unit}";\n    }}'
        )
    sigma = table.arrays.get("charge_density_C_m2")
    info = [
        _BANNER.rstrip("\n"),
        "FoamFile\n{\n    version     2.0;\n    format      ascii;\n"
        "    class       dictionary;\n    object      tableInfo;\n}",
        "// " + "* " * 37 + "//",
        "",
        f'tableId             "{table.table_id}";',
        f'modelVersion        "{table.versions.get("model_version", "")}";',
        f'checksum            "{table.checksum}";',
    ]
    if sigma is not None:
        info.append(f"charge_density_C_m2 {_foam_number(float(np.asarray(sigma)))};")
    info += [
        'chargeDensityUnit   "C/m^2";',
        "xAxis               radius_m;       // particle radius [m], outer list",
        "yAxis               velocity_m_s;   // normal impact velocity [m/s], inner lists",
        f"xRange              ({_foam_number(x[0])} {_foam_number(x[-1])});",
        f"yRange              ({_foam_number(y[0])} {_foam_number(y[-1])});",
        "outOfBounds         clamp;          // suggested; the tables are not extrapolated",
        "quantities\n{\n" + "\n".join(entries) + "\n}",
        "skipped             (" + " ".join(skipped) + ");",
    ]
    files["tableInfo"] = ("\n".join(info) + "\n" + _FOOTER).encode("ascii")
    return files


def export_openfoam_archive(table: Table, fmt: str = "tar.gz") -> bytes:
    """The OpenFOAM files in one deterministic archive under ``roughcharge-<id>/``.

    Parameters
    ----------
    fmt : {"tar.gz", "zip"}
    """
    files = export_openfoam(table)
    root = f"roughcharge-{table.table_id}"
    buf = io.BytesIO()
    if fmt == "zip":
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name in sorted(files):
                info = _zipinfo(f"{root}/{name}")
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, files[name])
        return buf.getvalue()
    if fmt != "tar.gz":
        raise ValueError(f"fmt must be 'tar.gz' or 'zip', got {fmt!r}")
    with gzip.GzipFile(fileobj=buf, mode="wb", mtime=0) as gz:
        with tarfile.open(fileobj=gz, mode="w", format=tarfile.USTAR_FORMAT) as tar:
            for name in sorted(files):
                payload = files[name]
                member = tarfile.TarInfo(f"{root}/{name}")
                member.size = len(payload)
                member.mtime = 0
                member.mode = 0o644
                tar.addfile(member, io.BytesIO(payload))
    return buf.getvalue()


_TOKEN = re.compile(r"\(|\)|[^\s()]+")


def _strip_comments(text: str) -> str:
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    return re.sub(r"//[^\n]*", " ", text)


def parse_openfoam_table(text: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parse an OpenFOAM ``interpolation2DTable`` file: ``(x, y, values)``.

    Accepts comments, optional list-size prefixes (``3(...)``) and any whitespace. All rows
    must share the same y values.

    Returns
    -------
    x : ndarray (R,)
        Outer-list keys (here the particle radius, m).
    y : ndarray (V,)
        Inner-list keys (normal impact velocity, m/s).
    values : ndarray (R, V)

    Raises
    ------
    ValueError
        On malformed input or inconsistent inner keys.
    """
    tokens = _TOKEN.findall(_strip_comments(text))
    pos = 0

    def parse() -> Any:
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError("unexpected end of table")
        tok = tokens[pos]
        if tok == "(":
            pos += 1
            items = []
            while pos < len(tokens) and tokens[pos] != ")":
                items.append(parse())
            if pos >= len(tokens):
                raise ValueError("unbalanced parentheses")
            pos += 1
            return items
        if tok == ")":
            raise ValueError("unexpected ')'")
        pos += 1
        if pos < len(tokens) and tokens[pos] == "(" and re.fullmatch(r"\d+", tok):
            return parse()  # list-size prefix
        return float(tok)

    table = parse()
    if pos != len(tokens):
        raise ValueError("trailing tokens after the table")
    if not isinstance(table, list) or not table:
        raise ValueError("a table must be a non-empty list")
    xs: list[float] = []
    rows: list[list[float]] = []
    y_ref: list[float] | None = None
    for row in table:
        if not (isinstance(row, list) and len(row) == 2 and isinstance(row[1], list)):
            raise ValueError("each row must be (x ((y v) ...))")
        xs.append(float(row[0]))
        ys, vs = [], []
        for pair in row[1]:
            if not (isinstance(pair, list) and len(pair) == 2):
                raise ValueError("each entry must be (y value)")
            ys.append(float(pair[0]))
            vs.append(float(pair[1]))
        if y_ref is None:
            y_ref = ys
        elif ys != y_ref:
            raise ValueError("rows have different y values")
        rows.append(vs)
    return np.array(xs), np.array(y_ref), np.array(rows)
