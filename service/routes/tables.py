"""``/v1/tables``: cached table builds, their status and downloads.

``POST /v1/tables`` takes the table spec of issue 3 (:class:`service.spec.TableSpec`) and
answers ``200 {"id", "status": "ready", ...}`` when the store holds the table, else
``202 {"id", "status": "queued"|"building", ...}`` with ``Location: /v1/tables/{id}``.
Identical concurrent requests share one build (:class:`service.jobs.BuildManager`).

Downloads are immutable (the id is a content hash of the normalised spec and model
version): ``ETag: "<id>"``, ``Cache-Control: public, max-age=31536000, immutable``, and
``304 Not Modified`` for a matching ``If-None-Match``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Header, Query, Response
from fastapi.concurrency import run_in_threadpool

from service.deps import ServiceState, StateDep, WriteAuth
from service.routes.charge import ID_RE, not_found, ready_table
from service.spec import TableSpec

router = APIRouter(prefix="/v1/tables", tags=["tables"])

CACHE_CONTROL = "public, max-age=31536000, immutable"
MEDIA = {
    "npz": "application/octet-stream",
    "json": "application/json",
    "csv": "text/csv; charset=utf-8",
    "zip": "application/zip",
    "tar.gz": "application/gzip",
}


def _links(table_id: str) -> dict[str, str]:
    base = f"/v1/tables/{table_id}"
    return {"self": base, "download": f"{base}/download?format=npz", "charge": f"{base}/charge"}


def _spec_doc(state: ServiceState, table_id: str, table: Any | None) -> Any:
    text = state.specs.get(table_id)
    if text is None and table is not None:
        text = table.spec_json
    if text is None:
        return None
    try:
        return json.loads(text)
    except ValueError:
        return text


def table_document(state: ServiceState, table_id: str, table: Any | None = None
                   ) -> dict[str, Any]:
    """Status document of a table: status, progress, spec and (when ready) its metadata."""
    job = state.builds.get(table_id)
    doc: dict[str, Any] = {"id": table_id}
    if table is not None:
        doc.update({"status": "ready", "progress": 1.0})
        summary = _jsonable(table.summary())
        if isinstance(summary, dict):
            for key, value in summary.items():
                doc.setdefault(key, value)
        if job is not None:
            doc["message"] = job.message  # e.g. "built by another process" (shared store)
        if job is not None and job.build_seconds is not None:
            doc["build_seconds"] = job.build_seconds
        else:
            record = state.store.get_json("builds", table_id)
            doc["build_seconds"] = (record.get("build_seconds")
                                    if isinstance(record, dict) else None)
    elif job is not None:
        doc.update({"status": job.status, "progress": job.progress, "message": job.message,
                    "build_seconds": job.build_seconds})
        if job.error is not None:
            doc["reason"] = job.error
    doc["spec"] = _spec_doc(state, table_id, table)
    doc["links"] = _links(table_id)
    return doc


def _jsonable(value: Any) -> Any:
    """Replace non-finite floats by None and numpy scalars/arrays by Python values."""
    import math

    import numpy as np

    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _build_callable(state: ServiceState, spec: Any, registry: Any) -> Callable[..., Any]:
    from service.builder import build_table

    workers = max(1, state.settings.workers)
    limits = state.limits

    def build(progress: Callable[[float, str], None], map_batches: Any) -> Any:
        return build_table(spec, registry, progress=progress, map_batches=map_batches,
                           workers=workers, limits=limits)

    return build


async def submit_spec(state: ServiceState, data: Any, *, authorize: Callable[[], None]
                      ) -> tuple[dict[str, Any], bool]:
    """Validate a spec and get its table: from the store, a running build, or a new one.

    ``authorize`` is called before a new build is started (it raises 401 without a key).

    Returns
    -------
    (dict, bool)
        The status document and whether it is ready.
    """
    from service.spec import normalized_spec_json, table_id, validate_spec

    registry = state.registry()
    spec = validate_spec(data, state.limits, registry)
    tid = table_id(spec, registry)
    if tid not in state.specs:
        state.specs[tid] = normalized_spec_json(spec, registry)
    table = state.tables.get(tid) or await run_in_threadpool(state.load_table, tid)
    if table is not None:
        state.metrics.cache(hit=True)
        return table_document(state, tid, table), True
    job = state.builds.get(tid)
    if job is None or job.status not in ("queued", "building"):
        authorize()
    job, created = state.builds.submit(tid, _build_callable(state, spec, registry))
    if job.status == "ready":
        state.metrics.cache(hit=True)
        table = await run_in_threadpool(state.load_table, tid)
        return table_document(state, tid, table), table is not None
    if created:
        state.metrics.cache(hit=False)
    return table_document(state, tid), False


@router.post(
    "",
    summary="Request a table (cached or built)",
    status_code=200,
    responses={202: {"description": "queued or building; poll the Location"},
               401: {"description": "API key missing or wrong"},
               422: {"description": "invalid spec (field named)"}},
)
async def post_table(
    state: StateDep,
    _auth: WriteAuth,
    spec: Annotated[TableSpec, Body(description="table spec (issue 3)")],
    response: Response,
) -> dict[str, Any]:
    """200 with the table when the store has it, else 202 and a build (shared with any
    identical request in flight)."""
    doc, ready = await submit_spec(state, spec, authorize=lambda: None)
    if not ready:
        response.status_code = 202
        response.headers["Location"] = f"/v1/tables/{doc['id']}"
    return doc


@router.get("", summary="List tables")
def list_tables(state: StateDep) -> list[dict[str, Any]]:
    """Ids in the store (ready) and builds known to this process (any state)."""
    out: dict[str, dict[str, Any]] = {}
    for tid in state.store.list_ids():
        out[tid] = {"id": tid, "status": "ready", "links": _links(tid)}
    for job in state.builds.jobs():
        if job.id not in out:
            out[job.id] = {"id": job.id, "status": job.status, "progress": job.progress,
                           "links": _links(job.id)}
    return list(out.values())


@router.get("/{table_id}", summary="Table status and metadata",
            responses={404: {"description": "unknown table id"}})
async def get_table(table_id: str, state: StateDep) -> dict[str, Any]:
    """Status (``queued``, ``building``, ``ready``, ``failed`` with ``reason``), progress
    0..1 and, when ready, the metadata (spec, achieved Ra/Rq, versions, build seconds)."""
    if not ID_RE.match(table_id):
        raise not_found(table_id)
    job = state.builds.get(table_id)
    if job is not None and job.status in ("queued", "building", "failed"):
        return table_document(state, table_id)
    table = await run_in_threadpool(state.load_table, table_id)
    if table is None:  # unknown, or its file vanished / failed its checksum (set aside)
        raise not_found(table_id)
    return table_document(state, table_id, table)


def _etag_matches(header: str | None, table_id: str) -> bool:
    if not header:
        return False
    for tag in header.split(","):
        tag = tag.strip()
        if tag == "*":
            return True
        if tag.startswith("W/"):
            tag = tag[2:]
        if tag.strip('"') == table_id:
            return True
    return False


def _render(table: Any, fmt: str, archive: str) -> tuple[bytes, str, str]:
    from service import tablefile

    tid = table.table_id
    if fmt == "npz":
        return tablefile.table_to_npz_bytes(table), MEDIA["npz"], f"{tid}.npz"
    if fmt == "json":
        return tablefile.export_json(table), MEDIA["json"], f"{tid}.json"
    if fmt == "csv":
        return tablefile.export_csv(table), MEDIA["csv"], f"{tid}.csv"
    data = tablefile.export_openfoam_archive(table, archive)
    return data, MEDIA[archive], f"{tid}-openfoam.{archive}"


@router.get(
    "/{table_id}/download",
    summary="Download a table",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}, "application/json": {},
                                 "text/csv": {}, "application/zip": {}, "application/gzip": {}}},
               304: {"description": "not modified (If-None-Match matched the ETag)"},
               404: {"description": "unknown table id"},
               409: {"description": "table not built yet"}},
)
async def download(
    table_id: str,
    state: StateDep,
    format: Annotated[Literal["npz", "json", "csv", "openfoam"], Query(
        description="npz (canonical), json, csv (long form) or openfoam "
                    "(interpolation2DTable files, x = radius_m, y = velocity, in an archive)")
    ] = "npz",
    archive: Annotated[Literal["zip", "tar.gz"], Query(
        description="archive type of format=openfoam")] = "zip",
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """The table file; ``ETag`` = the id, immutable caching, ``304`` on ``If-None-Match``."""
    headers = {"ETag": f'"{table_id}"', "Cache-Control": CACHE_CONTROL}
    table = await ready_table(state, table_id)
    if _etag_matches(if_none_match, table_id):
        return Response(status_code=304, headers=headers)
    key = (table_id, format, archive if format == "openfoam" else "")
    cached = state.exports.get(key)
    if cached is None:
        cached = await run_in_threadpool(_render, table, format, archive)
        state.exports.put(key, cached)
    data, media, filename = cached
    headers["Content-Disposition"] = f'attachment; filename="{filename}"'
    return Response(data, media_type=media, headers=headers)
