"""Replicas on one object store: builds coordinated through the store (an S3 lease object
taken with conditional writes), against an S3-compatible API server started here (moto's
server mode) and two real ``roughcharge serve`` processes sharing one bucket.

Measured and printed (``pytest -rA``): how many times one spec posted to both replicas is
built, and how long after a kill -9 of the building replica the other one has the table.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.helpers import wait_ready

pytest.importorskip("moto", reason="moto[server] runs the S3 API server: pip install -e '.[dev]'")
pytest.importorskip("s3fs", reason="s3fs is the S3 file system: pip install -e '.[dev]'")

from roughcharge.service.pipeline.store import FsspecTableStore, StoreLease

TID = "0123456789abcdef0123456789abcdef"


@pytest.fixture(scope="module")
def s3(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    """An S3 API server (moto) on a free port; the environment that points clients at it."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = (tmp_path_factory.mktemp("moto") / "moto.log").open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    deadline = time.monotonic() + 30
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), 0.5).close()
            break
        except OSError:
            if time.monotonic() > deadline:
                proc.kill()
                pytest.fail("moto server did not start")
            time.sleep(0.1)
    env = {
        "AWS_ACCESS_KEY_ID": "test",
        "AWS_SECRET_ACCESS_KEY": "test",
        "AWS_DEFAULT_REGION": "us-east-1",
        "AWS_ENDPOINT_URL": f"http://127.0.0.1:{port}",
    }
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield env
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        proc.terminate()
        proc.wait(10)
        log.close()


def test_lease_excludes_replicas_and_expires(s3: dict[str, str]) -> None:
    a, b = FsspecTableStore("s3://lease-unit/tables"), FsspecTableStore("s3://lease-unit/tables")
    a.lease_ttl_s = b.lease_ttl_s = 2.0
    assert a.leases
    with a.build_lock(TID):
        info = a.lease_info(TID)
        assert info is not None and info["expires"] > time.time()
        with pytest.raises(TimeoutError), b.build_lock(TID, timeout_s=1.0):
            pass
        time.sleep(2.5)  # past the TTL: renewed by its holder, still refused
        with pytest.raises(TimeoutError), b.build_lock(TID, timeout_s=0.5):
            pass
    t0 = time.monotonic()
    with b.build_lock(TID, timeout_s=2.0):  # released: taken at once
        assert time.monotonic() - t0 < 1.0
        assert b.lease_info(TID)["owner"] != info["owner"]
    dead = StoreLease(a.fs, a._lease_key(TID), 2.0)
    assert dead.try_acquire()
    dead._stop.set()  # its holder dies: nobody renews
    t0 = time.monotonic()
    with b.build_lock(TID, timeout_s=10.0):
        waited = time.monotonic() - t0
    assert 0.5 < waited < 5.0, waited
    print(f"lease: taken over {waited:.2f} s after its holder stopped renewing (TTL 2 s)")


SLOW_SPEC: dict[str, Any] = {
    "particle": {"material": "PE"},
    "wall": {"material": "stainless-steel"},
    "roughness": {"preset": "pe-nascent"},
    "model": "persson",
    "velocity_m_s": {"min": 0.1, "max": 2.0, "n": 10},
    "radius_m": {"min": 3e-4, "max": 6e-4, "n": 4},
    "surfaces": 1500,
    "seed": 3,
    "charging": {
        "reference": {"velocity_m_s": 0.91, "radius_m": 4.5e-4, "saturation_charge_C": -1.0e-11}
    },
}


def _replicas(
    live_server: Callable[..., Any], s3: dict[str, str], tmp: Path, bucket: str
) -> list[Any]:
    env = {
        **s3,
        "ROUGHCHARGE_STORE_URL": f"s3://{bucket}/tables",
        "ROUGHCHARGE_LEASE_TTL_S": "3",
        "ROUGHCHARGE_LOG_LEVEL": "info",
    }
    return [live_server(tmp / f"local-{k}", "--workers", "1", env=env) for k in range(2)]


def _built_count(servers: list[Any]) -> int:
    return sum(srv.log().count("ready: built in") for srv in servers)


def test_one_spec_on_two_replicas_is_built_once(
    live_server: Callable[..., Any], s3: dict[str, str], tmp_path: Path
) -> None:
    servers = _replicas(live_server, s3, tmp_path, "two-replicas")
    spec = {**SLOW_SPEC, "surfaces": 200}
    try:
        ids: list[str] = []
        barrier = threading.Barrier(2)

        def post(url: str) -> None:
            barrier.wait()
            r = httpx.post(url + "/v1/tables", json=spec, timeout=60)
            assert r.status_code in (200, 202), r.text
            ids.append(r.json()["id"])

        threads = [threading.Thread(target=post, args=(srv.url,)) for srv in servers]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(set(ids)) == 1
        for srv in servers:
            with httpx.Client(base_url=srv.url, timeout=60) as c:
                assert wait_ready(c, ids[0], timeout_s=300)["status"] == "ready"
        count = _built_count(servers)
        print(f"two replicas on one bucket, one spec posted to both: built {count} time(s)")
        assert count == 1, [srv.log()[-1500:] for srv in servers]
    finally:
        for srv in servers:
            srv.stop()


def test_kill_9_of_the_builder_is_taken_over(
    live_server: Callable[..., Any], s3: dict[str, str], tmp_path: Path
) -> None:
    a, b = _replicas(live_server, s3, tmp_path, "takeover")
    try:
        r = httpx.post(a.url + "/v1/tables", json=SLOW_SPEC, timeout=60)
        assert r.status_code == 202, r.text
        tid = r.json()["id"]
        deadline = time.monotonic() + 60
        while httpx.get(f"{a.url}/v1/tables/{tid}", timeout=10).json()["status"] != "building":
            assert time.monotonic() < deadline
            time.sleep(0.05)
        doc = httpx.get(f"{a.url}/v1/tables/{tid}", timeout=10).json()
        assert doc["lease"]["owner"].split(":")[1] == str(a.proc.pid), doc.get("lease")
        os.killpg(a.proc.pid, signal.SIGKILL)  # the builder and its build workers
        killed = time.monotonic()
        r = httpx.post(b.url + "/v1/tables", json=SLOW_SPEC, timeout=60)
        assert r.status_code in (200, 202), r.text
        with httpx.Client(base_url=b.url, timeout=60) as c:
            assert wait_ready(c, tid, timeout_s=600)["status"] == "ready"
        took = time.monotonic() - killed
        print(f"kill -9 of the building replica: the other had the table {took:.1f} s later")
        assert "ready: built in" in b.log()
    finally:
        b.stop()
        a.stop()
