"""Measured points only, form removal and the paper's slice procedure, on a corpus of
instrument files (.x3p, .gwy, .asc) generated here with SurfaceTopography's writers.

Every expected statistic is computed in this file by direct numpy / scipy on the known
measured points (its own least-squares fits), not by roughcharge.core.topography.
``python -m tests.test_topography_corpus`` prints Rq over the measured points vs the
independent value for every file.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from roughcharge.core.exceptions import ParameterError, TopographyError
from roughcharge.core.topography import (
    AUTO_CURVATURE_RATIO,
    MIN_POINTS,
    fit_sphere,
    largest_measured_rectangle,
    map_descriptors,
    profile_descriptors,
    profile_slices_descriptors,
)
from roughcharge.service.cli import main
from roughcharge.service.pipeline.topography_io import (
    MAX_UNDEFINED_FRACTION,
    AnalysisOptions,
    analyze_file,
    load_topography,
)
from scipy import optimize

from tests.test_topography import _surface_topography as _st
from tests.test_topography import persson_map, self_affine_profile

approx = functools.partial(pytest.approx, rel=1e-9, abs=0.0)
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


# ---------------------------------------------------------------------------
# independent reference computations (numpy / scipy only)
# ---------------------------------------------------------------------------


def ref_plane_residual(h: np.ndarray, valid: np.ndarray, dy: float, dx: float) -> np.ndarray:
    """h - least-squares plane a + b x + c y over the measured points (physical coordinates)."""
    j, i = np.nonzero(valid)
    a = np.column_stack([np.ones(i.size), i * dx, j * dy])
    coef = np.linalg.lstsq(a, h[valid], rcond=None)[0]
    jj, ii = np.indices(h.shape)
    return np.where(valid, h - (coef[0] + coef[1] * ii * dx + coef[2] * jj * dy), np.nan)


def ref_sphere_residual(
    h: np.ndarray, valid: np.ndarray, dy: float, dx: float, start: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Radial residual of a geometric sphere fit by scipy's trust-region solver with a
    finite-difference Jacobian, started from the true (x, y, z, R)."""
    j, i = np.nonzero(valid)
    p = np.column_stack([i * dx, j * dy, h[valid]])
    fit = optimize.least_squares(
        lambda t: np.linalg.norm(p - t[:3], axis=1) - t[3], start, method="trf", xtol=1e-15
    )
    out = np.full(h.shape, np.nan)
    out[valid] = np.linalg.norm(p - fit.x[:3], axis=1) - fit.x[3]
    return out, fit.x


def ref_map_stats(res: np.ndarray, valid: np.ndarray, dy: float, dx: float) -> dict[str, float]:
    z = res[valid]
    sx = np.diff(res, axis=1) / dx
    px = valid[:, 1:] & valid[:, :-1]
    return {
        "ra_m": float(np.mean(np.abs(z))),
        "rq_m": float(np.sqrt(np.mean(z**2))),
        "rms_slope": float(np.sqrt(np.mean(sx[px] ** 2))),
    }


# ---------------------------------------------------------------------------
# the corpus (seeded)
# ---------------------------------------------------------------------------


@dataclass
class CorpusFile:
    path: Path
    heights: np.ndarray  # h[y, x] with NaN at undefined points
    spacing: tuple[float, float]  # (dy, dx)
    expected: dict[str, float]  # independent statistics
    detrend: str
    radius_m: float | None = None


def _blobs(shape: tuple[int, int], fraction: float, seed: int) -> np.ndarray:
    """Undefined mask of random discs (dropouts) covering about ``fraction`` of the grid."""
    rng = np.random.default_rng(seed)
    ny, nx = shape
    jj, ii = np.indices(shape)
    mask = np.zeros(shape, dtype=bool)
    while mask.mean() < fraction:
        cy, cx, r = rng.uniform(0, ny), rng.uniform(0, nx), rng.uniform(2, 9)
        mask |= (jj - cy) ** 2 + (ii - cx) ** 2 < r**2
    return mask


