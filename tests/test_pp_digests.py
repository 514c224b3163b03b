"""The PP tables keep their bits: array digests of small PP tables (both kernel paths).

tests/golden/pp_digests.json pins sha256 of every array of the tables of
tests/pp_digest_cases.py (rough-rough, different bodies, calibration contact, spheroids, a
smooth partner, the coupled model), built before the PP build was made faster; the compiled
and the numpy kernels must both give them. Digests of float arrays depend on numpy's
transcendental functions, so they are compared under the numpy version that pinned them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests import pp_digest_cases

GOLDEN = Path(__file__).parent / "golden" / "pp_digests.json"


@pytest.mark.parametrize("kernels", ["auto", "numpy"])
@pytest.mark.parametrize("case", sorted(pp_digest_cases.cases()))
def test_pp_table_arrays_keep_their_pinned_digests(case, kernels, monkeypatch):
    pinned = json.loads(GOLDEN.read_text())
    if pinned["numpy_version"] != np.__version__:
        pytest.skip(
            f"digests pinned with numpy {pinned['numpy_version']}: pip install "
            f"numpy=={pinned['numpy_version']} enables this test"
        )
    monkeypatch.setenv("ROUGHCHARGE_KERNELS", kernels)
    got = pp_digest_cases.all_digests([case])[case]
    want = pinned["cases"][case]
    assert sorted(got) == sorted(want)
    changed = [k for k in want if got[k] != want[k]]
    assert not changed, changed
