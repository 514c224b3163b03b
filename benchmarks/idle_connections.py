"""Idle-connection benchmark: ``/health`` while many connections never send a request.

One command::

    .venv/bin/python benchmarks/idle_connections.py [--connections 6000] [--server-fds 4096]
        [--header-timeout 10] [--seconds 20]

Starts ``roughcharge serve`` with its open-file limit set to ``--server-fds`` (the limit
that idle connections would use up) and ``ROUGHCHARGE_HEADER_TIMEOUT_S=--header-timeout``,
opens ``--connections`` TCP connections to it that send nothing, keeps them open, and asks
``GET /health`` (a new connection each time, 2 s timeout) every 0.1 s for ``--seconds``.
Prints how many idle connections were open, how many ``/health`` requests were answered 200
and how many failed (no answer, reset, empty reply), the time of the first failure and of
the first success after it, and how many of the idle connections the server had closed at
the end.
"""

from __future__ import annotations

import argparse
import http.client
import os
import resource
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def health(port: int, timeout: float) -> bool:
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
        c.request("GET", "/health")
        ok = c.getresponse().status == 200
        c.close()
        return ok
    except (OSError, http.client.HTTPException):
        return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connections", type=int, default=6000)
    ap.add_argument("--server-fds", type=int, default=4096)
    ap.add_argument("--header-timeout", type=float, default=10.0)
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = min(hard, args.connections + 256)
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, want), hard))
    port = free_port()
    env = {**os.environ, "ROUGHCHARGE_HEADER_TIMEOUT_S": str(args.header_timeout)}
    env.pop("ROUGHCHARGE_API_KEY", None)
    fds = args.server_fds

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_NOFILE, (fds, fds))

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [str(Path(sys.executable).parent / "roughcharge"), "serve", "--port", str(port)]
        cmd += ["--store", str(Path(tmp) / "store"), "--log-level", "critical", "--workers", "1"]
        proc = subprocess.Popen(cmd, env=env, cwd=ROOT, preexec_fn=limit)
        try:
            deadline = time.time() + 60
            while not health(port, 2.0):
                if time.time() > deadline:
                    raise SystemExit("server did not start")
                time.sleep(0.1)
            idle: list[socket.socket] = []
            t0 = time.monotonic()
            for _ in range(args.connections):
                try:
                    idle.append(socket.create_connection(("127.0.0.1", port), timeout=2))
                except OSError:
                    break
            opened = time.monotonic() - t0
            answered = failed = 0
            first_fail = recovered = None
            start = time.monotonic()
            while time.monotonic() - start < args.seconds:
                if health(port, 2.0):
                    answered += 1
                    if first_fail is not None and recovered is None:
                        recovered = time.monotonic() - start
                else:
                    failed += 1
                    if first_fail is None:
                        first_fail = time.monotonic() - start
                time.sleep(0.1)
            closed = 0
            for s in idle:
                s.setblocking(False)
                try:
                    closed += s.recv(1) == b""
                except BlockingIOError:
                    pass
                except OSError:
                    closed += 1
                s.close()
        finally:
            proc.terminate()
            proc.wait(30)
    print(
        f"{len(idle)} idle connections opened in {opened:.1f} s (server open-file limit {fds}, "
        f"header timeout {args.header_timeout} s): /health {answered} answered, {failed} "
        f"failed over {args.seconds:.0f} s"
        + (f"; first failure at {first_fail:.1f} s" if first_fail is not None else "")
        + (f", answered again from {recovered:.1f} s" if recovered is not None else "")
        + f"; {closed} idle connections closed by the server"
    )


if __name__ == "__main__":
    main()
