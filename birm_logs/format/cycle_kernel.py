"""A compiled (numba) protobuf wire-format parser for many ``birm.Cycle`` messages at once.

Two passes over the messages of a batch: the first checks every tag, length and varint and
counts the entries of each repeated field per message, the second writes the values into
columns sized by those counts. Any valid encoding of the schema is read (packed or unpacked
repeated fields, any field order, repeated occurrences with the last scalar winning, unknown
fields skipped); a group, a known field with a wire type the schema does not give it, or a
malformed message makes it answer None, and the caller decodes the batch with the protobuf
runtime (``cycle_decoder.decode_reference``, the test oracle), as before.

The field map is birm_logs/format/columns.py's: a field added there is decoded here too.
Fixed-width values are copied as their bytes (little endian), so every double, NaN payloads
included, is the message's bit for bit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from birm_logs.format.columns import (
    DOUBLE_LISTS,
    DOUBLE_SCALARS,
    FIXED32_SCALARS,
    FIXED64_SCALARS,
    UINT_LISTS,
    VARINT_SCALARS,
    Columns,
    empty_columns,
)
from planner.jit import njit, njit_inline

I64 = NDArray[np.int64]
U8 = NDArray[np.uint8]

SKIP, F64, FIX64, FIX32, VARINT, DLIST, ULIST = range(7)
MAX_LENGTH = 1 << 40
"""A length prefix above this is damage, not data."""


def _tables() -> tuple[I64, I64]:
    """(kind, slot) of every field number up to the largest known one (SKIP: unknown)."""
    groups = (
        (DOUBLE_SCALARS, F64),
        (FIXED64_SCALARS, FIX64),
        (FIXED32_SCALARS, FIX32),
        (VARINT_SCALARS, VARINT),
        (DOUBLE_LISTS, DLIST),
        (UINT_LISTS, ULIST),
    )
    top = max(f for fields, _ in groups for f in fields)
    kind = np.zeros(top + 1, np.int64)
    slot = np.zeros(top + 1, np.int64)
    for fields, k in groups:
        for i, f in enumerate(fields):
            kind[f] = k
            slot[f] = i
    return kind, slot


KIND, SLOT = _tables()


@njit_inline
def _varint(buf: U8, p: int, end: int) -> tuple[int, int]:
    """(value as uint64 bits in an int64, next position); next = -1 when malformed."""
    if p < end and buf[p] < 0x80:  # tags and small values: one byte
        return int(buf[p]), p + 1
    v = np.uint64(0)
    for k in range(10):
        if p + k >= end:
            return 0, -1
        b = buf[p + k]
        v |= np.uint64(b & 0x7F) << np.uint64(7 * k)
        if b < 0x80:
            return int(np.int64(v)), p + k + 1
    return 0, -1


@njit_inline
def _uint_run(
    buf: U8,
    r: int,
    stop: int,
    fill: bool,
    uvals: NDArray[np.uint32],
    ucur: I64,
    ucount: I64,
    m: int,
    s: int,
) -> bool:
    """The varints of buf[r:stop] as entries of uint list `s` of message `m` (counted, or
    written at ucur[s] and on); False when one is malformed or runs past `stop`."""
    while r < stop:
        v, r = _varint(buf, r, stop)
        if r < 0:
            return False
        if fill:
            uvals[ucur[s]] = np.uint32(v & 0xFFFFFFFF)
            ucur[s] += 1
        else:
            ucount[m, s] += 1
    return True


@njit
def _parse(
    buf: U8,
    starts: I64,
    ends: I64,
    kind: I64,
    slot: I64,
    fill: bool,
    dcount: I64,
    ucount: I64,
    dscal: NDArray[np.uint64],
    fix64: NDArray[np.uint64],
    fix32: NDArray[np.uint32],
    vint: NDArray[np.uint32],
    doff: I64,
    dvals: NDArray[np.uint64],
    uoff: I64,
    uvals: NDArray[np.uint32],
) -> bool:
    """One pass. Counting (`fill` False): the entries of each list field per message into
    dcount / ucount (N, fields). Filling: scalars (N, fields) and list values at doff / uoff
    (N, fields): each message's first entry of each field in the flat value arrays. Arrays are
    by message, then field, so one message's writes stay together in memory. False when some
    message needs the reference decoder."""
    n = starts.shape[0]
    top = kind.shape[0]
    nd = dcount.shape[1]
    nu = ucount.shape[1]
    dcur = np.zeros(nd, np.int64)
    ucur = np.zeros(nu, np.int64)
    for m in range(n):
        p = starts[m]
        e = ends[m]
        if fill:
            for i in range(nd):
                dcur[i] = doff[m, i]
            for i in range(nu):
                ucur[i] = uoff[m, i]
        while p < e:
            tag, p = _varint(buf, p, e)
            if p < 0:
                return False
            f = tag >> 3
            wt = tag & 7
            if f == 0 or tag > 0xFFFFFFFF or tag < 0:
                return False  # field 0, or a tag beyond 32 bits: the runtime's to judge
            k = kind[f] if f < top else SKIP
            s = slot[f] if f < top else 0
            if wt == 0:
                v, q = _varint(buf, p, e)
                if q < 0:
                    return False
                if k == VARINT:
                    if fill:
                        vint[m, s] = np.uint32(v & 0xFFFFFFFF)
                elif k == ULIST:  # one unpacked entry: a run of one varint
                    if not _uint_run(buf, p, q, fill, uvals, ucur, ucount, m, s):
                        return False
                elif k != SKIP:
                    return False
                p = q
            elif wt == 1:
                if p + 8 > e:
                    return False
                if k in (F64, FIX64):
                    if fill:
                        bits = buf[p : p + 8].view(np.uint64)[0]  # little-endian bytes
                        if k == F64:
                            dscal[m, s] = bits
                        else:
                            fix64[m, s] = bits
                elif k == DLIST:
                    if fill:
                        dvals[dcur[s]] = buf[p : p + 8].view(np.uint64)[0]
                        dcur[s] += 1
                    else:
                        dcount[m, s] += 1
                elif k != SKIP:
                    return False
                p += 8
            elif wt == 5:
                if p + 4 > e:
                    return False
                if k == FIX32:
                    if fill:
                        fix32[m, s] = np.uint32(
                            buf[p]
                            | (np.uint32(buf[p + 1]) << 8)
                            | (np.uint32(buf[p + 2]) << 16)
                            | (np.uint32(buf[p + 3]) << 24)
                        )
                elif k != SKIP:
                    return False
                p += 4
            elif wt == 2:
                ln, q = _varint(buf, p, e)
                if q < 0 or ln < 0 or ln > MAX_LENGTH or q + ln > e:
                    return False
                stop = q + ln
                if k == DLIST:
                    if ln & 7:
                        return False
                    if fill:
                        src = buf[q:stop].view(np.uint64)  # the doubles' bits, little endian
                        c = dcur[s]
                        for t in range(ln >> 3):
                            dvals[c + t] = src[t]
                        dcur[s] = c + (ln >> 3)
                    else:
                        dcount[m, s] += ln >> 3
                elif k == ULIST:
                    if not _uint_run(buf, q, stop, fill, uvals, ucur, ucount, m, s):
                        return False
                elif k != SKIP:
                    return False
                p = stop
            else:  # groups (3, 4) and the wire types protobuf does not define
                return False
    return True


def decode_compiled(buf: U8, starts: I64, ends: I64) -> Columns | None:
    """Decode the messages ``buf[starts[i]:ends[i]]`` (uint8 ``buf``); None if some message needs
    the reference decoder."""
    n = len(starts)
    if n == 0:
        return empty_columns()
    starts = np.ascontiguousarray(starts, np.int64)
    ends = np.ascontiguousarray(ends, np.int64)
    nd, nu = len(DOUBLE_LISTS), len(UINT_LISTS)
    dcount = np.zeros((n, nd), np.int64)
    ucount = np.zeros((n, nu), np.int64)
    dscal = np.zeros((n, len(DOUBLE_SCALARS)), np.uint64)
    fix64 = np.zeros((n, len(FIXED64_SCALARS)), np.uint64)
    fix32 = np.zeros((n, len(FIXED32_SCALARS)), np.uint32)
    vint = np.zeros((n, len(VARINT_SCALARS)), np.uint32)
    none64 = np.zeros(0, np.uint64)
    none32 = np.zeros(0, np.uint32)
    args = (buf, starts, ends, KIND, SLOT)
    scalars = (dscal, fix64, fix32, vint)
    if not _parse(*args, False, dcount, ucount, *scalars, dcount, none64, ucount, none32):
        return None
    # per field, its offsets (N + 1, relative to its region) and its region of the flat values
    doffs, dbase = _offsets(dcount)
    uoffs, ubase = _offsets(ucount)
    dstart = doffs[:-1] + dbase
    ustart = uoffs[:-1] + ubase
    dvals = np.empty(int(dbase[-1] + doffs[-1, -1]), np.uint64)
    uvals = np.empty(int(ubase[-1] + uoffs[-1, -1]), np.uint32)
    if not _parse(*args, True, dcount, ucount, *scalars, dstart, dvals, ustart, uvals):
        return None
    out = Columns(n)
    for i, name in enumerate(DOUBLE_SCALARS.values()):
        out.scalars[name] = np.ascontiguousarray(dscal[:, i]).view(np.float64)
    for i, name in enumerate(FIXED64_SCALARS.values()):
        out.scalars[name] = np.ascontiguousarray(fix64[:, i])
    for i, name in enumerate(FIXED32_SCALARS.values()):
        out.scalars[name] = np.ascontiguousarray(fix32[:, i])
    for i, name in enumerate(VARINT_SCALARS.values()):
        out.scalars[name] = np.ascontiguousarray(vint[:, i]).view(np.int32)
    dv = dvals.view(np.float64)
    for i, name in enumerate(DOUBLE_LISTS.values()):
        b = int(dbase[i])
        out.lists[name] = (doffs[:, i].copy(), dv[b : b + int(doffs[-1, i])])
    for i, name in enumerate(UINT_LISTS.values()):
        b = int(ubase[i])
        out.lists[name] = (uoffs[:, i].copy(), uvals[b : b + int(uoffs[-1, i])])
    return out


def _offsets(counts: I64) -> tuple[I64, I64]:
    """(offsets (N + 1, fields) of each field's entries, each field's start in the flat values)."""
    offs = np.zeros((counts.shape[0] + 1, counts.shape[1]), np.int64)
    np.cumsum(counts, axis=0, out=offs[1:])
    base = np.zeros(counts.shape[1], np.int64)
    np.cumsum(offs[-1, :-1], out=base[1:])
    return offs, base
