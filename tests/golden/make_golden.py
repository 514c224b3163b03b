"""Write the golden RCQ1/RCR1 files of ``cases.json`` (run once; the files are committed).

Independent of the code under test: the bytes are assembled field by field with ``struct``
from the layout table in ``core/wire.py`` / service/CONTRACT.md, not with the codec.
Every implementation of the wire format (``roughcharge.core.wire``, the C/C++ clients) must
produce and accept exactly these bytes (``tests/test_wire.py``).

    python tests/golden/make_golden.py
"""

import json
import struct
from pathlib import Path

HERE = Path(__file__).resolve().parent


def f8(values: list[float]) -> bytes:
    return b"".join(struct.pack("<d", v) for v in values)


def main() -> None:
    cases = json.loads((HERE / "cases.json").read_text())
    for case in cases["requests"]:
        q = case.get("charge_C")
        head = struct.pack(
            "<4sIIIQ",
            b"RCQ1",
            len(case["normal_velocity_m_s"]),
            {"mean": 0, "sample": 1}[case["mode"]],
            0 if q is None else 1,
            case["seed"],
        )
        body = head + f8(case["normal_velocity_m_s"]) + f8(case["radius_m"]) + (f8(q) if q else b"")
        (HERE / case["file"]).write_bytes(body)
    for case in cases["responses"]:
        n = len(case["delta_charge_C"])
        body = struct.pack("<4sIQ", b"RCR1", n, 0) + b"".join(
            f8(case[k]) for k in ("delta_charge_C", "real_contact_area_m2", "charge_after_C")
        )
        (HERE / case["file"]).write_bytes(body)


if __name__ == "__main__":
    main()
