"""Reading measured topographies (CSV profiles, instrument files) and analysing them.

The service side of :mod:`roughcharge.core.topography`: files in, JSON-ready dicts out. Used by the
``roughcharge analyze`` command and by ``POST /v1/roughness/analyze`` (:func:`analyze_bytes`).

Formats
-------
* ``.csv`` / ``.tsv`` (or ``fmt="csv"``): a 1D profile, comma-, semicolon-, tab- or
  space-separated, optional non-numeric header line, ``#`` comments. Two columns
  ``x_m, z_m`` (x uniformly spaced, checked to 0.1 % of the spacing) or one column ``z_m``
  together with ``spacing_m``. SI metres. A height ``nan`` (any case) or an empty height
  cell (``x_m,`` with nothing after the comma) is an undefined point, as a masked pixel of
  an instrument file (below); x must always be given.
* Anything else (or ``fmt="instrument"``): read by SurfaceTopography's ``open_topography``
  (Keyence .vk4/.vk6, .x3p, .sur, .opd, .asc/.txt matrices, xyz, ...; the optional
  ``topography`` extra). Line scans become profiles, maps become ``(ny, nx)`` height maps
  in metres. When the file states no pixel size, ``spacing_m`` gives it; when it states no
  unit, ``unit`` (e.g. ``"um"``) gives the unit of the numbers in it.

Undefined points
----------------
Undefined (masked) pixels of an instrument file are **not filled**: they stay undefined
(NaN in :attr:`LoadedTopography.heights_m`) and every statistic uses the measured points only
(:mod:`roughcharge.core.topography`). The result states their number and fraction
(``undefined``); above :data:`WARN_UNDEFINED_FRACTION` it carries a warning, above
:data:`MAX_UNDEFINED_FRACTION` the file is refused (both can be overridden per call).

Form removal
------------
The service default is ``detrend="auto"``: the least-squares sphere when the curvature is
significant (a scan of a particle's cap), the least-squares plane (line) otherwise (a flat
sample: ISO 25178-2 / ISO 4287 remove at least the tilt); see
:data:`roughcharge.core.topography.AUTO_CURVATURE_RATIO`. With ``profiles`` (the paper's
procedure) the default is the sphere.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from roughcharge.core.exceptions import (
    MissingExtraError,
    ParameterError,
    RoughChargeError,
    TopographyError,
)
from roughcharge.core.topography import (
    MIN_POINTS,
    PROFILE_STATISTICS,
    AsperityDescriptors,
    FormRemoval,
    PowerSpectrumFit,
    ProfileSetDescriptors,
    TopographyDescriptors,
    map_descriptors,
    profile_descriptors,
    profile_slices_descriptors,
)

CSV_SUFFIXES = (".csv", ".tsv")
"""File name endings read as CSV profiles by ``fmt="auto"``."""

FORMATS = ("auto", "csv", "instrument")
"""Allowed ``fmt`` values."""

UNIFORM_TOLERANCE = 1e-3
"""Allowed deviation of the x steps of a two-column CSV from uniform, relative to the spacing."""

WARN_UNDEFINED_FRACTION = 0.10
"""Undefined-point fraction above which the result carries a warning (override:
``warn_undefined_fraction``, CLI ``--warn-undefined-fraction``)."""

MAX_UNDEFINED_FRACTION = 0.60
"""Undefined-point fraction above which a file is refused (override:
``max_undefined_fraction``, CLI ``--max-undefined-fraction``): with more than 60 % missing,
what is left of an optical scan of a sphere is its rim-less top or scattered pixels, and
the statistics describe the instrument's dropout pattern rather than the surface."""

DEFAULT_DETREND = "auto"
"""Service default form removal (module docstring); ``"sphere"`` with ``profiles``."""

MAX_POINTS = 1 << 22
"""Most height values of one topography from an instrument file (a 2048 × 2048 map)."""
MAX_PROFILE_POINTS = 1 << 20
"""Most rows of one CSV profile (parsing text costs ~300 bytes a row)."""
MAX_UNCOMPRESSED_BYTES = 256 << 20
"""Most bytes the members of a zip container (``.x3p``, ``.zon``) may decompress to."""


class UploadTooLargeError(ParameterError):
    """A topography beyond :data:`MAX_POINTS` or :data:`MAX_UNCOMPRESSED_BYTES` (HTTP 413)."""


