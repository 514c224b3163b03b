"""The service's runtime: asynchronous build waits, bounded registries, one cache
per purpose, 501 for a missing extra, and the store protocol with both implementations."""

from __future__ import annotations

import asyncio
import contextlib
import copy
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from roughcharge.service.api import tables as api_tables
from roughcharge.service.api.app import create_app
from roughcharge.service.api.jobs import BuildManager
from roughcharge.service.api.settings import Settings
from roughcharge.service.pipeline.store import FsspecTableStore, Store, TableStore

from tests.helpers import wait_ready

SPEC: dict[str, Any] = {
    "particle": {"material": "PE"},
    "wall": {"material": "rigid"},
    "roughness": {"preset": "pe-nascent"},
    "model": "macro",
    "velocity_m_s": {"min": 0.1, "max": 2.0, "n": 4},
    "radius_m": {"min": 2e-4, "max": 8e-4, "n": 3},
    "surfaces": 8,
    "seed": 3,
    "charging": {
        "reference": {"velocity_m_s": 0.91, "radius_m": 4.5e-4, "saturation_charge_C": -1.0e-11}
    },
}
ONE = {"normal_velocity_m_s": [1.0], "radius_m": [3e-4]}
FSSPEC_MISSING = "fsspec not installed: pip install -e '.[distributed]' (dask brings it)"


def _blocked_builds(monkeypatch: pytest.MonkeyPatch) -> threading.Event:
    """Make every table build wait for the returned event before it runs."""
    real = api_tables.build_table
    release = threading.Event()

    def blocked(*args: Any, **kwargs: Any) -> Any:
        assert release.wait(60), "test never released the build"
        return real(*args, **kwargs)

    monkeypatch.setattr(api_tables, "build_table", blocked)
    return release


# ------------------------------------------------------------------- waiting for a build


