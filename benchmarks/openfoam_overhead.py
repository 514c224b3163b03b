"""Charging overhead of the roughCharge function object on the OpenFOAM hopper case.

One command::

    .venv/bin/python benchmarks/openfoam_overhead.py [--repeats 3] [--spacing 0.01 0.003]

Starts the real service (``roughcharge serve`` on a free loopback port, temporary store),
builds the case's table, then runs ``clients/openfoam/case`` (icoUncoupledKinematicParcelFoam,
0.6 s, 600 steps) side by side, interleaved, ``--repeats`` times per mode:

- ``none``: no function object (baseline),
- ``table``: local interpolation of the downloaded OpenFOAM export,
- ``service``: one binary batch per step over HTTP, overlapped with the next step
  (``asynchronous true``, the default),
- ``service-sync``: the same, waiting for each answer (``asynchronous false``).

For each parcel density (``--spacing``: initial parcel spacing in m; 0.01 is the committed
case with 1007 parcels, 0.003 gives 11063) it prints the median and the minimum solver wall
time, the median ``ExecutionTime`` (CPU s of the solver process, all threads), each relative to
``none`` measured in the same run, and the wall time the solver spent inside the function
object's ``postEvolve`` (measured inside it, so robust against load from other processes);
goal ≤ 5 %. ``impacts.dat`` is not written (``writeImpacts false``): the benchmark
measures charging, not text output.

Needs Debian's openfoam and the compiled library (``.ci/install-openfoam.sh``). Timings on a
shared machine are noisy: compare the ratios of one run, not numbers across runs.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
MODES = ("none", "table", "service", "service-sync")


def _load_run_case() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "roughcharge_openfoam_run_case", ROOT / "clients" / "openfoam" / "run_case.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _start_service(store: Path) -> tuple[subprocess.Popen[bytes], str]:
    port = _free_port()
    script = Path(sys.executable).parent / "roughcharge"
    inline = "import sys; from roughcharge.service.cli import main; sys.exit(main())"
    launcher = [str(script)] if script.exists() else [sys.executable, "-c", inline]
    proc = subprocess.Popen(
        [
            *launcher,
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--store",
            str(store),
            "--workers",
            "1",
            "--log-level",
            "warning",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        if proc.poll() is not None:
            raise SystemExit(f"roughcharge serve exited with {proc.returncode}")
        try:
            if httpx.get(url + "/health", timeout=1).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            proc.kill()
            raise SystemExit("roughcharge serve did not answer /health within 60 s")
        time.sleep(0.2)


def _run_mode(
    rc: ModuleType, work: Path, mode: str, url: str, table_id: str, spacing: float
) -> dict[str, Any]:
    base_mode = "service" if mode.startswith("service") else mode
    summary: dict[str, Any] = rc.run_case(
        work / f"{mode}-{spacing:g}",
        mode=base_mode,
        service_url=url,
        table_id=table_id,
        spacing_m=spacing,
        write_impacts=False,
        asynchronous=(mode != "service-sync"),
    )
    return summary


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print one line per mode and density."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--repeats", type=int, default=3, help="runs per mode (default 3)")
    p.add_argument(
        "--spacing",
        type=float,
        nargs="+",
        default=[0.01, 0.003],
        help="initial parcel spacings in m (default 0.01 0.003)",
    )
    args = p.parse_args(argv)
    if args.repeats < 1:
        print("openfoam_overhead: error: --repeats must be >= 1", file=sys.stderr)
        return 2
    rc = _load_run_case()
    if not rc.openfoam_available():
        print(
            "openfoam_overhead: error: OpenFOAM or the compiled function object is missing "
            "(run .ci/install-openfoam.sh)",
            file=sys.stderr,
        )
        return 2

    tmp = Path(tempfile.mkdtemp(prefix="rc-openfoam-bench-"))
    proc, url = _start_service(tmp / "store")
    try:
        spec = json.loads((rc.CASE / "roughchargeSpec.json").read_text())
        with httpx.Client(base_url=url, timeout=30) as client:
            t0 = time.perf_counter()
            table_id = rc.request_table(client, spec)
            build_s = time.perf_counter() - t0
        print(
            f"# roughcharge OpenFOAM overhead benchmark: {os.cpu_count()} CPUs, load average "
            f"{os.getloadavg()[0]:.2f} at start; table {table_id} ready in {build_s:.2f} s"
        )
        print(
            f"# solver icoUncoupledKinematicParcelFoam, hopper, 600 steps; medians of "
            f"{args.repeats} interleaved runs per mode"
        )
        for spacing in args.spacing:
            results: dict[str, list[dict[str, Any]]] = {m: [] for m in MODES}
            for _ in range(args.repeats):
                for mode in MODES:
                    results[mode].append(_run_mode(rc, tmp, mode, url, table_id, spacing))
            n_parcels = results["none"][0]["n_parcels"]
            base_wall = statistics.median(r["solver_wall_s"] for r in results["none"])
            base_min = min(r["solver_wall_s"] for r in results["none"])
            base_cpu = statistics.median(r["execution_time_s"] for r in results["none"])
            print(
                f"spacing {spacing:g} m: {n_parcels} parcels, "
                f"{results['table'][0].get('n_impacts')} wall impacts"
            )
            for mode in MODES:
                rows = results[mode]
                wall = statistics.median(r["solver_wall_s"] for r in rows)
                wmin = min(r["solver_wall_s"] for r in rows)
                cpu = statistics.median(r["execution_time_s"] for r in rows)
                d_med = 100 * (wall / base_wall - 1)
                d_min = 100 * (wmin / base_min - 1)
                line = (
                    f"  {mode:<13s} wall median {wall:7.3f} s ({d_med:+6.1f} %)"
                    f" min {wmin:7.3f} s ({d_min:+6.1f} %)"
                    f"  cpu {cpu:6.2f} s ({100 * (cpu / base_cpu - 1):+6.1f} %)"
                )
                if mode != "none":
                    charging = statistics.median(r["charging_wall_s"] for r in rows)
                    line += (
                        f"  in roughCharge {charging:6.3f} s = {100 * charging / wall:4.1f} %"
                        f" of wall, {rows[0]['n_requests']} requests"
                    )
                print(line, flush=True)
        print(
            "# 'in roughCharge': wall time the solver's thread spent in the function object's "
            "postEvolve (measured inside it; robust against machine load)"
        )
        print("# goal: overhead <= 5 % of the solver time")
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