def preset_name(filename: str) -> str:
    """A roughness preset name (``[A-Za-z0-9][A-Za-z0-9._+-]{0,63}``) from a file's stem, the
    default name of an analysis's ``roughness`` block: ``"PE scan #3.vk4"`` → ``"PE-scan-3"``."""
    stem = re.sub(r"[^A-Za-z0-9._+-]+", "-", Path(filename.replace("\\", "/")).stem).strip("-")
    stem = re.sub(r"^[^A-Za-z0-9]+", "", stem)[:64].rstrip("-")
    return stem or "measured"


def safe_filename(filename: str) -> str:
    """The base name of an uploaded file without NUL or other control characters."""
    base = Path(filename.replace("\\", "/")).name
    clean = "".join(c for c in base if c.isprintable()).strip()
    return clean or "upload"


def check_points(n: int, what: str, limit: int = MAX_POINTS) -> None:
    """Raise :class:`UploadTooLargeError` when ``n`` heights exceed ``limit``."""
    if n > limit:
        raise UploadTooLargeError("file", f"{what} has {n} points, at most {limit}")


def check_upload(data: bytes, filename: str) -> None:
    """Bounds of an upload known before reading it: CSV rows, zip members' sizes, and the
    ``topography`` extra for instrument files.

    Raises
    ------
    UploadTooLargeError
        Over :data:`MAX_PROFILE_POINTS` rows or :data:`MAX_UNCOMPRESSED_BYTES`.
    MissingExtraError
        An instrument file on a server without SurfaceTopography.
    """
    if Path(safe_filename(filename)).suffix.lower() in CSV_SUFFIXES:
        lines = data.count(b"\n") + 1 - int(data.endswith(b"\n"))
        check_points(lines, "the CSV profile", MAX_PROFILE_POINTS + 1)  # + a header line
    else:
        require_surface_topography()
        check_zip_container(data)


def check_zip_container(data: bytes) -> None:
    """Bound what a zip container decompresses to, before any reader opens it.

    The declared sizes are what Python's :mod:`zipfile` stops at, so their sum bounds the
    decompressed bytes (a 2 MB ``.x3p`` holding 2 GB of padding is refused here).
    """
    import zipfile

    if not data.startswith(b"PK"):
        return
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            total = sum(info.file_size for info in z.infolist())
    except (zipfile.BadZipFile, ValueError, OSError, EOFError):
        return  # not a zip after all: the readers say what it is not
    if total > MAX_UNCOMPRESSED_BYTES:
        raise UploadTooLargeError(
            "file",
            f"the zip container's members decompress to {total} bytes uncompressed, at most "
            f"{MAX_UNCOMPRESSED_BYTES}",
        )


@dataclass(frozen=True, eq=False)
class LoadedTopography:
    """A topography read from a file, in SI units.

    Parameters
    ----------
    heights_m : ndarray
        ``(n,)`` profile or ``(ny, nx)`` map (m).
    spacing_m : tuple of float
        ``(dx,)`` or ``(dy, dx)`` (m).
    source_format : str
        ``"csv"`` or the SurfaceTopography reader's name.
    filled_pixels : int
        Undefined pixels filled by interpolation: always 0 (undefined pixels stay undefined;
        kept for the ``source.filled_pixels`` key of the JSON answer).
    undefined_pixels : int
        Undefined (masked) pixels of the file, NaN in ``heights_m``.
    """

    heights_m: NDArray[np.float64]
    spacing_m: tuple[float, ...]
    source_format: str
    filled_pixels: int = 0
    undefined_pixels: int = 0

    @property
    def undefined_fraction(self) -> float:
        """Fraction of the grid's points that are undefined."""
        return self.undefined_pixels / self.heights_m.size

    def masked_heights(self) -> np.ma.MaskedArray[Any, np.dtype[np.float64]]:
        """``heights_m`` with the undefined points masked."""
        return np.ma.masked_invalid(self.heights_m)


