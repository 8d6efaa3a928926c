"""Hand-written protobuf encoder of ``birm.Cycle``: the recorder's hot path.

Produces exactly the bytes ``cycle_pb2.Cycle.SerializeToString()`` gives for the same content
(fields in number order, packed repeated fields, proto3 defaults omitted), at a fraction of the
cost of building a message object. ``tests/logs/test_roundtrip.py`` checks the equality.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from birm_logs.errors import RecordError
from planner.record import CycleRecord
from birm_logs.well_known import STATUS_VALUES

_D = struct.Struct("<d")
_VARINT1 = [bytes([i]) for i in range(128)]


def varint(value: int) -> bytes:
    """Unsigned LEB128 of a non-negative int < 2**64."""
    if value < 128:
        if value < 0:
            raise RecordError(f"negative value {value} for an unsigned field")
        return _VARINT1[value]
    if value >= 1 << 64:
        raise RecordError(f"value {value} does not fit in 64 bits")
    out = bytearray()
    while value >= 128:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _tag(field: int, wire: int) -> bytes:
    return varint(field << 3 | wire)


_T_T = _tag(1, 1)
_T_INDEX = _tag(2, 0)
_T_ITER = _tag(18, 0)
_T_RESID = _tag(19, 1)
_T_SOLVE = _tag(20, 1)
_T_STATUS = _tag(21, 0)
_T_KE = _tag(22, 1)
_T_MINCL = _tag(24, 1)
_T_PACKED = {f: _tag(f, 2) for f in range(3, 24)}

F64 = np.dtype("<f8")


def packed_doubles(field: int, value: object) -> bytes:
    """The packed field of a float array (row-major for 2-D), b"" when empty."""
    arr = value if type(value) is np.ndarray and value.dtype == F64 else np.asarray(value, F64)
    if arr.size == 0:
        return b""
    data = arr.tobytes()
    n = len(data)
    return _T_PACKED[field] + (_VARINT1[n] if n < 128 else varint(n)) + data


def packed_uints(field: int, values: Sequence[int] | bytes) -> bytes:
    """The packed field of non-negative ints (uint32), b"" when empty."""
    if not values:
        return b""
    if isinstance(values, bytes):
        data = values
    else:
        try:
            data = bytes(values)  # every value < 256 ...
            if max(data) >= 128:  # ... but only < 128 is one varint byte
                raise ValueError
        except (ValueError, TypeError):
            data = b"".join(varint(_uint32(v)) for v in values)
    n = len(data)
    return _T_PACKED[field] + (_VARINT1[n] if n < 128 else varint(n)) + data


def uint_bytes(values: Sequence[int]) -> bytes:
    """The payload of a packed uint32 field (no tag or length)."""
    return b"".join(varint(_uint32(v)) for v in values)


def _uint32(v: object) -> int:
    i = int(v)  # type: ignore[call-overload]
    if not 0 <= i < 1 << 32:
        raise RecordError(f"value {i} does not fit in uint32")
    return i


def _double(tag: bytes, v: float) -> bytes:
    # proto3 omits a double whose bits are all zero (+0.0), and writes -0.0 and NaN.
    b = _D.pack(v)
    return b"" if b == b"\0\0\0\0\0\0\0\0" else tag + b


_STATUS_BYTES = {name: (_T_STATUS + varint(v) if v else b"") for name, v in STATUS_VALUES.items()}


def encode_cycle(rec: CycleRecord, points: bytes, obstacles: bytes) -> bytes:
    """Serialize a CycleRecord-like object as ``birm.Cycle``.

    ``points``/``obstacles`` are the payloads of the packed ``distance_points`` /
    ``distance_obstacles`` fields (the recorder maps names to indexes).
    """
    try:
        status = _STATUS_BYTES[rec.status]
    except KeyError:
        raise RecordError(f"unknown status {rec.status!r}") from None
    index = int(rec.index)
    iterations = int(rec.iterations)
    parts = [
        _double(_T_T, rec.t),
        (_T_INDEX + varint(index)) if index else b"",
        packed_doubles(3, rec.q),
        packed_doubles(4, rec.dq),
        packed_doubles(5, rec.dq_cmd),
        packed_doubles(6, rec.lower),
        packed_doubles(7, rec.upper),
        packed_doubles(8, rec.x),
        packed_doubles(9, rec.x_ref),
        packed_doubles(10, rec.xdot_ref),
        packed_doubles(11, rec.xdot_task),
        packed_doubles(12, rec.a_rows),
        packed_doubles(13, rec.b),
        packed_doubles(14, rec.distances),
        packed_uints(15, points),
        packed_uints(16, obstacles),
        packed_uints(17, rec.active),
        (_T_ITER + varint(iterations)) if iterations else b"",
        _double(_T_RESID, rec.residual),
        _double(_T_SOLVE, rec.solve_time),
        status,
        _double(_T_KE, rec.kinetic_energy),
        packed_doubles(23, rec.base_pose),
        _double(_T_MINCL, rec.min_clearance),
    ]
    if iterations >= 1 << 32:
        raise RecordError(f"iterations {iterations} does not fit in uint32")
    return b"".join(parts)
