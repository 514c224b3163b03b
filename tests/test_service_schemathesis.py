"""Schemathesis over the service's own OpenAPI schema: generated requests for every
operation, zero server errors (``not_a_server_error``). Bounded examples, in-process ASGI."""

from __future__ import annotations

import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings
from roughcharge.service.api.app import create_app
from roughcharge.service.api.settings import Settings
from schemathesis.checks import not_a_server_error

_STORE = Path(tempfile.mkdtemp(prefix="roughcharge-schemathesis-"))
# tiny spec limits keep the builds that valid generated specs trigger instantaneous
APP = create_app(
    Settings(
        store=_STORE,
        workers=0,
        max_surfaces=3,
        max_n=3,
        max_cells=9,
        charge_wait_s=0.0,
        max_batch=1000,
    )
)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@schema.parametrize()
@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_no_server_errors(case: schemathesis.Case) -> None:
    case.call_and_validate(checks=[not_a_server_error])