def _write(st, path: Path, h: np.ndarray, valid: np.ndarray, dy: float, dx: float) -> None:  # type: ignore[no-untyped-def]
    ny, nx = h.shape
    data = np.ma.masked_array(np.where(valid, h, 0.0), mask=~valid)
    topo = st.Topography(data.T, (nx * dx, ny * dy), unit="m")  # ST stores heights[x, y]
    if path.suffix == ".x3p":
        topo.to_x3p(str(path))
    elif path.suffix == ".gwy":
        topo.to_gwy(str(path))
    else:  # plain-text matrix in µm with NaN for undefined points
        np.savetxt(path, np.where(valid, h, np.nan) * 1e6)


def _flat_case(
    st, path: Path, h: np.ndarray, valid: np.ndarray, spacing: tuple[float, float]
) -> CorpusFile:  # type: ignore[no-untyped-def]
    """Write a flat (tilted) map and its expected statistics after an independent plane fit."""
    dy, dx = spacing
    _write(st, path, h, valid, dy, dx)
    res = ref_plane_residual(h, valid, dy, dx)
    return CorpusFile(
        path, np.where(valid, h, np.nan), spacing, ref_map_stats(res, valid, dy, dx), "plane"
    )


def make_corpus(tmp: Path) -> list[CorpusFile]:
    """Tilted map with 30 % dropouts (.x3p), tilted map with spikes and 27 % dropouts (.gwy),
    plain-text map with 26 % missing in a band and blobs (.asc, µm), and a particle cap
    (R = 400 µm) whose steep flanks (> 35°) are undefined (.x3p)."""
    st = _st()
    out = []
    dx = dy = 1e-6
    # 1: tilt + dropouts
    h = persson_map(128, dx, 1e-30, 0.7, seed=11)[:96, :]
    h = 0.8e-6 * h / h.std()
    jj, ii = np.indices(h.shape)
    h = h + 0.1 * ii * dx - 0.05 * jj * dy + 5e-6  # a 6° tilt
    valid = ~_blobs(h.shape, 0.30, seed=1)
    out.append(_flat_case(st, tmp / "tilt_dropouts.x3p", h, valid, (dy, dx)))
    # 2: tilt + spikes + dropouts (spikes are measured points: they count)
    h = persson_map(128, dx, 1e-30, 0.5, seed=12)[:, :112]
    h = 0.5e-6 * h / h.std() + 1.5e-3 * np.indices(h.shape)[0] * dy
    rng = np.random.default_rng(2)
    spikes = rng.choice(h.size, 12, replace=False)
    h.reshape(-1)[spikes] += rng.choice([-1, 1], 12) * 20e-6
    valid = ~_blobs(h.shape, 0.27, seed=3)
    out.append(_flat_case(st, tmp / "spikes.gwy", h, valid, (dy, dx)))
    # 3: text matrix (µm, NaN = undefined): a missing band of columns plus blobs
    h = persson_map(96, dx, 1e-30, 0.8, seed=13)[:80, :]
    h = 0.3e-6 * h / h.std() + 1e-3 * np.indices(h.shape)[1] * dx
    valid = ~_blobs(h.shape, 0.18, seed=4)
    valid[:, 60:70] = False
    out.append(_flat_case(st, tmp / "band.asc", h, valid, (dy, dx)))  # %.18e µm in the file
    # 4: particle cap: sphere R + radial self-affine roughness; flanks > 35° undefined
    n, dxc, radius = 160, 3e-6, 400e-6
    # roughness rolled off at 20 µm (an asperity scale): wavelengths of the cap's size would
    # trade off against R and the centre height on a 35° cap
    rough = persson_map(n, dxc, 1e-30, 0.8, seed=14, q_roll=2 * np.pi / 20e-6)
    rough = 0.4e-6 * rough / rough.std()
    jj, ii = np.indices((n, n))
    cx, cy, cz = 0.52 * n * dxc, 0.47 * n * dxc, -150e-6
    rho2 = (ii * dxc - cx) ** 2 + (jj * dxc - cy) ** 2
    valid = rho2 < (radius * math.sin(math.radians(35.0))) ** 2
    valid &= ~_blobs((n, n), 0.02, seed=5)
    h = cz + np.sqrt(np.clip((radius + rough) ** 2 - rho2, 0.0, None))
    _write(st, tmp / "cap.x3p", h, valid, dxc, dxc)
    res, x = ref_sphere_residual(h, valid, dxc, dxc, np.array([cx, cy, cz, radius]))
    expected = ref_map_stats(res, valid, dxc, dxc)
    expected["rq_true_m"] = float(np.sqrt(np.mean(rough[valid] ** 2)))
    expected["radius_ref_m"] = float(x[3])
    out.append(
        CorpusFile(
            tmp / "cap.x3p", np.where(valid, h, np.nan), (dxc, dxc), expected, "sphere", radius
        )
    )
    return out


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> list[CorpusFile]:
    return make_corpus(tmp_path_factory.mktemp("corpus"))


