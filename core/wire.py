"""The binary batch format of ``POST /v1/tables/{id}/charge`` (``application/octet-stream``).

This module is the **one** codec of the RCQ1/RCR1 wire format. Like
:mod:`roughcharge.core.interpolation` it depends on **numpy only** and imports nothing from
the project, so a client copies it as a single file (the Python client's ``wire.py`` next to
``roughcharge_client.py``, the Yade example loads it from the checkout); the service uses
exactly this implementation. The golden files in ``tests/golden/`` pin its bytes: every
implementation of the format (this one, the C/C++ clients) must reproduce them.

A simulator (C, C++, Fortran) writes it without any library: fixed headers and raw
little-endian IEEE-754 float64 arrays, structure of arrays, no padding between them.

Request (``RCQ1``), 24-byte header then the arrays::

    offset  size  type        field
    0       4     char[4]     magic = "RCQ1"
    4       4     uint32      n        number of collisions
    8       4     uint32      mode     0 = mean, 1 = sample
    12      4     uint32      flags    bit 0: charge_C present; other bits must be 0
    16      8     uint64      seed     random seed of mode "sample" (ignored for "mean")
    24      8n    float64[n]  normal_velocity_m_s   normal impact velocity (m/s), > 0
    24+8n   8n    float64[n]  radius_m              particle (outer) radius (m), > 0
    24+16n  8n    float64[n]  charge_C              charge before impact (C); only if flag bit 0

    total = 24 + 16 n (+ 8 n with charges) bytes

Response (``RCR1``), 16-byte header then the arrays::

    offset  size  type        field
    0       4     char[4]     magic = "RCR1"
    4       4     uint32      n
    8       8     uint64      reserved = 0
    16      8n    float64[n]  delta_charge_C        charge gained in the impact (C)
    16+8n   8n    float64[n]  real_contact_area_m2  real contact area of the impact (m²)
    16+16n  8n    float64[n]  charge_after_C        charge after the impact (C)

    total = 16 + 24 n bytes

The same as C structs (x86-64 and AArch64 are little-endian; the headers have no padding)::

    #include <stdint.h>
    struct rcq1_header { char magic[4]; uint32_t n, mode, flags; uint64_t seed; };
    struct rcr1_header { char magic[4]; uint32_t n; uint64_t reserved; };
    /* request:  rcq1_header, double u[n], double r[n] (, double q[n] if flags & 1) */
    /* response: rcr1_header, double dq[n], double area[n], double q_after[n]        */

Errors are never binary: a bad request is answered with a JSON 422/413/404 body
(service/CONTRACT.md). Decoding errors raise :class:`WireFormatError` naming the header
field; the service answers them with HTTP 422.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

REQUEST_MAGIC = b"RCQ1"
RESPONSE_MAGIC = b"RCR1"
REQUEST_HEADER = struct.Struct("<4sIIIQ")
RESPONSE_HEADER = struct.Struct("<4sIQ")
FLAG_CHARGE = 1
MODES = ("mean", "sample")
_F8 = np.dtype("<f8")

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "FLAG_CHARGE",
    "MODES",
    "REQUEST_HEADER",
    "REQUEST_MAGIC",
    "RESPONSE_HEADER",
    "RESPONSE_MAGIC",
    "RESULT_KEYS",
    "ChargeBatch",
    "WireFormatError",
    "pack_request",
    "pack_response",
    "pack_response_buffer",
    "request_size",
    "unpack_request",
    "unpack_response",
]

RESULT_KEYS = ("delta_charge_C", "real_contact_area_m2", "charge_after_C")
"""The response arrays, in wire order."""


class WireFormatError(ValueError):
    """A batch does not follow the RCQ1/RCR1 layout.

    Parameters
    ----------
    field : str
        The offending header field (``magic``, ``n``, ``mode``, ``flags``, ``seed``) or
        ``body`` / an array name.
    message : str
        What is wrong.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.reason = message
        self.message = f"{field}: {message}"
        super().__init__(self.message)


@dataclass(frozen=True)
class ChargeBatch:
    """A decoded batch of collisions (arrays are read-only views of the request bytes).

    Parameters
    ----------
    normal_velocity_m_s, radius_m : numpy.ndarray
        Normal impact velocity (m/s) and particle radius (m), shape (n,).
    charge_C : numpy.ndarray or None
        Charge before the impact (C), or None (uncharged particles).
    mode : {"mean", "sample"}
        Mean table answer or a draw from the ensemble distribution.
    seed : int
        Seed of ``sample`` mode.
    """

    normal_velocity_m_s: FloatArray
    radius_m: FloatArray
    charge_C: FloatArray | None
    mode: str
    seed: int

    @property
    def n(self) -> int:
        """Number of collisions."""
        return int(self.normal_velocity_m_s.shape[0])


def request_size(n: int, with_charge: bool) -> int:
    """Byte size of an RCQ1 request with ``n`` collisions."""
    return REQUEST_HEADER.size + 8 * n * (3 if with_charge else 2)