def test_waiting_charge_requests_hold_no_threadpool_worker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Sixty ``POST /v1/charge`` waiting for one build (more than the 40 threads of the
    threadpool) leave every thread free for other requests; all get their answer."""
    release = _blocked_builds(monkeypatch)
    app = create_app(Settings(store=tmp_path, workers=0, charge_wait_s=60))
    builds = app.state.rc.builds
    n_waiting = 60

    async def main() -> list[httpx.Response]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://rc") as c:
            first = await c.post("/v1/tables", json=SPEC)
            assert first.status_code == 202
            tid = first.json()["id"]
            waiting = [
                asyncio.create_task(c.post("/v1/charge", json={"spec": SPEC, **ONE}))
                for _ in range(n_waiting)
            ]
            job = builds.get(tid)
            assert job is not None
            deadline = time.monotonic() + 30
            while job.waiters < n_waiting:  # every request is now parked on the job
                assert time.monotonic() < deadline, job.waiters
                assert not any(t.done() for t in waiting), [t.result() for t in waiting]
                await asyncio.sleep(0.01)
            # sync routes (list, materials) run in the threadpool: they must not starve
            listed = await asyncio.wait_for(c.get("/v1/tables"), timeout=10)
            assert listed.status_code == 200
            assert listed.json()[0]["status"] in ("queued", "building")
            assert (await asyncio.wait_for(c.get("/v1/materials"), timeout=10)).status_code == 200
            release.set()
            return await asyncio.gather(*waiting)

    try:
        answers = asyncio.run(main())
    finally:
        release.set()
        builds.close()
    assert [r.status_code for r in answers] == [200] * n_waiting
    assert len({r.json()["table_id"] for r in answers}) == 1
    assert len({r.json()["delta_charge_C"][0] for r in answers}) == 1


def test_charge_wait_times_out_with_202_and_frees_its_waiter(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    release = _blocked_builds(monkeypatch)
    app = create_app(Settings(store=tmp_path, workers=0))
    try:
        with TestClient(app) as c:
            r = c.post("/v1/charge", json={"spec": SPEC, **ONE, "wait_s": 0.05})
            assert r.status_code == 202 and r.json()["status"] in ("queued", "building")
            tid = r.json()["id"]
            job = app.state.rc.builds.get(tid)
            assert job is not None and job.waiters == 0  # the timed-out wait unregistered
            release.set()
            assert wait_ready(c, tid)["status"] == "ready"
            r = c.post("/v1/charge", json={"spec": SPEC, **ONE, "wait_s": 0.05})
            assert r.status_code == 200 and r.json()["table_id"] == tid
    finally:
        release.set()


# ------------------------------------------------------------------ bounded registries


class _MemoryStore:
    """Enough of the store protocol for the build manager."""

    def __init__(self) -> None:
        self.tables: dict[str, Any] = {}

    def exists(self, table_id: str) -> bool:
        return table_id in self.tables

    def get(self, table_id: str) -> Any:
        return self.tables.get(table_id)

    def put(self, table: Any) -> None:
        self.tables[table] = table

    def put_json(self, kind: str, name: str, obj: Any) -> None:
        pass

    def build_lock(self, table_id: str) -> Any:
        return contextlib.nullcontext()


def test_job_registry_keeps_running_jobs_and_a_bounded_number_of_finished_ones() -> None:
    manager = BuildManager(_MemoryStore(), workers=0, max_finished_jobs=3)  # type: ignore[arg-type]
    release = threading.Event()
    started = threading.Event()

    def slow(progress: Any, map_batches: Any) -> str:
        started.set()
        assert release.wait(30)
        return "running-table"

    try:
        running, _ = manager.submit("running0", slow, spec_json='{"a": 1}')
        assert started.wait(10)
        finished = []
        for i in range(10):
            job, created = manager.submit(f"done{i:04d}", lambda p, m, i=i: f"done{i:04d}")
            assert created and job.done.wait(10) and job.status == "ready"
            finished.append(job.id)
        known = {j.id for j in manager.jobs()}
        assert "running0" in known  # a running job is never evicted
        assert manager.get("running0") is running and running.spec_json == '{"a": 1}'
        assert known - {"running0"} == set(finished[-3:])  # the newest finished ones
        release.set()
        assert running.done.wait(10) and running.status == "ready"
        assert len(list(manager.jobs())) == 3  # now finished too: within the bound
    finally:
        release.set()
        manager.close()


# ------------------------------------------------------------------ one cache per purpose


def test_downloads_do_not_evict_prepared_interpolators(tmp_path: Path) -> None:
    """With room for one table, four rendered downloads leave the hot path's prepared
    interpolator and coalescer in place (they used to share one cache)."""
    app = create_app(Settings(store=tmp_path, workers=0, table_cache=1))
    state = app.state.rc
    with TestClient(app) as c:
        r = c.post("/v1/charge", json={"spec": SPEC, **ONE, "wait_s": 60})
        assert r.status_code == 200
        tid = r.json()["table_id"]
        prepared = state.prepared.get(tid)
        coalescer = state.coalescers.get(tid)
        assert prepared is not None and coalescer is not None
        for query in ("npz", "json", "csv", "openfoam&archive=zip", "openfoam&archive=tar.gz"):
            assert c.get(f"/v1/tables/{tid}/download?format={query}").status_code == 200
        assert len(state.downloads) == 5
        assert state.prepared.get(tid) is prepared and state.coalescers.get(tid) is coalescer
        assert c.post(f"/v1/tables/{tid}/charge", json=ONE).json() == {
            k: v for k, v in r.json().items() if k != "table_id"
        }


def test_download_cache_is_bounded_in_bytes(tmp_path: Path) -> None:
    app = create_app(Settings(store=tmp_path, workers=0, download_cache_bytes=0))
    with TestClient(app) as c:
        tid = c.post("/v1/charge", json={"spec": SPEC, **ONE, "wait_s": 60}).json()["table_id"]
        first = c.get(f"/v1/tables/{tid}/download?format=json")
        assert first.status_code == 200
        assert len(app.state.rc.downloads) == 0  # larger than the cache: served, not kept
        assert c.get(f"/v1/tables/{tid}/download?format=json").content == first.content


# ------------------------------------------------------------------------ missing extras


def test_missing_optional_extra_is_501_naming_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for mod in [m for m in sys.modules if m.split(".")[0] == "SurfaceTopography"]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "SurfaceTopography", None)  # import fails
    with TestClient(create_app(Settings(store=tmp_path, workers=0))) as c:
        r = c.post(
            "/v1/roughness/analyze",
            files={"file": ("scan.vk4", b"instrument bytes", "application/octet-stream")},
        )
    assert r.status_code == 501, r.text
    body = r.json()
    assert body["extra"] == "topography" and body["package"] == "SurfaceTopography"
    assert "roughcharge[topography]" in body["detail"]


# ------------------------------------------------------------------------- store protocol


def test_both_stores_implement_the_protocol(tmp_path: Path) -> None:
    pytest.importorskip("fsspec", reason=FSSPEC_MISSING)
    local = TableStore(tmp_path)
    remote = FsspecTableStore(f"memory://rc-{uuid.uuid4().hex}")
    assert isinstance(local, Store) and isinstance(remote, Store)


def test_app_serves_from_an_fsspec_store_url(tmp_path: Path) -> None:
    pytest.importorskip("fsspec", reason=FSSPEC_MISSING)
    url = f"memory://rc-{uuid.uuid4().hex}"
    local_dir = tmp_path / "unused"
    app = create_app(Settings(store=local_dir, store_url=url, workers=0))
    assert isinstance(app.state.rc.store, FsspecTableStore)
    material = {
        "name": "glass-x",
        "youngs_modulus_Pa": 6.3e10,
        "poisson_ratio": 0.23,
        "density_kg_m3": 2500.0,
    }
    with TestClient(app) as c:
        assert c.post("/v1/materials", json=material).status_code in (200, 201)
        spec = copy.deepcopy(SPEC)
        spec["particle"] = {"material": "glass-x"}
        r = c.post("/v1/charge", json={"spec": spec, **ONE, "wait_s": 60})
        assert r.status_code == 200, r.text
        tid = r.json()["table_id"]
        assert c.get(f"/v1/tables/{tid}/download").status_code == 200
    other = FsspecTableStore(url)  # what another replica on that URL sees
    assert tid in other.list_ids() and other.get(tid) is not None
    assert other.get_json("materials", "glass-x") is not None
    assert not local_dir.exists() or tid not in TableStore(local_dir).list_ids()
