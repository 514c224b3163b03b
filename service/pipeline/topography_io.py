"""Reading measured topographies (CSV profiles, instrument files) and analysing them.

The service side of :mod:`roughcharge.core.topography`: files in, JSON-ready dicts out. Used by the
``roughcharge analyze`` command and by ``POST /v1/roughness/analyze`` (:func:`analyze_bytes`).

Formats
-------
* ``.csv`` / ``.tsv`` (or ``fmt="csv"``): a 1D profile, comma-, semicolon-, tab- or
  space-separated, optional non-numeric header line, ``#`` comments. Two columns
  ``x_m, z_m`` (x uniformly spaced, checked to 0.1 % of the spacing) or one column ``z_m``
  together with ``spacing_m``. SI metres.
* Anything else (or ``fmt="instrument"``): read by SurfaceTopography's ``open_topography``
  (Keyence .vk4/.vk6, .x3p, .sur, .opd, .asc/.txt matrices, xyz, ...; the optional
  ``topography`` extra). Line scans become profiles, maps become ``(ny, nx)`` height maps
  in metres. When the file states no pixel size, ``spacing_m`` gives it; when it states no
  unit, ``unit`` (e.g. ``"um"``) gives the unit of the numbers in it. Undefined (masked)
  pixels are filled by SurfaceTopography's harmonic interpolation and counted in the result.
"""

from __future__ import annotations

import csv
import io
import math
import os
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
    TopographyDescriptors,
    map_descriptors,
    profile_descriptors,
)

CSV_SUFFIXES = (".csv", ".tsv")
"""File name endings read as CSV profiles by ``fmt="auto"``."""

FORMATS = ("auto", "csv", "instrument")
"""Allowed ``fmt`` values."""

