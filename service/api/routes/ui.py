"""The web page at ``/`` and a table's figure.

``GET /``
    One static HTML page (``service/api/page.html``: plain HTML and JavaScript, no CDN, no build
    step) that lists the tables in the store with their status and build progress and plots a
    table's curves as inline SVG from ``GET /v1/tables/{id}/download?format=json``: real contact
    area against normal impact velocity per radius with the ensemble's q05–q95 band, the charge
    of an uncharged impact, and the validity fraction (load fraction beyond Hertz), with
    download links and the spec.
``GET /redoc``
    ReDoc from fastapi-offline's bundle with its one CDN fetch (a logo) removed.
``GET /v1/tables/{table_id}/figure?format=svg|png``
    The same three panels as a file for scripts (matplotlib, the ``plots`` extra; 501 naming the
    extra without it).
"""

from __future__ import annotations

import functools
import io
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.openapi.docs import get_redoc_html
from fastapi.responses import HTMLResponse
from roughcharge.core.exceptions import MissingExtraError
from roughcharge.service.api.deps import StateDep
from roughcharge.service.api.tables import ready_table

router = APIRouter(tags=["tables"])

FIGURE_MEDIA = {"svg": "image/svg+xml", "png": "image/png"}


def page_html() -> str:
    """The page's HTML (package data of ``roughcharge.service.api``)."""
    return resources.files("roughcharge.service.api").joinpath("page.html").read_text("utf-8")


@router.get("/", include_in_schema=False, response_class=HTMLResponse)
def page() -> HTMLResponse:
    """The tables page (links to ``/docs`` and ``/redoc``)."""
    return HTMLResponse(page_html(), headers={"Cache-Control": "no-cache"})


REDOC_JS = "/docs-assets/redoc.standalone.js"
_REDOC_CDN_LOGO = b'src:"https://cdn.redoc.ly/redoc/logo-mini.svg"'


@functools.cache
def redoc_bundle() -> bytes:
    """fastapi-offline's ReDoc bundle with its one network fetch removed: the sidebar's
    "API docs by Redocly" logo from ``cdn.redoc.ly`` becomes an empty image (its error handler
    then hides it), so ``/redoc`` loads nothing from outside the service."""
    import fastapi_offline

    data = (Path(fastapi_offline.__file__).parent / "static" / "redoc.standalone.js").read_bytes()
    return data.replace(_REDOC_CDN_LOGO, b'src:"data:,"')


@router.get("/redoc", include_in_schema=False, response_class=HTMLResponse)
def redoc(request: Request) -> HTMLResponse:
    """ReDoc from the service's own assets (no CDN, no web fonts)."""
    root = request.scope.get("root_path", "")
    return get_redoc_html(
        openapi_url=f"{root}/openapi.json",
        title="roughcharge - ReDoc",
        redoc_js_url=f"{root}{REDOC_JS}",
        redoc_favicon_url=f"{root}/static-offline-docs/favicon.png",
        with_google_fonts=False,
    )


@router.get(REDOC_JS, include_in_schema=False)
def redoc_js() -> Response:
    """The patched ReDoc bundle (:func:`redoc_bundle`)."""
    return Response(
        redoc_bundle(),
        media_type="text/javascript",
        headers={"Cache-Control": "public, max-age=86400"},
    )


def _slice(arrays: Any, name: str) -> np.ndarray | None:
    """(radius, velocity) values of ``name``: the middle ``radius_b_m`` for pair tables."""
    if name not in arrays:
        return None
    values = np.asarray(arrays[name], dtype=np.float64)
    if "radius_b_m" in arrays:
        values = values[:, len(arrays["radius_b_m"]) // 2, :]
    return values


def render_figure(table: Any, fmt: str) -> bytes:
    """Real contact area (mean, q05–q95), |Δq₀| and the validity fraction against velocity,
    one curve per radius, as SVG or PNG bytes.

    Raises
    ------
    MissingExtraError
        Without matplotlib (the ``plots`` extra).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise MissingExtraError("table figures", "plots", "matplotlib") from exc
    arrays = table.arrays
    u = np.asarray(arrays["velocity_m_s"], dtype=np.float64)
    radii = np.asarray(arrays["radius_m"], dtype=np.float64)
    area = _slice(arrays, "real_contact_area_m2_mean")
    lo, hi = _slice(arrays, "real_contact_area_m2_q05"), _slice(arrays, "real_contact_area_m2_q95")
    dq = _slice(arrays, "impact_charge_C_mean")
    valid = _slice(arrays, "beyond_hertz_load_fraction_mean")
    fig = Figure(figsize=(12, 3.8), layout="constrained")
    axes = fig.subplots(1, 3)
    for i, r in enumerate(radii):
        label = f"r = {r * 1e6:.3g} µm"
        assert area is not None
        (line,) = axes[0].loglog(u, area[i], marker="o", ms=3, label=label)
        if lo is not None and hi is not None:
            axes[0].fill_between(u, lo[i], hi[i], color=line.get_color(), alpha=0.15, lw=0)
        if dq is not None:
            axes[1].loglog(u, np.abs(dq[i]), marker="o", ms=3, label=label)
        if valid is not None:
            axes[2].semilogx(u, valid[i], marker="o", ms=3, label=label)
    titles = (
        ("real contact area (mean, q05–q95)", "A_r (m²)"),
        ("charge of an uncharged impact", "|Δq₀| (C)"),
        ("validity: load fraction beyond Hertz", "fraction (1)"),
    )
    for ax, (title, ylabel) in zip(axes, titles, strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("normal impact velocity u (m/s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
    axes[2].set_ylim(0, 1)
    axes[0].legend(fontsize=8)
    suffix = ""
    if "radius_b_m" in arrays:
        rb = float(arrays["radius_b_m"][len(arrays["radius_b_m"]) // 2])
        suffix = f" (particle-particle, r_b = {rb * 1e6:.3g} µm)"
    fig.suptitle(f"table {table.table_id}{suffix}", fontsize=10)
    out = io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # SVG text stays text
        fig.savefig(out, format=fmt, metadata={"Date": None} if fmt == "svg" else None)
    return out.getvalue()


@router.get(
    "/v1/tables/{table_id}/figure",
    summary="A table's curves as a figure (SVG or PNG)",
    response_class=Response,
    responses={
        200: {"content": {"image/svg+xml": {}, "image/png": {}}},
        404: {"description": "unknown table id"},
        409: {"description": "table not built yet"},
        501: {"description": "the server lacks matplotlib (extra 'plots')"},
    },
)
async def figure(
    table_id: str,
    state: StateDep,
    format: Annotated[
        Literal["svg", "png"], Query(description="svg (vector) or png (raster, 100 dpi)")
    ] = "svg",
) -> Response:
    """Real contact area (ensemble mean and q05–q95 band), the charge of an uncharged impact and
    the validity fraction against normal impact velocity, one curve per radius (pair tables:
    at the middle radius_b)."""
    table = await ready_table(state, table_id)
    data = await run_in_threadpool(render_figure, table, format)
    headers = {"Content-Disposition": f'inline; filename="{table_id}.{format}"'}
    return Response(data, media_type=FIGURE_MEDIA[format], headers=headers)
