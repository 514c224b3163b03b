"""Event-loop benchmark: ``/health`` latency while large JSON charge batches are answered.

One command::

    .venv/bin/python benchmarks/event_loop.py [--queries 4] [--mb 60] [--rounds 1]

Starts ``roughcharge serve`` (one HTTP worker, temporary store), builds a small smooth table,
then sends ``--queries`` concurrent JSON charge batches of about ``--mb`` MB each (velocity,
radius and charge arrays; the default service body limit is 64 MiB) while one keep-alive
client asks ``GET /health`` every 10 ms. Prints, from this one run:

* ``/health`` latency (p50, p99, max) over the requests sent while the batches ran (goal:
  p99 under 50 ms with four 60 MB batches), and how many were answered;
* each batch's wall time and status;
* the server process's resident memory (``VmRSS``) before, its peak (sampled every 10 ms)
  and 3 s after the batches.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

SPEC: dict[str, Any] = {
    "particle": {"material": "PE"},
    "wall": {"material": "rigid"},
    "model": "smooth",
    "velocity_m_s": {"min": 0.05, "max": 5.0, "n": 20},
    "radius_m": {"min": 2e-4, "max": 1e-3, "n": 8},
    "charging": {"charge_density_C_m2": -1e-5},
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def start_server(store: Path, port: int) -> subprocess.Popen[bytes]:
    script = Path(sys.executable).parent / "roughcharge"
    cmd = [str(script), "serve", "--host", "127.0.0.1", "--port", str(port)]
    cmd += ["--store", str(store), "--log-level", "warning"]
    env = {**os.environ}
    env.pop("ROUGHCHARGE_API_KEY", None)
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT)
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            c = http.client.HTTPConnection("127.0.0.1", port, timeout=2)
            c.request("GET", "/health")
            if c.getresponse().status == 200:
                c.close()
                return proc
        except OSError:
            time.sleep(0.1)
    proc.kill()
    raise SystemExit("server did not start")


def rss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    return 0


def build_table(port: int) -> str:
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    c.request("POST", "/v1/tables", json.dumps(SPEC), {"Content-Type": "application/json"})
    r = c.getresponse()
    tid: str = json.loads(r.read())["id"]
    while True:
        c.request("GET", f"/v1/tables/{tid}")
        doc = json.loads(c.getresponse().read())
        if doc["status"] == "ready":
            return tid
        if doc["status"] == "failed":
            raise SystemExit(f"build failed: {doc.get('reason')}")
        time.sleep(0.2)


def batch_body(megabytes: float, seed: int) -> bytes:
    """A JSON charge batch of about ``megabytes`` MB (three arrays of repr'd floats)."""
    rng = np.random.default_rng(seed)
    n = int(megabytes * 1e6 / (3 * 21))
    doc = {
        "normal_velocity_m_s": rng.uniform(0.05, 5.0, n).tolist(),
        "radius_m": rng.uniform(2e-4, 1e-3, n).tolist(),
        "charge_C": (rng.uniform(-1.0, 1.0, n) * 1e-13).tolist(),
    }
    return json.dumps(doc).encode()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=4, help="concurrent large batches")
    ap.add_argument("--mb", type=float, default=60.0, help="size of each batch (MB)")
    ap.add_argument("--rounds", type=int, default=1, help="batches per client, in sequence")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        proc = start_server(Path(tmp) / "store", port)
        try:
            tid = build_table(port)
            bodies = [batch_body(args.mb, seed) for seed in range(args.queries)]
            time.sleep(1.0)
            rss_before = rss_bytes(proc.pid)
            peak = [rss_before]
            done = threading.Event()
            latencies: list[float] = []
            failures = [0]

            def sample() -> None:
                while not done.is_set():
                    peak[0] = max(peak[0], rss_bytes(proc.pid))
                    time.sleep(0.01)

            def probe() -> None:
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
                while not done.is_set():
                    t0 = time.perf_counter()
                    try:
                        c.request("GET", "/health")
                        ok = c.getresponse()
                        ok.read()
                        if ok.status != 200:
                            failures[0] += 1
                    except OSError:
                        failures[0] += 1
                        c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
                        continue
                    latencies.append(time.perf_counter() - t0)
                    time.sleep(0.01)

            results: list[tuple[float, int, int]] = []

            def query(body: bytes) -> None:
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=600)
                for _ in range(args.rounds):
                    t0 = time.perf_counter()
                    c.request(
                        "POST",
                        f"/v1/tables/{tid}/charge",
                        body,
                        {"Content-Type": "application/json"},
                    )
                    r = c.getresponse()
                    data = r.read()
                    results.append((time.perf_counter() - t0, r.status, len(data)))

            threads = [threading.Thread(target=sample), threading.Thread(target=probe)]
            for t in threads:
                t.start()
            time.sleep(0.3)
            workers = [threading.Thread(target=query, args=(b,)) for b in bodies]
            for t in workers:
                t.start()
            for t in workers:
                t.join()
            done.set()
            for t in threads:
                t.join()
            time.sleep(3.0)
            rss_after = rss_bytes(proc.pid)
        finally:
            proc.terminate()
            proc.wait(30)
    lat = sorted(latencies)
    p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else float("nan")
    mb = len(bodies[0]) / 1e6
    print(
        f"{args.queries} concurrent JSON batches of {mb:.1f} MB "
        f"({args.rounds} each): /health answered {len(lat)} times ({failures[0]} failed) "
        f"p50 {1e3 * statistics.median(lat):.1f} ms, p99 {1e3 * p99:.1f} ms, "
        f"max {1e3 * lat[-1]:.1f} ms"
    )
    for seconds, status, size in results:
        print(f"  batch: {seconds:.2f} s, status {status}, {size / 1e6:.1f} MB answer")
    print(
        f"server RSS: before {rss_before / 2**20:.0f} MiB, peak {peak[0] / 2**20:.0f} MiB, "
        f"3 s after {rss_after / 2**20:.0f} MiB"
    )


if __name__ == "__main__":
    main()
