"""The OpenFOAM client's C++ RCQ1/RCR1 codec (``roughChargeWire.H``) against the golden files.

``clients/openfoam/src/RoughCharge/roughChargeWire.H`` is plain C++11 (the function object's
``Client::charge`` uses it); it is compiled here alone with g++ and must produce the request
bytes of ``tests/golden/rcq1_*.bin`` and decode ``tests/golden/rcr1.bin`` to its case.
Needs g++ (skipped without it, a failure in CI).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden"
CASES = json.loads((GOLDEN / "cases.json").read_text())
HEADER_DIR = ROOT / "clients" / "openfoam" / "src" / "RoughCharge"

DRIVER = r"""
#include "roughChargeWire.H"
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>

// encode MODE SEED N HASQ IN OUT: IN = u[n] r[n] (q[n]) doubles -> OUT = request bytes
// decode N IN OUT: IN = response bytes -> OUT = dq[n] area[n] qAfter[n], or the error on stderr
int main(int argc, char** argv) {
    if (argc < 4) return 1;
    const std::string what = argv[1];
    if (what == "encode") {
        const uint32_t mode = std::strtoul(argv[2], nullptr, 10);
        const uint64_t seed = std::strtoull(argv[3], nullptr, 10);
        const size_t n = std::strtoul(argv[4], nullptr, 10);
        const bool hasQ = argv[5][0] == '1';
        std::vector<double> in((hasQ ? 3 : 2) * n);
        std::FILE* f = std::fopen(argv[6], "rb");
        if (std::fread(in.data(), 8, in.size(), f) != in.size()) return 4;
        std::fclose(f);
        std::vector<unsigned char> out;
        roughChargeWire::encodeRequest(mode, seed, n, in.data(), in.data() + n,
                                       hasQ ? in.data() + 2 * n : nullptr, out);
        std::FILE* o = std::fopen(argv[7], "wb");
        std::fwrite(out.data(), 1, out.size(), o);
        std::fclose(o);
        return 0;
    }
    const size_t n = std::strtoul(argv[2], nullptr, 10);
    std::ifstream is(argv[3], std::ios::binary);
    std::string body((std::istreambuf_iterator<char>(is)), std::istreambuf_iterator<char>());
    std::vector<double> out(3 * n);
    const std::string why = roughChargeWire::decodeResponse(
        body.data(), body.size(), n, out.data(), out.data() + n, out.data() + 2 * n);
    if (!why.empty()) {
        std::fprintf(stderr, "%s\n", why.c_str());
        return 3;
    }
    std::FILE* o = std::fopen(argv[4], "wb");
    std::fwrite(out.data(), 8, out.size(), o);
    std::fclose(o);
    return 0;
}
"""


@pytest.fixture(scope="module")
def driver(tmp_path_factory: pytest.TempPathFactory) -> Path:
    gxx = shutil.which("g++")
    if gxx is None:
        if os.environ.get("CI"):
            pytest.fail("CI: g++ not found (.ci/install-openfoam.sh installs it)")
        pytest.skip("g++ not found: run .ci/install-openfoam.sh (or apt-get install g++)")
    d = tmp_path_factory.mktemp("wire_cpp")
    (d / "driver.cpp").write_text(DRIVER)
    exe = d / "driver"
    subprocess.run(
        [
            *(gxx, "-std=c++11", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{HEADER_DIR}"),
            *("-fsanitize=address,undefined", "-o", str(exe), str(d / "driver.cpp")),
        ],
        check=True,
    )
    return exe


@pytest.mark.parametrize("case", CASES["requests"], ids=lambda c: c["file"])
def test_cpp_request_is_the_golden_bytes(
    driver: Path, tmp_path: Path, case: dict[str, Any]
) -> None:
    q = case.get("charge_C")
    arrays = [case["normal_velocity_m_s"], case["radius_m"]] + ([q] if q is not None else [])
    (tmp_path / "in.bin").write_bytes(
        np.concatenate([np.array(a, "<f8") for a in arrays]).tobytes()
    )
    mode = {"mean": 0, "sample": 1}[case["mode"]]
    n = len(case["normal_velocity_m_s"])
    args = ["encode", str(mode), str(case["seed"]), str(n), "1" if q is not None else "0"]
    subprocess.run([driver, *args, tmp_path / "in.bin", tmp_path / "out.bin"], check=True)
    assert (tmp_path / "out.bin").read_bytes() == (GOLDEN / case["file"]).read_bytes()


def test_cpp_decodes_the_golden_response(driver: Path, tmp_path: Path) -> None:
    case = CASES["responses"][0]
    n = len(case["delta_charge_C"])
    golden = GOLDEN / case["file"]
    subprocess.run([driver, "decode", str(n), golden, tmp_path / "out.bin"], check=True)
    out = np.fromfile(tmp_path / "out.bin").reshape(3, n)
    for k, key in enumerate(("delta_charge_C", "real_contact_area_m2", "charge_after_C")):
        np.testing.assert_array_equal(out[k], case[key], err_msg=key)
    # the wrong count and a truncated body are rejected with a message
    proc = subprocess.run(
        [driver, "decode", str(n + 1), golden, tmp_path / "o.bin"], capture_output=True, text=True
    )
    assert proc.returncode == 3 and "expected an RCR1 response" in proc.stderr
    (tmp_path / "short.bin").write_bytes(golden.read_bytes()[:-8])
    proc = subprocess.run(
        [driver, "decode", str(n), tmp_path / "short.bin", tmp_path / "o.bin"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 3 and "bytes" in proc.stderr