def _load_kwargs(f: CorpusFile) -> dict[str, object]:
    return {"spacing_m": f.spacing[1], "unit": "um"} if f.path.suffix == ".asc" else {}


# ---------------------------------------------------------------------------
# the corpus through the file readers and the CLI's analysis
# ---------------------------------------------------------------------------


def test_corpus_undefined_fraction_and_reading(corpus: list[CorpusFile]) -> None:
    for f in corpus:
        loaded = load_topography(f.path, **_load_kwargs(f))  # type: ignore[arg-type]
        undefined = np.isnan(f.heights)
        assert loaded.undefined_pixels == int(undefined.sum())
        assert loaded.filled_pixels == 0
        np.testing.assert_array_equal(np.isnan(loaded.heights_m), undefined)
        assert loaded.undefined_fraction >= 0.25 or f.radius_m is not None, f.path.name
        np.testing.assert_allclose(loaded.heights_m[~undefined], f.heights[~undefined], rtol=1e-12)


def test_corpus_statistics_over_measured_points(corpus: list[CorpusFile]) -> None:
    for f in corpus:
        result = analyze_file(f.path, **_load_kwargs(f))  # type: ignore[arg-type]
        assert result["form"]["kind"] == f.detrend, (f.path.name, result["form"]["reason"])
        assert result["form"]["requested"] == "auto"
        assert result["rq_m"] == approx(f.expected["rq_m"], rel=1e-6), f.path.name
        assert result["ra_m"] == approx(f.expected["ra_m"], rel=1e-6), f.path.name
        assert result["rms_slope"] == approx(f.expected["rms_slope"], rel=1e-6), f.path.name
        undefined = float(np.isnan(f.heights).mean())
        assert result["undefined"]["fraction"] == approx(undefined)
        assert result["undefined_fraction"] == approx(undefined)
        assert result["n_measured"] == int((~np.isnan(f.heights)).sum())
        assert result["undefined"]["refuse_above"] == MAX_UNDEFINED_FRACTION
        assert any("undefined" in w for w in result["warnings"])  # all > 10 %
        # PSD on the largest fully measured rectangle, found here by brute force
        # PSD: the largest fully measured rectangle (checked by brute force), or, with
        # scattered gaps, the pooled long runs along x when they are longer than its sides
        region = result["psd"]["region"]
        area, rect = _brute_largest_rectangle(~np.isnan(f.heights), MIN_POINTS)
        runs = [
            len(list(g)) for row in ~np.isnan(f.heights) for k, g in itertools.groupby(row) if k
        ]
        threshold = max(MIN_POINTS, math.ceil(0.5 * max(runs)))
        shortest = min(n for n in runs if n >= threshold)
        if area and shortest <= min(rect[2], rect[3]):
            assert region["kind"].startswith("largest fully measured rectangle"), f.path.name
            nj, ni = region["shape"]
            j0, i0 = region["origin"]
            assert not np.isnan(f.heights[j0 : j0 + nj, i0 : i0 + ni]).any()
            assert nj * ni == area
            lo = 4 * 2 * np.pi / (min(nj * f.spacing[0], ni * f.spacing[1]))
        else:
            assert "pooled 1D periodograms" in region["kind"], f.path.name
            assert region["shape"] == [sum(n >= threshold for n in runs), shortest]
            lo = 4 * 2 * np.pi / (shortest * f.spacing[1])
            assert "1d-profile" in result["psd"]["spectrum_convention"]
        assert result["psd"]["band"]["q_min_m_inv"] == approx(lo)


