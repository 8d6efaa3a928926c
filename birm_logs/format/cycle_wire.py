"""``birm.Cycle`` written by compiled code into a byte buffer: the bytes of
`birm_logs.format.cycle_encoder.encode_cycle` (the reference, and the path for any record this
one does not take), field for field, at a fraction of its cost (one compiled call per cycle
instead of ~30 bytes objects). tests/logs/test_cycle_wire.py checks the two are identical.

The arrays are float64 and C-contiguous (their bytes are copied as they are: the caller
compiles for those types only, birm_logs.io.cycle_frames).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit_inline

U8 = NDArray[np.uint8]
WIRE_DOUBLE, WIRE_LENGTH, WIRE_FIXED32, WIRE_VARINT = 1, 2, 5, 0


@njit_inline
def put_varint(buf: U8, at: int, value: int) -> int:
    """``value`` (0 ≤ value < 2**63) as a varint at ``buf[at]``; the index after it."""
    while value >= 128:
        buf[at] = (value & 127) | 128
        value >>= 7
        at += 1
    buf[at] = value
    return at + 1


@njit_inline
def varint_size(value: int) -> int:
    n = 1
    while value >= 128:
        value >>= 7
        n += 1
    return n


@njit_inline
def put_tag(buf: U8, at: int, field: int, wire: int) -> int:
    return put_varint(buf, at, field << 3 | wire)


@njit_inline
def put_double(buf: U8, at: int, value: float, bits: NDArray[np.uint64]) -> int:
    """``value``'s 8 bytes at ``buf[at]``. ``bits`` is one uint64 whose float64 view is written
    with the value: a view of each value or array would cost reference counts."""
    bits.view(np.float64)[0] = value
    u = bits[0]
    for i in range(8):
        buf[at + i] = (u >> np.uint64(8 * i)) & np.uint64(0xFF)
    return at + 8


@njit_inline
def put_fixed32(buf: U8, at: int, value: int) -> int:
    for i in range(4):
        buf[at + i] = (value >> (8 * i)) & 0xFF
    return at + 4


@njit_inline
def put_fixed64(buf: U8, at: int, value: int) -> int:
    for i in range(8):
        buf[at + i] = (value >> (8 * i)) & 0xFF
    return at + 8


@njit_inline
def put_packed_doubles(
    buf: U8, at: int, field: int, values: NDArray[np.float64], bits: NDArray[np.uint64]
) -> int:
    """The packed field of ``values`` (1-D float64), nothing when empty."""
    n = values.size
    if n == 0:
        return at
    at = put_tag(buf, at, field, WIRE_LENGTH)
    at = put_varint(buf, at, 8 * n)
    f = bits.view(np.float64)
    for k in range(n):
        f[0] = values[k]
        u = bits[0]
        for i in range(8):
            buf[at + i] = (u >> np.uint64(8 * i)) & np.uint64(0xFF)
        at += 8
    return at


@njit_inline
def put_packed_matrix(
    buf: U8, at: int, field: int, values: NDArray[np.float64], bits: NDArray[np.uint64]
) -> int:
    """`put_packed_doubles` of a C-contiguous array of any shape, row-major."""
    return put_packed_doubles(buf, at, field, values.reshape(values.size), bits)


@njit_inline
def put_packed_varints(buf: U8, at: int, field: int, payload: bytes) -> int:
    """The packed field whose payload (varints already) is ``payload``, nothing when empty."""
    n = len(payload)
    if n == 0:
        return at
    at = put_tag(buf, at, field, WIRE_LENGTH)
    at = put_varint(buf, at, n)
    for k in range(n):
        buf[at + k] = payload[k]
    return at + n


@njit_inline
def put_packed_small_uints(buf: U8, at: int, field: int, values: bytes) -> int:
    """The packed field of ``values`` (each < 256), nothing when empty."""
    n = len(values)
    if n == 0:
        return at
    size = 0
    for v in values:
        size += 1 if v < 128 else 2
    at = put_tag(buf, at, field, WIRE_LENGTH)
    at = put_varint(buf, at, size)
    for v in values:
        at = put_varint(buf, at, int(v))
    return at


@njit_inline
def cycle_size_bound(n_doubles: int, n_payload: int) -> int:
    """Bytes a Cycle of ``n_doubles`` array entries and ``n_payload`` packed-uint entries
    (≤ 2 bytes each) takes at most: 8 per double, 2 per uint, 64 fixed fields, 6 per
    length-delimited field (17 of them)."""
    return 8 * n_doubles + 2 * n_payload + 64 + 6 * 17


@njit_inline
def put_cycle(
    buf: U8,
    at: int,
    t: float,
    index: int,
    q: NDArray[np.float64],
    dq: NDArray[np.float64],
    dq_cmd: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    x: NDArray[np.float64],
    x_ref: NDArray[np.float64],
    xdot_ref: NDArray[np.float64],
    xdot_task: NDArray[np.float64],
    base_pose: NDArray[np.float64],
    iterations: int,
    residual: float,
    solve_time: float,
    status: int,
    kinetic_energy: float,
    min_clearance: float,
    plan_status: int,
    plan_velocity: NDArray[np.float64],
    plan_version: int,
    a_rows: NDArray[np.float64],
    b: NDArray[np.float64],
    distances: NDArray[np.float64],
    points: bytes,
    obstacles: bytes,
    active: bytes,
) -> int:
    """The Cycle at ``buf[at]`` in encode_cycle's field order; the index after it.
    ``plan_status`` < 0: a planner without a plan layer (fields 25–27 left out)."""
    bits = np.empty(1, np.uint64)
    at = put_tag(buf, at, 1, WIRE_DOUBLE)
    at = put_double(buf, at, t, bits)
    at = put_tag(buf, at, 2, WIRE_DOUBLE)
    at = put_fixed64(buf, at, index)
    at = put_packed_doubles(buf, at, 3, q, bits)
    at = put_packed_doubles(buf, at, 4, dq, bits)
    at = put_packed_doubles(buf, at, 5, dq_cmd, bits)
    at = put_packed_doubles(buf, at, 6, lower, bits)
    at = put_packed_doubles(buf, at, 7, upper, bits)
    at = put_packed_doubles(buf, at, 8, x, bits)
    at = put_packed_doubles(buf, at, 9, x_ref, bits)
    at = put_packed_doubles(buf, at, 10, xdot_ref, bits)
    at = put_packed_doubles(buf, at, 11, xdot_task, bits)
    at = put_packed_doubles(buf, at, 23, base_pose, bits)
    at = put_tag(buf, at, 18, WIRE_FIXED32)
    at = put_fixed32(buf, at, iterations)
    at = put_tag(buf, at, 19, WIRE_DOUBLE)
    at = put_double(buf, at, residual, bits)
    at = put_tag(buf, at, 20, WIRE_DOUBLE)
    at = put_double(buf, at, solve_time, bits)
    at = put_tag(buf, at, 21, WIRE_VARINT)
    at = put_varint(buf, at, status)
    at = put_tag(buf, at, 22, WIRE_DOUBLE)
    at = put_double(buf, at, kinetic_energy, bits)
    at = put_tag(buf, at, 24, WIRE_DOUBLE)
    at = put_double(buf, at, min_clearance, bits)
    if plan_status >= 0:
        at = put_packed_doubles(buf, at, 25, plan_velocity, bits)
        at = put_tag(buf, at, 26, WIRE_FIXED32)
        at = put_fixed32(buf, at, plan_version)
        at = put_tag(buf, at, 27, WIRE_VARINT)
        at = put_varint(buf, at, plan_status)
    at = put_packed_matrix(buf, at, 12, a_rows, bits)
    at = put_packed_doubles(buf, at, 13, b, bits)
    at = put_packed_doubles(buf, at, 14, distances, bits)
    at = put_packed_varints(buf, at, 15, points)
    at = put_packed_varints(buf, at, 16, obstacles)
    at = put_packed_small_uints(buf, at, 17, active)
    return at
