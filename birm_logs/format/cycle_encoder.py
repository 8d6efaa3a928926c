"""Hand-written protobuf encoder of ``birm.Cycle``: the recorder's hot path.

Valid protobuf that any parser reads as the same message (``tests/logs`` checks it against
``cycle_pb2``), laid out for the columnar reader: scalars always present, fixed-size arrays
first, variable-length arrays last (see ``schemas/birm/cycle.proto``).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from birm_logs.errors import RecordError
from birm_logs.format.names import PLAN_STATUS_VALUES, STATUS_VALUES
from planner.planners.cycle_record import CycleRecord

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
_T_INDEX = _tag(2, 1)  # fixed64
_T_ITER = _tag(18, 5)  # fixed32
_T_RESID = _tag(19, 1)
_T_SOLVE = _tag(20, 1)
_T_STATUS = _tag(21, 0)
_T_KE = _tag(22, 1)
_T_MINCL = _tag(24, 1)
_T_PLAN_VERSION = _tag(26, 5)  # fixed32
_T_PLAN_STATUS = _tag(27, 0)
_T_PACKED = {f: _tag(f, 2) for f in range(3, 26)}
_Q = struct.Struct("<Q")
_I = struct.Struct("<I")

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


_STATUS_BYTES = {name: _T_STATUS + varint(v) for name, v in STATUS_VALUES.items()}
_PLAN_STATUS_BYTES = {name: _T_PLAN_STATUS + varint(v) for name, v in PLAN_STATUS_VALUES.items()}


def _plan_fields(rec: CycleRecord) -> bytes:
    """Fields 25–27 of a planner with a plan layer (``plan_status`` set), else nothing: the
    messages of every other planner stay byte for byte what they were."""
    if not rec.plan_status:
        return b""
    try:
        status = _PLAN_STATUS_BYTES[rec.plan_status]
    except KeyError:
        raise RecordError(f"unknown plan status {rec.plan_status!r}") from None
    version = int(rec.plan_version)
    if not 0 <= version < 1 << 32:
        raise RecordError(f"plan_version {version} does not fit in uint32")
    return packed_doubles(25, rec.plan_velocity) + _T_PLAN_VERSION + _I.pack(version) + status


_JOINT_FIELDS = ("q", "dq")
_OPTIONAL_JOINT_FIELDS = ("dq_cmd", "lower", "upper", "plan_velocity")
_OPTIONAL_FIXED = {"x": 3, "x_ref": 3, "xdot_ref": 3, "xdot_task": 3, "base_pose": 7}


def _lengths_fit(rec: CycleRecord, n: int) -> bool:
    """`check_lengths`'s verdict for a record of ndarrays (every planner's), at a fifth of the
    cost of its ~15 np.size calls per cycle; False sends it down the general path."""
    nd = np.ndarray
    q, dq, cmd, lo, hi, plan = rec.q, rec.dq, rec.dq_cmd, rec.lower, rec.upper, rec.plan_velocity
    x, xr, xdr, xt, pose = rec.x, rec.x_ref, rec.xdot_ref, rec.xdot_task, rec.base_pose
    a, b, d = rec.a_rows, rec.b, rec.distances
    if not (
        type(q) is nd
        and type(dq) is nd
        and type(cmd) is nd
        and type(lo) is nd
        and type(hi) is nd
        and type(plan) is nd
        and type(x) is nd
        and type(xr) is nd
        and type(xdr) is nd
        and type(xt) is nd
        and type(pose) is nd
        and type(a) is nd
        and type(b) is nd
        and type(d) is nd
        and n > 0
    ):
        return False
    nd_ = d.size
    return (
        q.size == n
        and dq.size == n
        and cmd.size in (0, n)
        and lo.size in (0, n)
        and hi.size in (0, n)
        and plan.size in (0, n)
        and x.size in (0, 3)
        and xr.size in (0, 3)
        and xdr.size in (0, 3)
        and xt.size in (0, 3)
        and pose.size in (0, 7)
        and a.size == n * b.size
        and len(rec.distance_points) == nd_
        and len(rec.distance_obstacles) == nd_
    )


def check_lengths(rec: CycleRecord, n_joints: int) -> None:
    """Refuse a record whose arrays do not fit a robot of ``n_joints`` joints: q and q̇ have one
    entry per joint; the planner's vectors (command, bounds, plan velocity) one per joint or
    none (a measured-only record); x, x_ref, ẋ_ref, ẋ_task three or none, the base pose seven
    or none; a_rows n_joints columns, with b one entry per row and the distance arrays of
    equal length."""
    if _lengths_fit(rec, n_joints):
        return
    bad: list[str] = []
    for name in _JOINT_FIELDS:
        if np.size(getattr(rec, name)) != n_joints:
            bad.append(f"{name} has {np.size(getattr(rec, name))} entries")
    for name in _OPTIONAL_JOINT_FIELDS:
        if np.size(getattr(rec, name)) not in (0, n_joints):
            bad.append(f"{name} has {np.size(getattr(rec, name))} entries")
    for name, width in _OPTIONAL_FIXED.items():
        if np.size(getattr(rec, name)) not in (0, width):
            bad.append(f"{name} has {np.size(getattr(rec, name))} entries, not {width} or 0")
    rows, rem = divmod(int(np.size(rec.a_rows)), max(n_joints, 1))
    if rem:
        bad.append(f"a_rows has {np.size(rec.a_rows)} entries, not {n_joints} per row")
    elif np.size(rec.b) != rows:
        bad.append(f"b has {np.size(rec.b)} entries for {rows} rows of a_rows")
    nd = int(np.size(rec.distances))
    if len(rec.distance_points) != nd or len(rec.distance_obstacles) != nd:
        bad.append(
            f"{nd} distances with {len(rec.distance_points)} points and "
            f"{len(rec.distance_obstacles)} obstacles"
        )
    if bad:
        raise RecordError(f"does not fit the run's {n_joints}-joint URDF: {'; '.join(bad)}")


def encode_cycle(rec: CycleRecord, points: bytes, obstacles: bytes) -> bytes:
    """Serialize a CycleRecord as ``birm.Cycle`` in the birm layout (see cycle.proto): every
    scalar, then the fixed-size arrays, then the variable-length ones.

    ``points``/``obstacles`` are the payloads of the packed ``distance_points`` /
    ``distance_obstacles`` fields (the recorder maps names to indexes).
    """
    try:
        status = _STATUS_BYTES[rec.status]
    except (KeyError, TypeError):
        raise RecordError(f"unknown status {rec.status!r}") from None
    iterations = int(rec.iterations)
    if not 0 <= iterations < 1 << 32:
        raise RecordError(f"iterations {iterations} does not fit in uint32")
    a_rows = rec.a_rows  # its width is the robot's: checked by check_lengths, which knows it
    return b"".join(
        [
            *_measured_head(rec),
            packed_doubles(5, rec.dq_cmd),
            packed_doubles(6, rec.lower),
            packed_doubles(7, rec.upper),
            packed_doubles(8, rec.x),
            packed_doubles(9, rec.x_ref),
            packed_doubles(10, rec.xdot_ref),
            packed_doubles(11, rec.xdot_task),
            packed_doubles(23, rec.base_pose),
            _T_ITER,
            _I.pack(iterations),
            _T_RESID,
            _D.pack(rec.residual),
            _T_SOLVE,
            _D.pack(rec.solve_time),
            status,
            _T_KE,
            _D.pack(rec.kinetic_energy),
            _T_MINCL,
            _D.pack(rec.min_clearance),
            _plan_fields(rec),
            packed_doubles(12, a_rows),
            packed_doubles(13, rec.b),
            packed_doubles(14, rec.distances),
            packed_uints(15, points),
            packed_uints(16, obstacles),
            packed_uints(17, rec.active),
        ]
    )


def _measured_head(rec: CycleRecord) -> list[bytes]:
    """``t``, ``index``, ``q``, ``dq``: the fields every cycle of every log starts with."""
    index = int(rec.index)
    if not 0 <= index < 1 << 64:
        raise RecordError(f"index {index} does not fit in uint64")
    return [
        _T_T,
        _D.pack(rec.t),
        _T_INDEX,
        _Q.pack(index),
        packed_doubles(3, rec.q),
        packed_doubles(4, rec.dq),
    ]


def encode_measured(rec: CycleRecord) -> bytes:
    """Serialize the measured part of a CycleRecord as ``birm.Cycle`` (a field log): ``t``,
    ``index``, ``q``, ``dq`` and, when not empty, ``x_ref``, ``xdot_ref`` and ``base_pose``.
    The planner's fields are not written at all (absent, not zero or NaN)."""
    return b"".join(
        [
            *_measured_head(rec),
            packed_doubles(9, rec.x_ref),
            packed_doubles(10, rec.xdot_ref),
            packed_doubles(23, rec.base_pose),
        ]
    )
