"""The adversarial run against the live service as a test suite: hypothesis on the JSON and binary
decoders, a seeded random-bytes corpus on the binary charge endpoint, nested / huge / odd JSON
on every route and bad uploads, against a real ``roughcharge serve`` process on a free port.

Asserted: no 5xx (every answer a documented status with the JSON error model), the
keep-alive connection survives, the server's resident memory stays bounded during the
uploads (``VmRSS`` of the server process sampled every 10 ms) and the store directory is
byte-identical before and after. Each test prints its case count (the upload test also the
server's peak RSS; ``pytest -rA`` shows them) and asserts a minimum count.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import socket
import threading
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from roughcharge.core import wire
from roughcharge.core.exceptions import ParameterError
from roughcharge.service.api.routes.charge import parse_json_batch

from tests.helpers import wait_ready
from tests.test_service_hardening import SMOOTH, multipart

TALLY: dict[str, int] = {}
"""Cases run per part of the suite (each test asserts and prints its own count)."""


def _count(name: str, n: int = 1) -> None:
    TALLY[name] = TALLY.get(name, 0) + n


def _ran(name: str, run: Callable[[], None]) -> int:
    """Run ``run`` and return (and print) how many cases of ``name`` it counted."""
    before = TALLY.get(name, 0)
    run()
    ran = int(TALLY.get(name, 0) - before)
    print(f"fuzz {name}: {ran} cases")
    return ran


# ---------------------------------------------------------------------------------------
# decoders (hypothesis)
# ---------------------------------------------------------------------------------------

JSON_LEAVES = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8)
)
JSON = st.recursive(
    JSON_LEAVES,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner),
    max_leaves=20,
)
FIELDS = st.sampled_from(
    ["normal_velocity_m_s", "radius_m", "charge_C", "mode", "seed", "chargeC", "extra"]
)
NUMBERS = st.lists(
    st.floats(allow_nan=True, allow_infinity=True) | st.integers(-5, 5) | JSON_LEAVES,
    max_size=6,
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(doc=JSON | st.dictionaries(FIELDS, NUMBERS | JSON, max_size=6))
def _json_decoder_property(doc: Any) -> None:
    _count("json decoder (hypothesis)")
    try:
        batch = parse_json_batch(doc, max_batch=100)
    except ParameterError as exc:
        assert exc.parameter and exc.message
        return
    assert isinstance(doc, dict) and set(doc) <= {
        "normal_velocity_m_s",
        "radius_m",
        "charge_C",
        "mode",
        "seed",
    }
    assert 1 <= batch.n <= 100 and batch.radius_m.shape == (batch.n,)
    for key in ("normal_velocity_m_s", "radius_m", "charge_C"):
        value = doc.get(key)
        items = value if isinstance(value, list) else [value]
        if value is not None:
            assert all(type(x) in (int, float, type(None)) for x in items)


HEADER = st.builds(
    wire.REQUEST_HEADER.pack,
    st.sampled_from([b"RCQ1", b"RCR1", b"\0\0\0\0", b"rcq1"]),
    st.integers(0, 2**32 - 1) | st.integers(0, 40),
    st.integers(0, 2**32 - 1) | st.integers(0, 2),
    st.integers(0, 2**32 - 1) | st.integers(0, 1),
    st.integers(0, 2**64 - 1),
)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(body=st.binary(max_size=300) | st.builds(bytes.__add__, HEADER, st.binary(max_size=700)))
def _binary_decoder_property(body: bytes) -> None:
    _count("binary decoder (hypothesis)")
    try:
        batch = wire.unpack_request(body, max_batch=1000)
    except wire.WireFormatError:
        return
    assert len(body) == wire.request_size(batch.n, batch.charge_C is not None)
    again = wire.pack_request(
        batch.normal_velocity_m_s,
        batch.radius_m,
        batch.charge_C,
        mode=batch.mode,
        seed=batch.seed,
    )
    assert again == body


# ---------------------------------------------------------------------------------------
# the real server
# ---------------------------------------------------------------------------------------


def store_digest(root: Path) -> str:
    """sha256 over every file's relative path and bytes under ``root``."""
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def rss_bytes(pid: int) -> int:
    """Resident set size (bytes) of process ``pid`` from ``/proc/PID/status``."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmRSS for {pid}")


class RssSampler:
    """Samples a process's RSS in a thread (every ``period_s``) while the block runs."""

    def __init__(self, pid: int, period_s: float = 0.01) -> None:
        self.pid, self.period_s = pid, period_s
        self.samples: list[int] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.samples.append(rss_bytes(self.pid))
            time.sleep(self.period_s)

    def __enter__(self) -> RssSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