def test_tilt_removed_plane_reported(corpus: list[CorpusFile]) -> None:
    f = corpus[0]
    result = analyze_file(f.path)
    form = result["form"]
    assert form["kind"] == "plane" and form["degree"] == 1
    assert form["radius_m"] is None
    # the plane in normalised coordinates: c_x = slope_x × (nx-1) dx / 2
    ny, nx = f.heights.shape
    # order: 1, ty, tx (FormRemoval); t = 2 i/(n-1) - 1, so c_x = slope_x (nx-1) dx / 2
    dy, dx = f.spacing
    valid = ~np.isnan(f.heights)
    j, i = np.nonzero(valid)
    coef = np.linalg.lstsq(
        np.column_stack([np.ones(i.size), i * dx, j * dy]), f.heights[valid], rcond=None
    )[0]
    assert form["coefficients_m"][2] == approx(coef[1] * (nx - 1) * dx / 2, rel=1e-8)
    assert form["coefficients_m"][1] == approx(coef[2] * (ny - 1) * dy / 2, rel=1e-8)
    assert coef[1] == approx(0.1, rel=0.05) and coef[2] == approx(-0.05, rel=0.3)  # put in
    assert form["rms_removed_m"] > 4 * result["rq_m"]
    # "mean" keeps the tilt; the old filled-pixel behaviour is gone: nothing interpolated
    assert (
        analyze_file(f.path, options=AnalysisOptions(detrend="mean"))["rq_m"] > 5 * result["rq_m"]
    )


def test_sphere_cap_radius_recovered(corpus: list[CorpusFile]) -> None:
    f = corpus[3]
    assert f.radius_m is not None
    result = analyze_file(f.path)
    form = result["form"]
    assert form["kind"] == "sphere" and form["requested"] == "auto"
    assert str(AUTO_CURVATURE_RATIO) in form["reason"]
    assert abs(form["radius_m"] / f.radius_m - 1) < 1e-3  # the 0.1 %
    assert form["radius_m"] == approx(f.expected["radius_ref_m"], rel=1e-6)
    assert result["rq_m"] == approx(f.expected["rq_m"], rel=1e-6)
    assert result["rq_m"] == approx(f.expected["rq_true_m"], rel=0.02)  # the roughness put in
    assert form["centre_m"][2] == approx(-150e-6, rel=5e-3)
    assert form["rms_removed_m"] > 20 * result["rq_m"]
    # undefined flanks: 1 - π sin²35° R² / L² = 0.28, plus 2 % dropouts
    assert 0.28 < result["undefined"]["fraction"] < 0.32


def test_paper_profiles_on_the_cap(corpus: list[CorpusFile]) -> None:
    f = corpus[3]
    result = analyze_file(f.path, name="cap", options=AnalysisOptions(profiles=5))
    prof = result["profiles"]
    assert prof["n"] == 5 and len(prof["per_profile"]) == 5
    assert prof["form"]["kind"] == "sphere"  # default with profiles
    dy = f.spacing[0]
    assert abs(prof["form"]["radius_m"] / f.radius_m - 1) < 1e-3
    # independent: each slice of the reference radial residual, its own mean removed
    h = f.heights
    valid = ~np.isnan(h)
    res, _ = ref_sphere_residual(
        np.nan_to_num(h), valid, dy, dy, np.array([0.52 * 160 * dy, 0.47 * 160 * dy, -150e-6, 4e-4])
    )
    rq = []
    for entry in prof["per_profile"]:
        line = res[entry["row"]][valid[entry["row"]]]
        line = line - line.mean()
        rq.append(float(np.sqrt(np.mean(line**2))))
        assert entry["rq_m"] == approx(rq[-1], rel=1e-5)
        assert entry["ra_m"] == approx(float(np.mean(np.abs(line))), rel=1e-5)
        assert entry["n_measured"] == int(valid[entry["row"]].sum())
    assert prof["mean"]["rq_m"] == approx(float(np.mean(rq)), rel=1e-5)
    assert prof["std"]["rq_m"] == approx(float(np.std(rq)), rel=1e-3)
    # rows through the top: each slice's measured chord >= half the longest
    chords = valid.sum(axis=1)
    assert all(chords[r] >= 0.5 * chords.max() for r in prof["rows"])
    assert prof["y_m"] == [r * dy for r in prof["rows"]]
    assert prof["psd"]["region"]["kind"].startswith("averaged spectrum of 5 slices")
    rough = prof["roughness"]
    assert rough is not None and rough["rq_m"] == approx(prof["mean"]["rq_m"])
    assert len(rough["asperities"]["widths_m"]) == prof["asperities"]["count"] >= 2