UNIFORM_TOLERANCE = 1e-3
"""Allowed deviation of the x steps of a two-column CSV from uniform, relative to the spacing."""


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
        Undefined pixels filled by interpolation (instrument files only).
    """

    heights_m: NDArray[np.float64]
    spacing_m: tuple[float, ...]
    source_format: str
    filled_pixels: int = 0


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
    if rows and not all(_is_number(f) for f in rows[0][1]):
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
        try:
            values[k] = [float(f) for f in fields]
        except ValueError:
            raise ParameterError("file", f"line {lineno}: not a number: {fields!r}") from None
    if ncol == 1:
        if spacing_m is None:
            raise ParameterError("spacing_m", "is required for a one-column (z_m) profile")
        return LoadedTopography(values[:, 0], (float(spacing_m),), "csv")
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
    return LoadedTopography(values[:, 1], (dx,), "csv")


# ---------------------------------------------------------------------------
# instrument files through SurfaceTopography
# ---------------------------------------------------------------------------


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
        reader = st_io.open_topography(str(path))
        channel = reader.default_channel
    except Exception as exc:  # the readers raise many unrelated types on foreign files
        raise TopographyError(
            f"file: SurfaceTopography cannot read {name!r}: {_one_line(exc)}"
        ) from None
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
    try:
        topography = reader.topography(**kwargs).to_unit("m")
    except Exception as exc:
        raise TopographyError(
            f"file: SurfaceTopography cannot read {name!r}: {_one_line(exc)}"
        ) from None
    if not topography.is_uniform:
        raise TopographyError(f"file: {name!r} holds a non-uniform line scan; resample it first")
    filled = 0
    if topography.has_undefined_data:
        filled = int(np.count_nonzero(np.ma.getmaskarray(topography.heights())))
        topography = topography.interpolate_undefined_data()
    heights = np.ma.filled(np.asarray(topography.heights(), dtype=float), np.nan)
    pixel = np.atleast_1d(np.asarray(topography.pixel_size, dtype=float))
    fmt = type(reader).__name__.removesuffix("Reader").lower()
    if topography.dim == 1:
        return LoadedTopography(heights, (float(pixel[0]),), fmt, filled)
    # SurfaceTopography stores heights[x, y]; roughcharge maps are heights[y, x]
    return LoadedTopography(heights.T.copy(), (float(pixel[1]), float(pixel[0])), fmt, filled)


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


def descriptors_to_json(
    desc: TopographyDescriptors, *, name: str = "", full: bool = False
) -> dict[str, Any]:
    """A JSON-ready dict of ``desc`` (arrays summarised unless ``full``).

    Keys: ``name, kind, shape, spacing_m, length_m, detrend, ra_m, rq_m, rms_slope,
    rms_slope_kind, rms_gradient, rms_gradient_measured, psd, asperities, roughness``;
    ``roughness`` is :meth:`TopographyDescriptors.to_roughness` in the inline form of the
    table spec (or ``None`` with ``roughness_error`` when it cannot be built).
    """
    psd = desc.psd
    asp = desc.asperities
    out: dict[str, Any] = {
        "name": name,
        "kind": desc.kind,
        "shape": list(desc.shape),
        "spacing_m": list(desc.spacing_m),
        "length_m": list(desc.length_m),
        "detrend": desc.detrend,
        "ra_m": desc.ra_m,
        "rq_m": desc.rq_m,
        "rms_slope": desc.rms_slope,
        "rms_slope_kind": "1D profile slope rms of dz/dx along x",
        "rms_gradient": desc.rms_gradient,
        "rms_gradient_measured": desc.rms_gradient_measured,
        "rms_gradient_kind": (
            "2D gradient rms sqrt(<|grad h|^2>), measured"
            if desc.rms_gradient_measured
            else "2D gradient rms estimated as sqrt(2) x rms_slope (isotropic surface)"
        ),
        "psd": {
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
        },
        "asperities": {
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
        },
    }
    if full:
        out["psd"]["q_m_inv"] = psd.q_m_inv.tolist()
        out["psd"]["spectrum"] = psd.spectrum.tolist()
        out["asperities"]["widths_m"] = asp.widths_m.tolist()
        out["asperities"]["heights_m"] = asp.heights_m.tolist()
        out["asperities"]["centres_m"] = asp.centres_m.tolist()
        out["asperities"]["valley_widths_m"] = asp.valley_widths_m.tolist()
        out["asperities"]["valley_depths_m"] = asp.valley_depths_m.tolist()
    try:
        rough = desc.to_roughness(name)
    except RoughChargeError as exc:
        out["roughness"] = None
        out["roughness_error"] = str(exc)
    else:
        assert rough.psd is not None and rough.asperities is not None
        out["roughness"] = {
            "name": rough.name,
            "ra_m": rough.ra_m,
            "rq_m": rough.rq_m,
            "shape": rough.shape,
            "rms_slope": rough.rms_slope,
            "psd": {
                "hurst": rough.psd.hurst,
                "q_min_m_inv": rough.psd.q_min_m_inv,
                "q_max_m_inv": rough.psd.q_max_m_inv,
                "micro_q_min_m_inv": rough.psd.micro_q_min_m_inv,
            },
            "asperities": {
                "count": len(rough.asperities.widths_m),
                "number_density_m2": rough.asperities.number_density_m2,
            },
        }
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


def analyze_topography(
    loaded: LoadedTopography,
    *,
    band: tuple[float, float] | None = None,
    detrend: str = "mean",
    window: str = "hann",
) -> TopographyDescriptors:
    """Descriptors of a loaded profile or map (:mod:`roughcharge.core.topography`)."""
    if loaded.heights_m.ndim == 1:
        return profile_descriptors(
            loaded.heights_m, loaded.spacing_m[0], band=band, detrend=detrend, window=window
        )
    dy, dx = loaded.spacing_m
    return map_descriptors(loaded.heights_m, (dy, dx), band=band, detrend=detrend, window=window)


def analyze_file(
    path: str | os.PathLike[str],
    spacing_m: float | None = None,
    *,
    name: str = "",
    unit: str | None = None,
    fmt: str = "auto",
    band: tuple[float, float] | None = None,
    detrend: str = "mean",
    window: str = "hann",
    full: bool = False,
) -> dict[str, Any]:
    """Read and analyse a file; the JSON-ready result of ``roughcharge analyze``.

    See :func:`descriptors_to_json` for the keys; adds ``source`` (file name, format,
    filled pixels).
    """
    loaded = load_topography(path, spacing_m, unit=unit, fmt=fmt)
    desc = analyze_topography(loaded, band=band, detrend=detrend, window=window)
    result = descriptors_to_json(desc, name=name, full=full)
    result["source"] = {
        "filename": Path(path).name,
        "format": loaded.source_format,
        "filled_pixels": loaded.filled_pixels,
    }
    return result


def analyze_bytes(
    data: bytes,
    filename: str,
    spacing_m: float | None,
    *,
    name: str = "",
    unit: str | None = None,
    band: tuple[float, float] | None = None,
    detrend: str = "mean",
    window: str = "hann",
    full: bool = False,
) -> dict[str, Any]:
    """Analyse an uploaded file (``POST /v1/roughness/analyze``).

    The format follows from ``filename``'s ending as in :func:`load_topography`; the bytes
    go to a temporary file (deleted afterwards) for SurfaceTopography. Size limits are the
    HTTP layer's business.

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
    ParameterError, TopographyError, MissingExtraError
        As :func:`analyze_file`; ``file`` for empty uploads.
    """
    if not data:
        raise ParameterError("file", "is empty")
    base = Path(filename).name or "upload"
    suffix = "".join(Path(base).suffixes)[-32:]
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
    desc = analyze_topography(loaded, band=band, detrend=detrend, window=window)
    result = descriptors_to_json(desc, name=name, full=full)
    result["source"] = {
        "filename": base,
        "format": loaded.source_format,
        "filled_pixels": loaded.filled_pixels,
    }
    return result