@pytest.fixture(scope="module")
def server(
    tmp_path_factory: pytest.TempPathFactory, live_server: Callable[..., Any]
) -> Iterator[tuple[Any, Path]]:
    """(the conftest's LiveServer, its store)."""
    store = tmp_path_factory.mktemp("fuzz-store")
    srv = live_server(store, "--workers", "1", "--log-level", "warning")
    try:
        yield srv, store
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def live(server: tuple[Any, Path]) -> Iterator[tuple[httpx.Client, str, Path, int]]:
    """(client, id of a ready table, store, server pid); the store's digest is checked
    unchanged at the end of the module."""
    srv, store = server
    with httpx.Client(base_url=srv.url, timeout=60) as c:
        r = c.post("/v1/tables", json=SMOOTH)
        assert r.status_code in (200, 202), r.text
        tid = r.json()["id"]
        assert wait_ready(c, tid)["status"] == "ready"
        before = store_digest(store)
        yield c, tid, store, srv.proc.pid
        assert store_digest(store) == before, "the fuzz run changed the store"
        assert c.get("/health").status_code == 200


def _documented(openapi: dict[str, Any], method: str, template: str) -> set[int]:
    responses = openapi["paths"][template][method]["responses"]
    return {int(s) for s in responses if s.isdigit()}


def _assert_error_model(r: httpx.Response) -> None:
    assert r.status_code < 500, (r.request.method, r.request.url.path[:60], r.text[:300])
    if r.status_code >= 400:
        doc = r.json()
        assert isinstance(doc["detail"], str) and len(r.content) < 20_000, r.text[:300]


def test_binary_endpoint_random_bytes_corpus(live: tuple[httpx.Client, str, Path, int]) -> None:
    c, tid, _, _ = live
    rng = np.random.default_rng(17)
    valid = wire.pack_request([0.5, 1.0, 1.5], [3e-4, 4e-4, 5e-4], [0.0, 1e-13, -1e-13])
    bodies: list[bytes] = [b"", b"RCQ1", valid[:-1], valid + b"\0"]
    for _ in range(150):  # pure noise
        bodies.append(rng.bytes(int(rng.integers(0, 400))))
    for _ in range(150):  # a valid header's magic, random fields and tail
        bodies.append(b"RCQ1" + rng.bytes(int(rng.integers(0, 200))))
    for _ in range(200):  # bit flips and byte changes of a valid request
        body = bytearray(valid)
        for i in rng.integers(0, len(body), int(rng.integers(1, 4))):
            body[i] ^= 1 << int(rng.integers(0, 8))
        bodies.append(bytes(body))
    for n in (1, 7, 1000, 1001, 2**31, 2**32 - 1):  # header n against the true length
        bodies.append(wire.REQUEST_HEADER.pack(b"RCQ1", n, 0, 0, 0) + rng.bytes(16 * min(n, 8)))
    seen: dict[int, int] = {}
    for body in bodies:
        r = c.post(
            f"/v1/tables/{tid}/charge",
            content=body,
            headers={"content-type": "application/octet-stream"},
        )
        seen[r.status_code] = seen.get(r.status_code, 0) + 1
        _count("binary endpoint corpus (seeded)")
        assert r.status_code in (200, 413, 422), (r.status_code, r.text[:200])
        if r.status_code == 200:
            out = wire.unpack_response(r.content)
            assert (
                out["delta_charge_C"].shape == wire.unpack_request(body).normal_velocity_m_s.shape
            )
        else:
            _assert_error_model(r)
    assert seen.get(200, 0) > 0 and seen.get(422, 0) > 100, seen
    print(f"fuzz binary endpoint corpus (seeded): {len(bodies)} cases, statuses {seen}")
    assert len(bodies) >= 500


def _odd_bodies() -> list[tuple[str, bytes]]:
    return [
        ("nested [", b"[" * 100_000),
        ("nested {", b'{"a":' * 100_000),
        ("nested 900", b"[" * 900 + b"]" * 900),
        ("empty", b""),
        ("null", b"null"),
        ("array", b"[1, 2, 3]"),
        ("string 1 MB", json.dumps("x" * 1_000_000).encode()),
        ("key 1 MB", json.dumps({"x" * 1_000_000: 1}).encode()),
        ("number 1e400", b'{"normal_velocity_m_s": [1e400], "radius_m": [1e-3]}'),
        ("4301 digits", b'{"seed": ' + b"9" * 4301 + b"}"),
        ("NaN literal", b'{"normal_velocity_m_s": [NaN], "radius_m": [Infinity]}'),
        ("bad utf-8", b'{"name": "\xff\xfe"}'),
        ("lone surrogate", b'{"name": "\\ud800"}'),
        ("BOM", b'\xef\xbb\xbf{"a": 1}'),
        ("duplicate keys", b'{"name": "a", "name": "b"}'),
        ("truncated", b'{"normal_velocity_m_s": [1.0,'),
        ("100k objects", json.dumps([{"a": i} for i in range(100_000)]).encode()),
        ("wide object", json.dumps({f"k{i}": i for i in range(50_000)}).encode()),
    ]


