"""The service's OpenAPI document made to say what the service enforces.

FastAPI's generated schema is post-processed once per app:

* the limits of this process's settings appear as JSON-Schema bounds: ``maxItems`` of the
  collision arrays (``max_batch``), ``maximum`` of grid points per axis (``max_n``), of
  ``surfaces`` (``max_surfaces``) and of ``seed``, the grid value ranges;
* every 4xx/5xx response of every operation is the error model
  (:class:`roughcharge.service.api.app.ErrorModel`, ``#/components/schemas/Error``), and the
  statuses the middleware and handlers produce (413 for bodies, 422 for parameters, 401 for
  writes, 429 for build queues, 503/507 for store writes, 501 for uploads needing an extra)
  are listed on the operations that can answer them;
* the inline JSON schema of ``POST /v1/tables/{id}/charge`` is a named component
  (``ChargeRequest``).
"""

from __future__ import annotations

import copy
from typing import Any

ERROR_REF = {"$ref": "#/components/schemas/Error"}

_STATUS_TEXT = {
    "400": "bad request",
    "401": "API key missing or wrong",
    "404": "unknown name or id",
    "408": "the request body stalled (no part of it within body_timeout_s)",
    "409": "conflict (table not built yet, or a built-in name)",
    "413": "request body or upload too large",
    "415": "unsupported content type",
    "422": "invalid input (field and index named)",
    "429": "build queue full, or every analysis slot busy: retry after Retry-After seconds",
    "501": "a feature whose optional extra the server lacks (the extra is named)",
    "503": "shutting down or the store is not writable: retry later",
    "507": "the store is full: nothing was saved",
}

_WRITES = {
    ("post", "/v1/tables"),
    ("post", "/v1/materials"),
    ("post", "/v1/roughness"),
    ("post", "/v1/roughness/analyze"),
    ("post", "/v1/charge"),
}
_QUEUED = {("post", "/v1/tables"), ("post", "/v1/charge")}
_STORE_WRITES = {
    ("post", "/v1/materials"),
    ("post", "/v1/roughness"),
    ("post", "/v1/roughness/analyze"),
    ("post", "/v1/calibrations"),
    ("post", "/v1/tables"),
    ("post", "/v1/charge"),
}
_UPLOADS = {("post", "/v1/roughness/analyze")}
_COLLISION_ARRAYS = ("normal_velocity_m_s", "radius_m", "charge_C")


def _array_variants(prop: dict[str, Any]) -> list[dict[str, Any]]:
    """The array schemas of a property (itself, or the array members of an anyOf)."""
    if prop.get("type") == "array":
        return [prop]
    return [v for v in prop.get("anyOf", ()) if v.get("type") == "array"]


def _bound_collisions(schema: dict[str, Any], max_batch: int) -> None:
    for name in _COLLISION_ARRAYS:
        prop = schema.get("properties", {}).get(name)
        if prop is None:
            continue
        for arr in _array_variants(prop):
            arr["minItems"] = 1
            arr["maxItems"] = max_batch


def _bound_spec(schemas: dict[str, Any], limits: Any) -> None:
    grid = schemas.get("GridRange", {}).get("properties", {})
    if "n" in grid:
        grid["n"].update(minimum=2, maximum=limits.max_n)
    lo = min(limits.velocity_m_s[0], limits.radius_m[0])
    hi = max(limits.velocity_m_s[1], limits.radius_m[1])
    for key in ("min", "max"):
        if key in grid:
            grid[key].update(exclusiveMinimum=0.0, minimum=lo, maximum=hi)
    spec = schemas.get("TableSpec", {}).get("properties", {})
    if "surfaces" in spec:
        spec["surfaces"].update(minimum=1, maximum=limits.max_surfaces)
    if "seed" in spec:
        spec["seed"].update(minimum=0, maximum=limits.max_seed)
    for axis in ("velocity_m_s", "radius_m"):
        for arr in _array_variants(spec.get(axis, {})):
            arr.update(minItems=1, maxItems=limits.max_n)
        for variant in spec.get(axis, {}).get("oneOf", spec.get(axis, {}).get("anyOf", ())):
            if variant.get("type") == "array":
                variant.update(minItems=1, maxItems=limits.max_n)


def _documented_errors(method: str, path: str, op: dict[str, Any]) -> set[str]:
    """Error statuses an operation can answer (beyond those its route declares)."""
    statuses: set[str] = set()
    if op.get("parameters") or "requestBody" in op:
        statuses.add("422")
    if "requestBody" in op:
        statuses |= {"408", "413"}
    if (method, path) in _WRITES:
        statuses.add("401")
    if (method, path) in _QUEUED:
        statuses |= {"429", "503"}
    if (method, path) in _STORE_WRITES:
        statuses |= {"503", "507"}
    if (method, path) in _UPLOADS:
        statuses |= {"413", "429", "501"}
    if path.endswith("/charge") and "{" in path:
        statuses.add("415")
    return statuses


def truthful_openapi(
    schema: dict[str, Any], *, max_batch: int, limits: Any, error_schema: Any
) -> dict[str, Any]:
    """Post-process FastAPI's OpenAPI document (see the module docstring); returns a copy.

    Parameters
    ----------
    schema : dict
        ``FastAPI.openapi()``'s document.
    max_batch : int
        Most collisions of one charge request.
    limits : roughcharge.service.pipeline.spec.SpecLimits
        This process's table-spec limits.
    error_schema : dict
        JSON schema of the error document.
    """
    doc = copy.deepcopy(schema)
    schemas: dict[str, Any] = doc.setdefault("components", {}).setdefault("schemas", {})
    schemas.pop("HTTPValidationError", None)
    schemas.pop("ValidationError", None)
    schemas["Error"] = error_schema
    charge_op = doc.get("paths", {}).get("/v1/tables/{table_id}/charge", {}).get("post")
    if charge_op is not None:
        content = charge_op.get("requestBody", {}).get("content", {})
        inline = content.get("application/json", {}).get("schema")
        if inline is not None and "$ref" not in inline:
            inline = dict(inline)
            for name, sub in inline.pop("$defs", {}).items():
                schemas.setdefault(name, sub)
            schemas["ChargeRequest"] = inline
            content["application/json"]["schema"] = {"$ref": "#/components/schemas/ChargeRequest"}
    for name in ("ChargeRequest", "InlineChargeRequest"):
        if name in schemas:
            _bound_collisions(schemas[name], max_batch)
    _bound_spec(schemas, limits)
    for path, item in doc.get("paths", {}).items():
        for method, op in item.items():
            if not isinstance(op, dict) or "responses" not in op:
                continue
            responses: dict[str, Any] = op["responses"]
            for status in _documented_errors(method, path, op):
                responses.setdefault(status, {"description": _STATUS_TEXT[status]})
            for status, resp in responses.items():
                if status.startswith(("4", "5")):
                    resp["content"] = {"application/json": {"schema": ERROR_REF}}
                    if not resp.get("description") or resp["description"] == "Validation Error":
                        resp["description"] = _STATUS_TEXT.get(status, "error")
    return doc