def pack_request(
    normal_velocity_m_s: npt.ArrayLike,
    radius_m: npt.ArrayLike,
    charge_C: npt.ArrayLike | None = None,
    *,
    mode: str = "mean",
    seed: int = 0,
) -> bytes:
    """Encode a batch as an RCQ1 request (what a simulator sends).

    Raises
    ------
    WireFormatError
        Arrays of different lengths, unknown mode, or a seed outside uint64.
    """
    u = np.ascontiguousarray(normal_velocity_m_s, dtype=_F8).reshape(-1)
    r = np.ascontiguousarray(radius_m, dtype=_F8).reshape(-1)
    if r.shape != u.shape:
        raise WireFormatError("radius_m", f"must have the length of normal_velocity_m_s ({u.size})")
    if mode not in MODES:
        raise WireFormatError("mode", f"must be one of {MODES}, got {mode!r}")
    if not 0 <= int(seed) < 2**64:
        raise WireFormatError("seed", "must be in [0, 2**64)")
    parts = [u.tobytes(), r.tobytes()]
    flags = 0
    if charge_C is not None:
        q = np.ascontiguousarray(charge_C, dtype=_F8).reshape(-1)
        if q.shape != u.shape:
            raise WireFormatError(
                "charge_C", f"must have the length of normal_velocity_m_s ({u.size})"
            )
        parts.append(q.tobytes())
        flags |= FLAG_CHARGE
    head = REQUEST_HEADER.pack(REQUEST_MAGIC, u.size, MODES.index(mode), flags, int(seed))
    return head + b"".join(parts)


def unpack_request(body: bytes, *, max_batch: int | None = None) -> ChargeBatch:
    """Decode an RCQ1 request without copying the arrays.

    Parameters
    ----------
    body : bytes
        The request body.
    max_batch : int, optional
        Largest accepted n.

    Raises
    ------
    WireFormatError
        Naming the header field (``magic``, ``n``, ``mode``, ``flags``) or ``body`` when the
        length does not match the header.
    """
    if len(body) < REQUEST_HEADER.size:
        raise WireFormatError(
            "body",
            f"binary request needs a {REQUEST_HEADER.size}-byte RCQ1 header, got {len(body)} bytes",
        )
    magic, n, mode, flags, seed = REQUEST_HEADER.unpack_from(body, 0)
    if magic != REQUEST_MAGIC:
        raise WireFormatError("magic", f"must be b'RCQ1', got {magic!r}")
    if n == 0:
        raise WireFormatError("n", "must be >= 1")
    if max_batch is not None and n > max_batch:
        raise WireFormatError("n", f"batch of {n} collisions exceeds the limit of {max_batch}")
    if mode >= len(MODES):
        raise WireFormatError("mode", f"must be 0 (mean) or 1 (sample), got {mode}")
    if flags & ~FLAG_CHARGE:
        raise WireFormatError("flags", f"unknown flag bits {flags & ~FLAG_CHARGE:#x}")
    with_q = bool(flags & FLAG_CHARGE)
    expected = request_size(n, with_q)
    if len(body) != expected:
        raise WireFormatError(
            "body",
            f"length {len(body)} does not match the header (n={n}, flags={flags}): "
            f"expected {expected} bytes",
        )
    h = REQUEST_HEADER.size
    u = np.frombuffer(body, dtype=_F8, count=n, offset=h)
    r = np.frombuffer(body, dtype=_F8, count=n, offset=h + 8 * n)
    q = np.frombuffer(body, dtype=_F8, count=n, offset=h + 16 * n) if with_q else None
    return ChargeBatch(u, r, q, MODES[mode], int(seed))


def pack_response_buffer(
    delta_charge_C: npt.ArrayLike,
    real_contact_area_m2: npt.ArrayLike,
    charge_after_C: npt.ArrayLike,
) -> memoryview:
    """Encode the answers as an RCR1 response into one fresh buffer (no further copy).

    Raises
    ------
    WireFormatError
        Arrays of different lengths.
    """
    arrays = [
        np.asarray(a, dtype=_F8).reshape(-1)
        for a in (delta_charge_C, real_contact_area_m2, charge_after_C)
    ]
    n = arrays[0].size
    if any(a.size != n for a in arrays):
        raise WireFormatError("response", "arrays must have equal lengths")
    words = RESPONSE_HEADER.size // 8
    buf = np.empty(words + 3 * n, dtype=_F8)
    raw = buf.view(np.uint8)
    RESPONSE_HEADER.pack_into(raw.data, 0, RESPONSE_MAGIC, n, 0)
    for i, a in enumerate(arrays):
        buf[words + i * n : words + (i + 1) * n] = a
    return raw.data


def pack_response(
    delta_charge_C: npt.ArrayLike,
    real_contact_area_m2: npt.ArrayLike,
    charge_after_C: npt.ArrayLike,
) -> bytes:
    """Encode the answers as RCR1 response bytes (see :func:`pack_response_buffer`)."""
    return pack_response_buffer(delta_charge_C, real_contact_area_m2, charge_after_C).tobytes()


def unpack_response(body: bytes, *, expected_n: int | None = None) -> dict[str, FloatArray]:
    """Decode an RCR1 response into ``delta_charge_C``, ``real_contact_area_m2``,
    ``charge_after_C`` (read-only views of ``body``).

    Parameters
    ----------
    body : bytes
        The response body.
    expected_n : int, optional
        Number of collisions sent; a different ``n`` in the header is an error.

    Raises
    ------
    WireFormatError
        Wrong magic, count or length.
    """
    if len(body) < RESPONSE_HEADER.size:
        raise WireFormatError("body", "binary response shorter than its 16-byte header")
    magic, n, _ = RESPONSE_HEADER.unpack_from(body, 0)
    if magic != RESPONSE_MAGIC:
        raise WireFormatError("magic", f"must be b'RCR1', got {magic!r}")
    if expected_n is not None and n != expected_n:
        raise WireFormatError("n", f"response holds {n} collisions, {expected_n} were sent")
    if len(body) != RESPONSE_HEADER.size + 24 * n:
        raise WireFormatError(
            "body",
            f"length {len(body)} bytes does not match n={n}: "
            f"expected {RESPONSE_HEADER.size + 24 * n} bytes",
        )
    h = RESPONSE_HEADER.size
    return {
        name: np.frombuffer(body, dtype=_F8, count=n, offset=h + 8 * n * i)
        for i, name in enumerate(RESULT_KEYS)
    }