def test_refuse_and_override_many_undefined(tmp_path: Path) -> None:
    st = _st()
    h = persson_map(64, 1e-6, 1e-30, 0.7, seed=21)
    valid = np.zeros(h.shape, dtype=bool)
    valid[8:48, 10:50] = True  # 40 x 40 measured of 64 x 64: 61 % undefined
    _write(st, tmp_path / "sparse.x3p", h, valid, 1e-6, 1e-6)
    with pytest.raises(ParameterError, match="max_undefined_fraction") as info:
        analyze_file(tmp_path / "sparse.x3p")
    assert info.value.parameter == "file" and "60%" in info.value.message
    out = analyze_file(tmp_path / "sparse.x3p", options=AnalysisOptions(max_undefined_fraction=0.7))
    assert out["undefined"]["fraction"] == approx(1 - 1600 / 4096)
    res = ref_plane_residual(h, valid, 1e-6, 1e-6)
    assert out["rq_m"] == approx(ref_map_stats(res, valid, 1e-6, 1e-6)["rq_m"], rel=1e-6)
    quiet = analyze_file(
        tmp_path / "sparse.x3p",
        options=AnalysisOptions(max_undefined_fraction=1.0, warn_undefined_fraction=0.7),
    )
    assert quiet["warnings"] == []
    with pytest.raises(ParameterError) as info:
        analyze_file(tmp_path / "sparse.x3p", options=AnalysisOptions(max_undefined_fraction=2))
    assert info.value.parameter == "max_undefined_fraction"


# ---------------------------------------------------------------------------
# clear errors on broken files
# ---------------------------------------------------------------------------