def test_nested_huge_and_odd_json_on_every_route(live: tuple[httpx.Client, str, Path, int]) -> None:
    c, tid, _, _ = live
    openapi = c.get("/openapi.json").json()
    targets = []
    for template, item in openapi["paths"].items():
        path = template.replace("{table_id}", tid).replace("{name}", "PE")
        for method in item:
            targets.append((method, template, path))
    assert len(targets) >= 15
    for method, template, path in targets:
        allowed = _documented(openapi, method, template) | {405, 413, 415}
        for label, body in _odd_bodies():
            for ctype in ("application/json", "text/plain"):
                r = c.request(method.upper(), path, content=body, headers={"content-type": ctype})
                _count("odd JSON requests (every route)")
                _assert_error_model(r)
                assert r.status_code in allowed, (
                    method,
                    template,
                    label,
                    r.status_code,
                    r.text[:200],
                )
    ran = len(targets) * len(_odd_bodies()) * 2
    print(f"fuzz odd JSON requests: {ran} cases ({len(targets)} operations)")
    assert ran >= 15 * 18 * 2


def test_deep_nesting_keeps_the_connection_alive(
    server: tuple[Any, Path], live: tuple[httpx.Client, str, Path, int]
) -> None:
    srv, tid = server[0], live[1]
    paths = [f"/v1/tables/{tid}/charge", "/v1/charge", "/v1/tables", "/v1/materials"]
    with socket.create_connection(("127.0.0.1", srv.port), timeout=30) as s:
        stream = s.makefile("rb")
        for i, body in enumerate((b"[" * 100_000, b'{"a":' * 100_000) * 4):
            head = (
                f"POST {paths[i % 4]} HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                f"Content-Length: {len(body)}\r\n\r\n"
            ).encode()
            s.sendall(head + body)  # all on one connection: each answer keeps it open
            status = stream.readline()
            assert status.startswith(b"HTTP/1.1 422"), (paths[i % 4], status)
            headers = {}
            while (line := stream.readline()) not in (b"\r\n", b""):
                k, _, v = line.decode().partition(":")
                headers[k.strip().lower()] = v.strip()
            assert headers.get("connection", "keep-alive").lower() != "close"
            doc = json.loads(stream.read(int(headers["content-length"])))
            assert doc["field"] == "body"
            _count("keep-alive deep nesting requests")
    print("fuzz keep-alive: 8 deeply nested requests on one connection")


# ---------------------------------------------------------------------------------------
# bad uploads, with the server's RSS sampled
# ---------------------------------------------------------------------------------------


def _zip(members: dict[str, bytes | int]) -> bytes:
    """A zip (deflate level 1) of ``members``: bytes, or an int = that many zero bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, content in members.items():
            with z.open(name, "w", force_zip64=True) as f:
                if isinstance(content, int):
                    chunk = bytes(1 << 20)
                    for _ in range(content >> 20):
                        f.write(chunk)
                else:
                    f.write(content)
    return buf.getvalue()


def _x3p_xml(nx: int, ny: int) -> bytes:
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<p:ISO5436_2 xmlns:p="http://www.opengps.eu/2008/ISO5436_2">
<Record1><Revision>ISO5436 - 2000</Revision><FeatureType>SUR</FeatureType>
<Axes><CX><AxisType>I</AxisType><DataType>D</DataType><Increment>1e-6</Increment>
<Offset>0</Offset></CX><CY><AxisType>I</AxisType><DataType>D</DataType>
<Increment>1e-6</Increment><Offset>0</Offset></CY><CZ><AxisType>A</AxisType>
<DataType>D</DataType></CZ></Axes></Record1>
<Record3><MatrixDimension><SizeX>{nx}</SizeX><SizeY>{ny}</SizeY><SizeZ>1</SizeZ>
</MatrixDimension><DataLink><PointDataLink>bindata/data.bin</PointDataLink></DataLink>
</Record3></p:ISO5436_2>""".encode()


