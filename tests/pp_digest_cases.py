"""Small particle-particle tables whose array digests are pinned (tests/test_pp_digests.py).

Run ``python tests/pp_digest_cases.py`` to print the digests of the current code as JSON.
"""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np
from roughcharge.core.materials import get_material
from roughcharge.core.pair_ensemble import PairCharging, PairEnsembleSpec, build_pair_ensemble
from roughcharge.core.roughness import PE_NASCENT, Roughness

PE = get_material("PE")
PTFE = get_material("PTFE")
GLASS = get_material("glass")
ROUGH_B = Roughness(ra_m=1.0e-6, rq_m=1.2e-6, name="b", rms_slope=0.05)
SPHEROID = Roughness(
    ra_m=1.0e-6, rq_m=1.3e-6, name="s", shape="spheroid", aspect_ratio=0.6, rms_slope=0.04
)
SPHEROID_B = Roughness(
    ra_m=0.8e-6, rq_m=1.0e-6, name="sb", shape="spheroid", aspect_ratio=0.8, rms_slope=0.03
)
VELS = (0.1, 0.5, 0.91, 2.0, 3.0)
REF = PairCharging(
    reference_velocity_m_s=0.91,
    reference_radius_m=4e-4,
    reference_radius_b_m=6e-4,
    reference_impact_charge_C=-2e-13,
)


def cases() -> dict[str, PairEnsembleSpec]:
    """The pinned specs: rough-rough, different bodies, spheroids, smooth partner, coupled."""
    sig = PairCharging(charge_density_C_m2=-1e-5)
    r3 = (2e-4, 4e-4, 8e-4)
    return {
        "pe-pe-persson": PairEnsembleSpec(
            PE, PE, PE_NASCENT, PE_NASCENT, "persson", VELS, r3, r3, surfaces=230, seed=0,
            charging=sig,
        ),
        "pe-ptfe-pastewka-ref": PairEnsembleSpec(
            PE, PTFE, PE_NASCENT, ROUGH_B, "pastewka", VELS, (3e-4, 6e-4), (2e-4, 4e-4, 9e-4),
            surfaces=40, seed=5, charging=REF,
        ),
        "ptfe-pe-macro-swapped": PairEnsembleSpec(
            PTFE, PE, ROUGH_B, PE_NASCENT, "macro", VELS, (2e-4, 9e-4), (3e-4, 6e-4),
            surfaces=40, seed=5, charging=sig,
        ),
        "spheroid-pastewka": PairEnsembleSpec(
            PE, GLASS, SPHEROID, SPHEROID_B, "pastewka", VELS, (3e-4, 7e-4), (3e-4, 7e-4),
            surfaces=30, seed=2, charging=sig,
        ),
        "pe-smooth-glass": PairEnsembleSpec(
            PE, GLASS, PE_NASCENT, None, "persson", VELS, (3e-4, 7e-4), (2e-4, 1e-3),
            surfaces=30, seed=1, charging=sig,
        ),
        "pe-pe-persson-coupled": PairEnsembleSpec(
            PE, PE, PE_NASCENT, PE_NASCENT, "persson-coupled", (0.3, 2.0), (3e-4,), (3e-4, 6e-4),
            surfaces=6, seed=4, charging=sig,
        ),
    }  # fmt: skip


def digests(table: dict[str, np.ndarray]) -> dict[str, str]:
    """sha256 of dtype, shape and bytes of every array of a table."""
    out = {}
    for key in sorted(table):
        a = np.ascontiguousarray(np.asarray(table[key]))
        h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
        out[key] = h.hexdigest()
    return out


def all_digests(names: list[str] | None = None) -> dict[str, dict[str, str]]:
    """Digests of every case (or of ``names``)."""
    specs = cases()
    return {n: digests(build_pair_ensemble(specs[n])) for n in (names or list(specs))}


if __name__ == "__main__":
    json.dump(all_digests(sys.argv[1:] or None), sys.stdout, indent=1, sort_keys=True)
    print()