def test_empty_truncated_and_foreign_files(tmp_path: Path, corpus: list[CorpusFile]) -> None:
    (tmp_path / "empty.x3p").write_bytes(b"")
    with pytest.raises(ParameterError, match=r"'empty\.x3p' is empty \(0 bytes\)") as info:
        load_topography(tmp_path / "empty.x3p")
    assert info.value.parameter == "file"
    for f, reader in ((corpus[0], "X3PReader"), (corpus[1], "GWYReader")):
        data = f.path.read_bytes()
        cut = tmp_path / f"cut{f.path.suffix}"
        cut.write_bytes(data[: len(data) // 2])
        with pytest.raises(ParameterError, match=rf"{reader}.*truncated") as info:
            load_topography(cut)
        assert info.value.parameter == "file" and "cut" in info.value.message
    (tmp_path / "noise.qq").write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ParameterError, match=r"no reader recognises it"):
        load_topography(tmp_path / "noise.qq")


def test_cli_profiles_and_errors(
    corpus: list[CorpusFile], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    f = corpus[3]
    assert main(["analyze", str(f.path), "--profiles", "3", "--name", "pe"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["profiles"]["n"] == 3 and out["profiles"]["roughness"]["name"] == "pe"
    assert main(["analyze", str(f.path), "--profiles", "100000"]) == 2
    assert "--profiles" in capsys.readouterr().err
    assert main(["analyze", str(f.path), "--detrend", "polynomial"]) == 2
    assert "--degree" in capsys.readouterr().err
    assert main(["analyze", str(f.path), "--detrend", "polynomial", "--degree", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["form"]["kind"] == "polynomial"
    (tmp_path / "empty.x3p").write_bytes(b"")
    assert main(["analyze", str(tmp_path / "empty.x3p")]) == 2
    err = capsys.readouterr().err
    assert "FILE" in err and "empty" in err and err.count("\n") == 1


def test_api_upload_corpus(corpus: list[CorpusFile], tmp_path: Path) -> None:
    from tests.test_service_api import make_client

    f = corpus[3]
    with make_client(tmp_path / "store") as client:
        r = client.post(
            "/v1/roughness/analyze",
            files={"file": ("cap.x3p", f.path.read_bytes(), "application/octet-stream")},
            data={"profiles": "4", "name": "cap-scan"},
        )
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["form"]["kind"] == "sphere"
        assert body["rq_m"] == approx(f.expected["rq_m"], rel=1e-6)
        assert body["preset"]["name"] == "cap-scan"
        assert body["preset"]["rq_m"] == approx(body["profiles"]["mean"]["rq_m"])
        assert "widths_m" not in body["profiles"]["asperities"]
        r = client.post(
            "/v1/roughness/analyze",
            files={"file": ("short.x3p", b"PK", "application/octet-stream")},
        )
        assert r.status_code == 422 and r.json()["field"] == "file"
        r = client.post(
            "/v1/roughness/analyze",
            files={"file": ("cap.x3p", f.path.read_bytes()[:500], "application/octet-stream")},
        )
        assert r.status_code == 422 and r.json()["field"] == "file"
        assert "X3PReader" in r.json()["detail"]
        r = client.post(
            "/v1/roughness/analyze",
            files={"file": ("cap.x3p", f.path.read_bytes(), "application/octet-stream")},
            data={"max_undefined_fraction": "0.2"},
        )
        assert r.status_code == 422 and r.json()["field"] == "file"
        r = client.post(
            "/v1/roughness/analyze",
            files={"file": ("cap.x3p", f.path.read_bytes(), "application/octet-stream")},
            data={"detrend": "cubic"},
        )
        assert r.status_code == 422 and r.json()["field"] == "detrend"


# ---------------------------------------------------------------------------
# core: masked statistics, fits and regions against direct computations
# ---------------------------------------------------------------------------


def _brute_largest_rectangle(valid: np.ndarray, min_side: int) -> tuple[int, tuple[int, ...]]:
    """Largest all-True rectangle by prefix sums over every (top, bottom) row pair."""
    ny, nx = valid.shape
    best: tuple[int, tuple[int, ...]] = (0, ())
    for top in range(ny):
        cols = np.ones(nx, dtype=bool)
        for bottom in range(top, ny):
            cols &= valid[bottom]
            height = bottom - top + 1
            if height < min_side:
                continue
            run = 0
            for i, ok in enumerate(cols):
                run = run + 1 if ok else 0
                if run >= min_side and run * height > best[0]:
                    best = (run * height, (top, i - run + 1, height, run))
    return best


def test_largest_rectangle_matches_brute_force() -> None:
    rng = np.random.default_rng(5)
    for trial in range(30):
        valid = rng.random((14, 17)) > rng.uniform(0.02, 0.2)
        side = int(rng.integers(1, 4))
        rect = largest_measured_rectangle(valid, side)
        area, _ = _brute_largest_rectangle(valid, side)
        if area == 0:
            assert rect is None
            continue
        assert rect is not None, trial
        j0, i0, nj, ni = rect
        assert nj * ni == area and min(nj, ni) >= side
        assert valid[j0 : j0 + nj, i0 : i0 + ni].all()
    assert largest_measured_rectangle(np.zeros((40, 40), dtype=bool)) is None


def test_masked_profile_against_numpy() -> None:
    dx = 0.5e-6
    z = self_affine_profile(600, dx, 0.7, seed=31) + 3e-4 * np.arange(600) * dx
    valid = np.ones(600, dtype=bool)
    valid[100:130] = valid[300:420] = False
    valid[np.random.default_rng(0).choice(600, 40, replace=False)] = False
    garbage = np.where(valid, z, 1.0)  # values under the mask must not matter
    d = profile_descriptors(np.ma.masked_array(garbage, ~valid), dx, detrend="linear")
    i = np.nonzero(valid)[0]
    res = z[valid] - np.polyval(np.polyfit(i * dx, z[valid], 1), i * dx)
    assert d.rq_m == approx(float(np.sqrt(np.mean(res**2))), rel=1e-9)
    assert d.ra_m == approx(float(np.mean(np.abs(res))), rel=1e-9)
    full = np.full(600, np.nan)
    full[valid] = res
    pairs = valid[1:] & valid[:-1]
    assert d.rms_slope == approx(float(np.sqrt(np.mean((np.diff(full)[pairs] / dx) ** 2))))
    assert d.n_measured == int(valid.sum()) and d.undefined_fraction == approx(1 - valid.mean())
    # PSD region: the longest run of measured points
    runs = [len(list(g)) for k, g in itertools.groupby(valid) if k]
    assert d.psd.region_shape == (max(runs),)
    # the same with different garbage under the mask
    d2 = profile_descriptors(
        np.ma.masked_array(np.where(valid, z, -5.0), ~valid), dx, detrend="linear"
    )
    assert d2.rq_m == d.rq_m and d2.psd.hurst == d.psd.hurst


def test_asperities_cut_by_gaps_are_dropped() -> None:
    lam, per = 40e-6, 64
    dx = lam / per
    x = np.arange(20 * per) * dx
    z = 1e-6 * np.sin(2 * np.pi * x / lam + 0.4)
    full = profile_descriptors(z, dx)
    valid = np.ones(z.size, dtype=bool)
    valid[5 * per + 10 : 7 * per + 10] = False  # two whole periods: the mean line stays
    gap = profile_descriptors(np.ma.masked_array(z, ~valid), dx)
    # every asperity left is one of the full profile's (same width), none invented
    for w, c in zip(gap.asperities.widths_m, gap.asperities.centres_m[:, 0], strict=True):
        k = int(np.argmin(np.abs(full.asperities.centres_m[:, 0] - c)))
        assert abs(full.asperities.centres_m[k, 0] - c) < 1e-12
        assert full.asperities.widths_m[k] == approx(w, rel=1e-9)
        assert not (5 * per + 10) * dx - lam / 2 < c < (7 * per + 10) * dx + lam / 2
    lost = full.asperities.count - gap.asperities.count
    assert 2 <= lost <= 4  # the excursions inside or cut by the gap, nothing invented
    assert gap.asperities.number_density_m == approx(1 / lam, rel=1e-3)


def test_masked_map_gradient_and_invariance() -> None:
    dx = 1e-6
    h = persson_map(64, dx, 1e-30, 0.6, seed=41)
    valid = ~_blobs(h.shape, 0.25, seed=9)
    d = map_descriptors(np.ma.masked_array(np.where(valid, h, 7.0), ~valid), dx, detrend="mean")
    res = np.where(valid, h - h[valid].mean(), np.nan)
    sx, sy = np.diff(res, axis=1) / dx, np.diff(res, axis=0) / dx
    g2 = sx[:-1, :] ** 2 + sy[:, :-1] ** 2
    assert d.rms_gradient == approx(float(np.sqrt(np.nanmean(g2))), rel=1e-9)
    assert d.rq_m == approx(float(np.sqrt(np.nanmean(res**2))), rel=1e-9)
    assert d.asperities.fraction_above_mean == approx(float(np.mean(res[valid] > 0)))


def test_psd_with_gaps_keeps_the_hurst_exponent() -> None:
    """Both gap estimators recover the H of a self-affine map (full map: the reference)."""
    dx, hurst = 1e-6, 0.6
    h = persson_map(256, dx, 1e-30, hurst, seed=71)
    full = map_descriptors(h, dx)
    jj, ii = np.indices(h.shape)
    disc = (ii - 128) ** 2 + (jj - 120) ** 2 < 120**2  # 30 % undefined outside a disc
    d_rect = map_descriptors(np.ma.masked_array(h, ~disc), dx)
    assert d_rect.psd.region.startswith("largest fully measured rectangle")
    blobs = ~_blobs(h.shape, 0.2, seed=8)
    d_runs = map_descriptors(np.ma.masked_array(h, ~blobs), dx)
    assert "pooled 1D periodograms" in d_runs.psd.region
    assert abs(full.psd.hurst - hurst) < 0.05
    assert abs(d_rect.psd.hurst - hurst) < 0.1 and abs(d_runs.psd.hurst - hurst) < 0.1


def test_polynomial_and_circle_forms() -> None:
    dx = 1e-6
    n = 400
    z0 = self_affine_profile(n, dx, 0.8, seed=51) * 0.1
    t = np.linspace(-1, 1, n)
    cubic = 2e-6 * t**3 - 1e-6 * t**2 + 3e-7 * t + 4e-6
    d = profile_descriptors(z0 + cubic, dx, detrend="polynomial", degree=3)
    ref = z0 - np.polyval(np.polyfit(t, z0, 3), t)
    assert d.rq_m == approx(float(np.sqrt(np.mean(ref**2))), rel=1e-8)
    assert d.form.kind == "polynomial" and d.form.degree == 3
    np.testing.assert_allclose(
        d.form.coefficients, np.polyfit(t, z0 + cubic, 3)[::-1], rtol=1e-8, atol=1e-20
    )
    # circle (profile "sphere"): a 1D scan over a particle's top
    r = 300e-6
    x = np.arange(n) * dx
    arc = np.sqrt(r**2 - (x - 0.45 * n * dx) ** 2) + z0
    d = profile_descriptors(arc, dx, detrend="auto")
    # a 1D arc of 94° with self-affine roughness: R to 0.2 % (the 2D cap test: 0.1 %)
    assert d.form.kind == "sphere" and abs(d.form.radius_m / r - 1) < 2e-3  # type: ignore[operator]
    _, radius = fit_sphere(np.column_stack([x, arc]))
    assert d.form.radius_m == radius
    with pytest.raises(ParameterError, match="degree"):
        profile_descriptors(arc, dx, detrend="polynomial")
    with pytest.raises(ParameterError, match="degree"):
        profile_descriptors(arc, dx, detrend="plane", degree=2)
    with pytest.raises(ParameterError, match="degree"):
        profile_descriptors(arc, dx, detrend="polynomial", degree=20)


def test_slices_validation() -> None:
    h = persson_map(64, 1e-6, 1e-30, 0.6, seed=61)
    with pytest.raises(ParameterError, match="profiles"):
        profile_slices_descriptors(h, 1e-6, 0)
    with pytest.raises(ParameterError, match="profiles"):
        profile_slices_descriptors(h, 1e-6, 65, detrend="plane")
    valid = np.zeros(h.shape, dtype=bool)
    valid[:, :20] = True
    with pytest.raises(TopographyError, match="psd"):
        map_descriptors(np.ma.masked_array(h, ~valid), 1e-6)


def _table(tmp: Path) -> None:
    """Print Rq over the measured points (analyze) vs the independent value, per file, and
    what filling the gaps by SurfaceTopography's harmonic interpolation (the former
    behaviour) gives for the same form removal."""
    head = (
        "file",
        "undefined",
        "form",
        "Rq analyze (m)",
        "Rq numpy (m)",
        "rel diff",
        "filled/meas",
    )
    print(" ".join(f"{h:>16}" for h in head))
    st = _st()
    for f in make_corpus(tmp):
        r = analyze_file(f.path, **_load_kwargs(f))  # type: ignore[arg-type]
        rel = r["rq_m"] / f.expected["rq_m"] - 1
        dy, dx = f.spacing
        ny, nx = f.heights.shape
        topo = st.Topography(np.ma.masked_invalid(f.heights).T, (nx * dx, ny * dy))
        filled = np.asarray(topo.interpolate_undefined_data().heights()).T
        all_valid = np.ones(filled.shape, dtype=bool)
        if f.radius_m is None:
            res = ref_plane_residual(filled, all_valid, dy, dx)
        else:
            start = np.array([0.52 * nx * dx, 0.47 * ny * dy, -150e-6, f.radius_m])
            res, _ = ref_sphere_residual(filled, all_valid, dy, dx, start)
        ratio = float(np.sqrt(np.mean(res**2))) / f.expected["rq_m"]
        row = (
            f.path.name,
            f"{r['undefined']['fraction']:.3f}",
            r["form"]["kind"],
            f"{r['rq_m']:.9e}",
            f"{f.expected['rq_m']:.9e}",
            f"{rel:.1e}",
            f"{ratio:.3f}",
        )
        print(" ".join(f"{c:>16}" for c in row))
        print(f"{'':>16} psd: {r['psd']['region']['kind']} {r['psd']['region']['shape']}")
        if f.radius_m is not None:
            print(
                f"{'':>16} radius {r['form']['radius_m']:.6e} m vs true {f.radius_m:.6e} m "
                f"({r['form']['radius_m'] / f.radius_m - 1:+.1e}); Rq of the roughness put in "
                f"{f.expected['rq_true_m']:.6e} m"
            )


if __name__ == "__main__":
    import tempfile
    import warnings

    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as tmpdir:
        _table(Path(tmpdir))