def _bad_uploads() -> list[tuple[str, bytes, dict[str, str], set[int]]]:
    from roughcharge.service.pipeline import topography_io

    rng = np.random.default_rng(4)
    limit = topography_io.MAX_UNCOMPRESSED_BYTES
    rows = topography_io.MAX_PROFILE_POINTS + 2
    return [
        (
            "bomb.x3p",
            _zip({"main.xml": _x3p_xml(64, 64), "bindata/data.bin": 2 * limit}),
            {},
            {413},
        ),
        (
            "huge-grid.x3p",
            _zip({"main.xml": _x3p_xml(100_000, 100_000), "bindata/data.bin": b"\0" * 64}),
            {},
            {413, 422},
        ),
        ("long.csv", b"1e-7\n" * rows, {"spacing_m": "1e-6"}, {413}),
        ("wide-long.csv", b"0.000001,0.0000001\n" * rows, {}, {413}),
        # 20 MB of few, very wide rows: under the row limit, bounded by the child's memory
        ("wide-rows.csv", (b"1," * 10_000 + b"1\n") * 1000, {}, {413, 422}),
        ("latin1.csv", b"x_m,z_m\n0,\xff\xfe\n", {}, {422}),
        ("noise.csv", rng.bytes(200_000), {}, {422}),
        ("empty.x3p", b"", {}, {422}),
        ("noise.x3p", rng.bytes(100_000), {}, {422}),
        ("noise.sur", rng.bytes(100_000), {}, {422}),
        ("noise.vk4", rng.bytes(100_000), {}, {422}),
        ("noise.datx", rng.bytes(100_000), {}, {422}),
        ("noise.nc", b"CDF\x01" + rng.bytes(100_000), {}, {422}),
        ("zip-noise.x3p", b"PK\x03\x04" + rng.bytes(100_000), {}, {422}),
        ("nul\x00name.x3p", rng.bytes(1000), {}, {422}),
        ("spacing.csv", b"1e-7\n2e-7\n", {"spacing_m": "nan"}, {422}),
        ("spacing2.csv", b"1e-7\n2e-7\n", {"spacing_m": "-1"}, {422}),
        ("name.csv", b"1e-7\n2e-7\n", {"name": "x" * 10_000}, {422}),
    ]


def test_bad_uploads_bounded_memory_and_no_5xx(live: tuple[httpx.Client, str, Path, int]) -> None:
    c, _, _, pid = live
    uploads = _bad_uploads()
    baseline = rss_bytes(pid)
    with RssSampler(pid) as sampler:
        for filename, data, fields, expected in uploads:
            body, headers = multipart(filename.encode(), data, **fields)
            t0 = time.perf_counter()
            r = c.post("/v1/roughness/analyze", content=body, headers=headers)
            _count("bad uploads")
            _assert_error_model(r)
            assert r.status_code in expected, (filename, r.status_code, r.text[:300])
            assert time.perf_counter() - t0 < 60, filename
    time.sleep(0.2)
    after = rss_bytes(pid)
    peak = max(sampler.samples)
    print(
        f"fuzz bad uploads: {len(uploads)} cases; server RSS baseline {baseline / 2**20:.1f} "
        f"MiB, peak {peak / 2**20:.1f} MiB, after {after / 2**20:.1f} MiB "
        f"({len(sampler.samples)} samples every 10 ms)"
    )
    # the largest body is ~20 MB; multipart parsing and the bytes copy stay within a few times that
    assert peak - baseline < 300 * 2**20, (baseline, peak)
    assert after - baseline < 150 * 2**20, (baseline, after)
    assert math.isfinite(peak)


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
)
@given(
    filename=st.text(max_size=40).map(lambda s: s.encode("utf-8", "surrogatepass")),
    data=st.binary(min_size=1, max_size=2000),
)
def _upload_property(c: httpx.Client, filename: bytes, data: bytes) -> None:
    body, headers = multipart(
        filename.replace(b'"', b"").replace(b"\r", b"").replace(b"\n", b""), data
    )
    r = c.post("/v1/roughness/analyze", content=body, headers=headers)
    _count("hypothesis uploads")
    _assert_error_model(r)


def test_hypothesis_uploads_never_5xx(live: tuple[httpx.Client, str, Path, int]) -> None:
    ran = _ran("hypothesis uploads", lambda: _upload_property(live[0]))
    assert ran >= 40


def test_json_batch_decoder_raises_only_parameter_errors() -> None:
    assert _ran("json decoder (hypothesis)", _json_decoder_property) >= 300


def test_binary_decoder_raises_only_wire_format_errors() -> None:
    assert _ran("binary decoder (hypothesis)", _binary_decoder_property) >= 400