# ---------------------------------------------------------------------------
# CSV profiles
# ---------------------------------------------------------------------------


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_profile_csv(text: str, spacing_m: float | None = None) -> LoadedTopography:
    """Parse a CSV profile (see the module docstring).

    Parameters
    ----------
    text : str
        File contents.
    spacing_m : float, optional
        Grid spacing (m); required for one column, not allowed with two columns.

    Raises
    ------
    ParameterError
        Naming ``file`` (format problems, with the line number), ``spacing_m`` or ``x_m``
        (non-uniform or non-increasing x).
    """
    rows: list[tuple[int, list[str]]] = []
    for lineno, raw in enumerate(io.StringIO(text), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if "," in line or ";" in line or "\t" in line:
            delimiter = "," if "," in line else (";" if ";" in line else "\t")
            fields = [f.strip() for f in next(csv.reader([line], delimiter=delimiter))]
        else:
            fields = line.split()
        rows.append((lineno, fields))
    if rows and not all(_is_number(f) or not f for f in rows[0][1]):
        rows = rows[1:]  # header line such as "x_m,z_m"
    if not rows:
        raise ParameterError("file", "contains no numeric rows")
    ncol = len(rows[0][1])
    if ncol not in (1, 2):
        raise ParameterError(
            "file", f"line {rows[0][0]}: expected 1 column (z_m) or 2 (x_m, z_m), got {ncol}"
        )
    values = np.empty((len(rows), ncol))
    for k, (lineno, fields) in enumerate(rows):
        if len(fields) != ncol:
            raise ParameterError(
                "file", f"line {lineno}: expected {ncol} column(s), got {len(fields)}"
            )
        try:  # an empty height cell is an undefined point (NaN), as a "nan" one
            values[k] = [float(f) if f or i < ncol - 1 else math.nan for i, f in enumerate(fields)]
        except ValueError:
            raise ParameterError("file", f"line {lineno}: not a number: {fields!r}") from None
    bad = np.isinf(values[:, -1])
    if bad.any():  # undefined points are NaN or empty; an infinite height is an error
        k = int(np.argmax(bad))
        raise ParameterError("z_m", f"must be finite, got {values[k, -1]} (line {rows[k][0]})", k)
    undefined = int(np.count_nonzero(np.isnan(values[:, -1])))
    if ncol == 1:
        if spacing_m is None:
            raise ParameterError("spacing_m", "is required for a one-column (z_m) profile")
        return LoadedTopography(values[:, 0], (float(spacing_m),), "csv", 0, undefined)
    if spacing_m is not None:
        raise ParameterError(
            "spacing_m", "must not be given for a two-column file (x_m is in the file)"
        )
    x = values[:, 0]
    if x.size < 2 or not np.all(np.isfinite(x)):
        raise ParameterError("x_m", "needs at least 2 finite values")
    dx = float((x[-1] - x[0]) / (x.size - 1))
    if not dx > 0:
        raise ParameterError("x_m", "must increase")
    steps = np.diff(x)
    worst = int(np.argmax(np.abs(steps - dx)))
    if abs(steps[worst] - dx) > UNIFORM_TOLERANCE * dx:
        raise ParameterError(
            "x_m",
            f"must be uniformly spaced (step {steps[worst]:.6g} m at row {worst + 1} vs mean "
            f"spacing {dx:.6g} m); resample the profile first",
            worst + 1,
        )
    return LoadedTopography(values[:, 1], (dx,), "csv", 0, undefined)


# ---------------------------------------------------------------------------
# instrument files through SurfaceTopography
# ---------------------------------------------------------------------------


def require_surface_topography() -> None:
    """Raise :class:`MissingExtraError` when the ``topography`` extra is not installed.

    Cheap (no import): lets a caller refuse an instrument file before handing it to a worker
    process.
    """
    if "SurfaceTopography" in sys.modules:
        available = sys.modules["SurfaceTopography"] is not None
    else:
        available = importlib.util.find_spec("SurfaceTopography") is not None
    if not available:
        raise MissingExtraError("reading instrument files", "topography", "SurfaceTopography")


def _surface_topography() -> Any:
    try:
        import SurfaceTopography.IO as st_io
    except ImportError:
        raise MissingExtraError(
            "reading instrument files", "topography", "SurfaceTopography"
        ) from None
    return st_io


def read_instrument_file(
    path: str | os.PathLike[str],
    spacing_m: float | None = None,
    unit: str | None = None,
    *,
    display_name: str | None = None,
) -> LoadedTopography:
    """Read a line scan or height map with SurfaceTopography (see the module docstring).

    Parameters
    ----------
    path : path-like
        The file.
    spacing_m : float, optional
        Pixel size (m), only when the file does not state it.
    unit : str, optional
        Length unit of the numbers in the file, only when the file does not state it.
    display_name : str, optional
        Name used in error messages (default: the file's name).

    Raises
    ------
    MissingExtraError
        Without SurfaceTopography (names the ``topography`` extra).
    ParameterError
        Naming ``spacing_m`` or ``unit`` (missing or contradicting the file).
    TopographyError
        When SurfaceTopography cannot read the file or it holds non-uniform data.
    """
    st_io = _surface_topography()
    from SurfaceTopography.Support.UnitConversion import length_units

    name = display_name or Path(path).name
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise ParameterError("file", f"cannot read {name!r}: {_one_line(exc)}") from None
    if size == 0:
        raise ParameterError("file", f"{name!r} is empty (0 bytes)")
    try:
        reader = st_io.open_topography(str(path))
        channel = reader.default_channel
    except Exception as exc:  # the readers raise many unrelated types on foreign files
        raise ParameterError("file", _unreadable(st_io, Path(path), name, exc)) from None
    grid = tuple(int(n) for n in channel.nb_grid_pts)
    if min(grid) < MIN_POINTS:
        raise ParameterError(
            "file",
            f"{name!r}, read by SurfaceTopography's {type(reader).__name__} ({reader.name()}), "
            f"holds {' x '.join(map(str, grid))} points, fewer than {MIN_POINTS} per side: "
            "truncated, or not the format its name says?",
        )
    check_points(math.prod(grid), repr(name))
    kwargs: dict[str, Any] = {}
    file_unit = channel.unit
    if file_unit is None:
        if unit is None:
            raise ParameterError("unit", f"{name!r} states no length unit; give it (e.g. um)")
        if unit not in length_units:
            raise ParameterError("unit", f"must be one of {', '.join(length_units)}; got {unit!r}")
        kwargs["unit"] = unit
        topo_unit = unit
    else:
        if unit is not None and unit != file_unit:
            raise ParameterError("unit", f"{name!r} already states its unit {file_unit!r}")
        topo_unit = file_unit
    if channel.physical_sizes is None:
        if spacing_m is None:
            raise ParameterError("spacing_m", f"{name!r} states no pixel size; give spacing_m")
        dx = float(spacing_m)
        if not (math.isfinite(dx) and dx > 0):
            raise ParameterError("spacing_m", f"must be finite and > 0, got {spacing_m}")
        factor = float(length_units[topo_unit])
        kwargs["physical_sizes"] = tuple(n * dx / factor for n in channel.nb_grid_pts)
    elif spacing_m is not None:
        raise ParameterError("spacing_m", f"{name!r} already states its pixel size; omit it")
    reader_name = f"SurfaceTopography's {type(reader).__name__} ({reader.name()})"
    try:
        topography = reader.topography(**kwargs).to_unit("m")
        raw = topography.heights()
    except Exception as exc:
        raise ParameterError(
            "file",
            f"{reader_name} cannot read the data of {name!r}: {_one_line(exc)}"
            + _truncation_hint(exc, type(reader).format()),
        ) from None
    if not topography.is_uniform:
        raise TopographyError(f"file: {name!r} holds a non-uniform line scan; resample it first")
    # undefined points stay undefined (NaN): the statistics use the measured points only
    heights = np.array(np.ma.filled(np.ma.asarray(raw, dtype=float), np.nan), dtype=float)
    heights[~np.isfinite(heights)] = np.nan
    undefined = int(np.count_nonzero(np.isnan(heights)))
    pixel = np.atleast_1d(np.asarray(topography.pixel_size, dtype=float))
    fmt = type(reader).__name__.removesuffix("Reader").lower()
    if topography.dim == 1:
        return LoadedTopography(heights, (float(pixel[0]),), fmt, 0, undefined)
    # SurfaceTopography stores heights[x, y]; roughcharge maps are heights[y, x]
    return LoadedTopography(heights.T.copy(), (float(pixel[1]), float(pixel[0])), fmt, 0, undefined)


def _truncation_hint(exc: BaseException, fmt: str) -> str:
    text = str(exc).lower()
    if any(k in text for k in ("truncat", "zip", "eof", "end of", "unexpected end", "bytes")):
        return f" (the file looks truncated or is not a valid {fmt} file)"
    return ""


def _unreadable(st_io: Any, path: Path, name: str, exc: BaseException) -> str:
    """Why no reader opened ``path``: the readers claiming its suffix, each with its reason."""
    suffix = path.suffix.lower().lstrip(".")
    reasons = []
    for reader in st_io.readers:
        if suffix and suffix in reader.file_extensions():
            try:
                st_io.open_topography(str(path), format=reader.format()).close()
            except Exception as why:
                reasons.append(
                    f"SurfaceTopography's {reader.__name__} ({reader.name()}) says: "
                    f"{_one_line(why)}{_truncation_hint(why, reader.format())}"
                )
    if reasons:
        return f"cannot read {name!r}: " + "; ".join(reasons)
    return (
        f"SurfaceTopography cannot read {name!r}: no reader recognises it "
        f"(suffix {path.suffix or 'none'!r}): {_one_line(exc)}"
    )


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text[:300]


# ---------------------------------------------------------------------------
# analysis and JSON
# ---------------------------------------------------------------------------


def _summary(values: NDArray[np.float64]) -> dict[str, float | int | None]:
    """count, mean, std, min, q05, q50, q95, max of an array (None when empty)."""
    if values.size == 0:
        return dict.fromkeys(("mean", "std", "min", "q05", "q50", "q95", "max"), None) | {
            "count": 0
        }
    q05, q50, q95 = np.quantile(values, [0.05, 0.5, 0.95])
    return {
        "count": int(values.size),
        "mean": float(np.mean(values)),
        "std": float(np.std(values)),
        "min": float(np.min(values)),
        "q05": float(q05),
        "q50": float(q50),
        "q95": float(q95),
        "max": float(np.max(values)),
    }


def _psd_json(psd: PowerSpectrumFit, full: bool) -> dict[str, Any]:
    out: dict[str, Any] = {
        "convention": psd.convention,
        "hurst": psd.hurst,
        "c0": psd.c0,
        "band": {"q_min_m_inv": psd.q_min_m_inv, "q_max_m_inv": psd.q_max_m_inv},
        "fit_prefactor": psd.fit_prefactor,
        "fit_exponent": psd.fit_exponent,
        "hurst_if_exponent_read_as_2d": psd.hurst_if_read_as_2d,
        "spectrum_convention": psd.spectrum_convention,
        "n_fit_points": psd.n_fit_points,
        "fit_rms_residual_log10": psd.fit_rms_residual,
        "rq_from_fit_m": psd.rq_from_fit_m(),
        "window": psd.window,
        "region": {
            "kind": psd.region,
            "origin": list(psd.region_origin),
            "shape": list(psd.region_shape),
        },
    }
    if full:
        out["q_m_inv"] = psd.q_m_inv.tolist()
        out["spectrum"] = psd.spectrum.tolist()
    return out


def _asperities_json(asp: AsperityDescriptors, full: bool) -> dict[str, Any]:
    out: dict[str, Any] = {
        "definition": asp.definition,
        "count": asp.count,
        "number_density_m": asp.number_density_m,
        "number_density_m2": asp.number_density_m2,
        "density_assumption": asp.density_assumption,
        "scan_length_m": asp.scan_length_m,
        "fraction_above_mean": asp.fraction_above_mean,
        "width_m": _summary(asp.widths_m),
        "height_m": _summary(asp.heights_m),
        "valleys": {
            "count": int(asp.valley_widths_m.size),
            "width_m": _summary(asp.valley_widths_m),
            "depth_m": _summary(asp.valley_depths_m),
        },
    }
    if full:
        out["widths_m"] = asp.widths_m.tolist()
        out["heights_m"] = asp.heights_m.tolist()
        out["centres_m"] = asp.centres_m.tolist()
        out["valley_widths_m"] = asp.valley_widths_m.tolist()
        out["valley_depths_m"] = asp.valley_depths_m.tolist()
    return out


def form_to_json(form: FormRemoval) -> dict[str, Any]:
    """A JSON-ready dict of a :class:`roughcharge.core.topography.FormRemoval`."""
    return {
        "requested": form.requested,
        "kind": form.kind,
        "degree": form.degree,
        "coefficients_m": list(form.coefficients),
        "coefficients_convention": (
            "polynomial in t = 2 i/(n-1) - 1 per axis; profile: t^k, k = 0..d; map: "
            "tx^i ty^j for i = 0..d, j = 0..d-i"
        ),
        "radius_m": form.radius_m,
        "centre_m": None if form.centre_m is None else list(form.centre_m),
        "centre_convention": "(x, z) profile / (x, y, z) map; x, y from the first pixel",
        "rms_removed_m": form.rms_removed_m,
        "reason": form.reason,
    }


def _roughness_json(make: Any, name: str, out: dict[str, Any]) -> None:
    """Set ``out["roughness"]`` from ``make(name)`` (or None and ``roughness_error``)."""
    try:
        rough = make(name)
    except RoughChargeError as exc:
        out["roughness"] = None
        out["roughness_error"] = str(exc)
        return
    assert rough.psd is not None and rough.asperities is not None
    psd = {
        "hurst": rough.psd.hurst,
        "q_min_m_inv": rough.psd.q_min_m_inv,
        "q_max_m_inv": rough.psd.q_max_m_inv,
        "micro_q_min_m_inv": rough.psd.micro_q_min_m_inv,
    }
    if rough.psd.magnification is not None:
        psd["magnification"] = rough.psd.magnification
    block: dict[str, Any] = {"name": rough.name} if rough.name else {}
    # the inline roughness of a table spec, as is: `build-table`, POST /v1/tables and (with a
    # name) POST /v1/roughness take it unchanged; the asperity widths and heights are the
    # reconstruction's input, so they are always given in full
    block.update(
        {
            "ra_m": rough.ra_m,
            "rq_m": rough.rq_m,
            "shape": rough.shape,
            "coverage": rough.coverage,
            "rms_slope": rough.rms_slope,
            "psd": psd,
            "asperities": {
                "widths_m": [float(w) for w in rough.asperities.widths_m],
                "heights_m": None
                if rough.asperities.heights_m is None
                else [float(h) for h in rough.asperities.heights_m],
                "number_density_m2": rough.asperities.number_density_m2,
            },
        }
    )
    out["roughness"] = block


def descriptors_to_json(
    desc: TopographyDescriptors, *, name: str = "", full: bool = False
) -> dict[str, Any]:
    """A JSON-ready dict of ``desc`` (arrays summarised unless ``full``).

    Keys: ``name, kind, shape, spacing_m, length_m, detrend, form, n_measured,
    undefined_fraction, ra_m, rq_m, rms_slope, rms_slope_kind, rms_gradient,
    rms_gradient_measured, psd, asperities, roughness``; ``roughness`` is
    :meth:`TopographyDescriptors.to_roughness` in the inline form of the table spec (or
    ``None`` with ``roughness_error`` when it cannot be built).
    """
    out: dict[str, Any] = {
        "name": name,
        "kind": desc.kind,
        "shape": list(desc.shape),
        "spacing_m": list(desc.spacing_m),
        "length_m": list(desc.length_m),
        "detrend": desc.detrend,
        "form": form_to_json(desc.form),
        "n_measured": desc.n_measured,
        "undefined_fraction": desc.undefined_fraction,
        "statistics_over": "measured points only",
        "ra_m": desc.ra_m,
        "rq_m": desc.rq_m,
        "rms_slope": desc.rms_slope,
        "rms_slope_kind": "1D profile slope rms of dz/dx along x (pairs of measured points)",
        "rms_gradient": desc.rms_gradient,
        "rms_gradient_measured": desc.rms_gradient_measured,
        "rms_gradient_kind": (
            "2D gradient rms sqrt(<|grad h|^2>), measured"
            if desc.rms_gradient_measured
            else "2D gradient rms estimated as sqrt(2) x rms_slope (isotropic surface)"
        ),
        "psd": _psd_json(desc.psd, full),
        "asperities": _asperities_json(desc.asperities, full),
    }
    _roughness_json(desc.to_roughness, name, out)
    cleaned: dict[str, Any] = _finite_or_none(out)
    return cleaned


def profiles_to_json(
    pset: ProfileSetDescriptors, *, name: str = "", full: bool = False
) -> dict[str, Any]:
    """A JSON-ready dict of the paper's procedure (``profiles`` key of the answer).

    Keys: ``n, rows, y_m, selection, form, per_profile`` (one entry per slice), ``mean`` and
    ``std`` (over the slices) of ``ra_m, rq_m, rms_slope, rms_gradient, hurst, c0``, ``psd``
    (fit of the averaged spectrum), ``asperities`` (pooled) and ``roughness`` (the preset of
    :meth:`ProfileSetDescriptors.to_roughness`, or None with ``roughness_error``).
    """
    dy = pset.spacing_m[0]
    per = []
    for j, p in zip(pset.rows, pset.profiles, strict=True):
        per.append(
            {
                "row": j,
                "y_m": j * dy,
                "n_points": p.shape[0],
                "n_measured": p.n_measured,
                "ra_m": p.ra_m,
                "rq_m": p.rq_m,
                "rms_slope": p.rms_slope,
                "rms_gradient": p.rms_gradient,
                "hurst": p.psd.hurst,
                "c0": p.psd.c0,
                "psd_band": {"q_min_m_inv": p.psd.q_min_m_inv, "q_max_m_inv": p.psd.q_max_m_inv},
                "asperity_count": p.asperities.count,
                "number_density_m": p.asperities.number_density_m,
            }
        )
    stats = {k: pset.statistic(k) for k in PROFILE_STATISTICS}
    out: dict[str, Any] = {
        "n": len(pset.rows),
        "rows": list(pset.rows),
        "y_m": [j * dy for j in pset.rows],
        "selection": pset.selection,
        "form": form_to_json(pset.form),
        "per_profile": per,
        "mean": {k: v[0] for k, v in stats.items()},
        "std": {k: v[1] for k, v in stats.items()},
        "std_convention": "population std over the slices",
        "psd": _psd_json(pset.psd, full),
        "asperities": _asperities_json(pset.asperities, full),
    }
    _roughness_json(pset.to_roughness, name, out)
    cleaned: dict[str, Any] = _finite_or_none(out)
    return cleaned


def _finite_or_none(value: Any) -> Any:
    """Replace non-finite floats by None (strict JSON has no NaN/inf)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def load_topography(
    path: str | os.PathLike[str],
    spacing_m: float | None = None,
    *,
    unit: str | None = None,
    fmt: str = "auto",
) -> LoadedTopography:
    """Read ``path`` as a CSV profile or an instrument file (module docstring).

    Raises
    ------
    ParameterError
        Naming ``file`` (missing, unreadable), ``fmt``, ``spacing_m``, ``unit``, ``x_m``.
    MissingExtraError, TopographyError
        For instrument files, see :func:`read_instrument_file`.
    """
    if fmt not in FORMATS:
        raise ParameterError("fmt", f"must be one of {', '.join(FORMATS)}; got {fmt!r}")
    p = Path(path)
    if not p.is_file():
        raise ParameterError("file", f"no such file: {str(p)!r}")
    if fmt == "csv" or (fmt == "auto" and p.suffix.lower() in CSV_SUFFIXES):
        try:
            text = p.read_text(encoding="utf-8-sig")
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(
                "file", f"cannot read {p.name!r} as text: {_one_line(exc)}"
            ) from None
        return parse_profile_csv(text, spacing_m)
    return read_instrument_file(p, spacing_m, unit)


@dataclass(frozen=True)
class AnalysisOptions:
    """How to analyse a loaded topography (``roughcharge analyze`` flags, form fields of
    ``POST /v1/roughness/analyze``).

    Parameters
    ----------
    band : (float, float), optional
        PSD fit band (rad/m); default: the trusted band of the fully measured region.
    detrend : str, optional
        Form removal (:data:`roughcharge.core.topography.DETREND_MODES`); default
        :data:`DEFAULT_DETREND` (``"sphere"`` with ``profiles``).
    degree : int, optional
        Polynomial degree with ``detrend="polynomial"``.
    window : {"hann", "none"}
        PSD window.
    profiles : int, optional
        With N, also the paper's procedure: N 1D slices of a 2D map (``profiles`` key).
    warn_undefined_fraction, max_undefined_fraction : float
        Undefined-point fractions above which the result warns / the file is refused.
    """

    band: tuple[float, float] | None = None
    detrend: str | None = None
    degree: int | None = None
    window: str = "hann"
    profiles: int | None = None
    warn_undefined_fraction: float = WARN_UNDEFINED_FRACTION
    max_undefined_fraction: float = MAX_UNDEFINED_FRACTION

    @property
    def form(self) -> str:
        """The ``detrend`` used: the one given, else the default for the mode."""
        if self.detrend is not None:
            return self.detrend
        return "sphere" if self.profiles is not None else DEFAULT_DETREND


def _check_fraction(name: str, value: float) -> float:
    v = float(value)
    if not 0.0 <= v <= 1.0:
        raise ParameterError(name, f"must be a fraction in [0, 1], got {value}")
    return v


def undefined_report(loaded: LoadedTopography, options: AnalysisOptions) -> dict[str, Any]:
    """The ``undefined`` block of the answer; refuses too many undefined points.

    Raises
    ------
    ParameterError
        Naming ``file`` when the undefined fraction exceeds ``max_undefined_fraction`` (the
        message says how to override), or the threshold that is not a fraction.
    """
    warn = _check_fraction("warn_undefined_fraction", options.warn_undefined_fraction)
    refuse = _check_fraction("max_undefined_fraction", options.max_undefined_fraction)
    fraction = loaded.undefined_fraction
    if fraction > refuse:
        raise ParameterError(
            "file",
            f"{fraction:.1%} of the points are undefined ({loaded.undefined_pixels} of "
            f"{loaded.heights_m.size}), above the limit of {refuse:.0%}; statistics over so "
            "few measured points describe the dropout more than the surface (raise "
            "max_undefined_fraction, CLI --max-undefined-fraction, to analyse anyway)",
        )
    warnings = []
    if fraction > warn:
        warnings.append(
            f"{fraction:.1%} of the points are undefined (> {warn:.0%}): statistics use the "
            "measured points only, the PSD a fully measured region (psd.region)"
        )
    return {
        "count": loaded.undefined_pixels,
        "fraction": fraction,
        "measured": loaded.heights_m.size - loaded.undefined_pixels,
        "warn_above": warn,
        "refuse_above": refuse,
        "handling": "not filled: statistics over measured points only",
        "warnings": warnings,
    }


def analyze_topography(
    loaded: LoadedTopography,
    *,
    band: tuple[float, float] | None = None,
    detrend: str = DEFAULT_DETREND,
    window: str = "hann",
    degree: int | None = None,
) -> TopographyDescriptors:
    """Descriptors of a loaded profile or map (:mod:`roughcharge.core.topography`), over
    its measured points."""
    heights = loaded.masked_heights()
    if loaded.heights_m.ndim == 1:
        return profile_descriptors(
            heights, loaded.spacing_m[0], band=band, detrend=detrend, window=window, degree=degree
        )
    dy, dx = loaded.spacing_m
    return map_descriptors(
        heights, (dy, dx), band=band, detrend=detrend, window=window, degree=degree
    )


def analyze_loaded(
    loaded: LoadedTopography,
    filename: str,
    *,
    name: str = "",
    full: bool = False,
    options: AnalysisOptions | None = None,
) -> dict[str, Any]:
    """The JSON-ready answer for a loaded file: :func:`descriptors_to_json` plus
    ``undefined``, ``warnings``, ``source`` and, with ``options.profiles``, ``profiles``
    (:func:`profiles_to_json`)."""
    opts = options or AnalysisOptions()
    undefined = undefined_report(loaded, opts)
    if opts.profiles is not None and loaded.heights_m.ndim != 2:
        raise ParameterError("profiles", "slicing into profiles needs a 2D map, not a profile")
    desc = analyze_topography(
        loaded, band=opts.band, detrend=opts.form, window=opts.window, degree=opts.degree
    )
    result = descriptors_to_json(desc, name=name, full=full)
    result["undefined"] = undefined
    result["warnings"] = list(undefined["warnings"])
    if opts.profiles is not None:
        dy, dx = loaded.spacing_m
        pset = profile_slices_descriptors(
            loaded.masked_heights(),
            (dy, dx),
            opts.profiles,
            band=opts.band,
            detrend=opts.form,
            window=opts.window,
            degree=opts.degree,
        )
        result["profiles"] = profiles_to_json(pset, name=name, full=full)
    result["source"] = {
        "filename": filename,
        "format": loaded.source_format,
        "filled_pixels": loaded.filled_pixels,
        "undefined_pixels": loaded.undefined_pixels,
    }
    return result


def analyze_file(
    path: str | os.PathLike[str],
    spacing_m: float | None = None,
    *,
    name: str = "",
    unit: str | None = None,
    fmt: str = "auto",
    full: bool = False,
    options: AnalysisOptions | None = None,
) -> dict[str, Any]:
    """Read and analyse a file; the JSON-ready result of ``roughcharge analyze``.

    See :func:`analyze_loaded` for the keys.
    """
    loaded = load_topography(path, spacing_m, unit=unit, fmt=fmt)
    return analyze_loaded(loaded, Path(path).name, name=name, full=full, options=options)


def analyze_bytes(
    data: bytes,
    filename: str,
    spacing_m: float | None,
    *,
    name: str = "",
    unit: str | None = None,
    full: bool = False,
    options: AnalysisOptions | None = None,
) -> dict[str, Any]:
    """Analyse an uploaded file (``POST /v1/roughness/analyze``).

    The format follows from ``filename``'s ending as in :func:`load_topography`; the bytes
    go to a temporary file (deleted afterwards) for SurfaceTopography. The file name loses
    NUL and control characters (:func:`safe_filename`); CSV rows, zip members and grid points
    are bounded (:func:`check_upload`, :func:`check_points`); memory and time are bounded by
    running this in :func:`roughcharge.service.pipeline.analyze_worker.analyze_upload`.

    Parameters
    ----------
    data : bytes
        File contents.
    filename : str
        Original file name (only its ending and its base name are used).
    spacing_m : float or None
        Grid spacing (m) where the file does not state it.

    Raises
    ------
    UploadTooLargeError
        Beyond :data:`MAX_PROFILE_POINTS`, :data:`MAX_POINTS`, :data:`MAX_UNCOMPRESSED_BYTES`.
    ParameterError, TopographyError, MissingExtraError
        As :func:`analyze_file`; ``file`` for empty uploads.
    """
    if not data:
        raise ParameterError("file", "is empty")
    base = safe_filename(filename)
    suffix = "".join(Path(base).suffixes)[-32:]
    check_upload(data, base)
    if Path(base).suffix.lower() in CSV_SUFFIXES:
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise ParameterError("file", f"is not UTF-8 text: {_one_line(exc)}") from None
        loaded = parse_profile_csv(text, spacing_m)
    else:
        with tempfile.TemporaryDirectory(prefix="roughcharge-topo-") as tmp:
            tmp_path = Path(tmp) / f"upload{suffix}"
            tmp_path.write_bytes(data)
            loaded = read_instrument_file(tmp_path, spacing_m, unit, display_name=base)
    return analyze_loaded(loaded, base, name=name, full=full, options=options)
