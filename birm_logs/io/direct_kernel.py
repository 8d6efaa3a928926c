"""A one-pass compiled parser of ``birm.Cycle`` messages straight into a whole log's table
columns (birm_logs/io/direct_columns.py builds the table from them).

Why: the general parser (birm_logs/format/cycle_kernel.py) reads a chunk twice (counting the
entries of every repeated field, then filling columns sized by the counts) into per-chunk
arrays by message, which are then joined and transposed into one array per table column: about
four touches of every value. Here every value is written once, where its table column keeps
it: a vector field of known width (q … upper, x …, base_pose, plan_velocity) entry i of cycle k
at column i, row k; a variable list (a_rows, b, distances and the three index lists) appended to
its own value array with its offsets; scalars into their columns.

What it reads is what the general parser reads (any field order, packed or unpacked, repeated
occurrences, unknown fields skipped), with the same refusals (a group, a known field with a
wire type the schema does not give it, a malformed message: NEEDS_GENERAL, and the caller reads
the log with the general path, which decides as before). A vector field of another width than
the table's is counted in ``mismatch`` (not written past its width): the caller then takes the
general path too, which pads such a column with nulls.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from birm_logs.format.cycle_kernel import MAX_LENGTH
from planner.jit import njit, njit_inline

I64 = NDArray[np.int64]
U8 = NDArray[np.uint8]
U32 = NDArray[np.uint32]
U64 = NDArray[np.uint64]

SKIP, F64, FIX64, FIX32, VARINT, FIXED_LIST, DOUBLE_LIST, UINT_LIST = range(8)
OK, NEEDS_GENERAL, FULL = range(3)
"""Results: done; a message only the general path may judge; a variable list outgrew its
value array (``cursors`` say how many entries it needs; the caller grows it and runs the
chunk again from the cursors it had)."""


# Indexes are made unsigned where the buffer is read: numba wraps a signed index that may be
# negative (a compare and a select per access), which keeps LLVM from joining a double's eight
# byte loads into one load (measured: 4.5 ns a double signed, 0.5 unsigned).


@njit_inline
def _u64(buf: U8, p: int) -> np.uint64:
    """The 8 bytes at ``buf[p]`` (p ≥ 0) as a little-endian uint64 (a double's bits)."""
    q = np.uint64(p)
    v = np.uint64(0)
    for i in range(8):
        v |= np.uint64(buf[q + np.uint64(i)]) << np.uint64(8 * i)
    return v


@njit_inline
def _u32(buf: U8, p: int) -> np.uint32:
    """The 4 bytes at ``buf[p]`` (p ≥ 0) as a little-endian uint32."""
    q = np.uint64(p)
    v = np.uint32(0)
    for i in range(4):
        v |= np.uint32(buf[q + np.uint64(i)]) << np.uint32(8 * i)
    return v


@njit_inline
def _varint(buf: U8, p: int, end: int) -> tuple[int, int]:
    """birm_logs.format.cycle_kernel._varint with unsigned reads: (value as uint64 bits in an
    int64, next position); next = -1 when malformed."""
    if p < end:
        b0 = buf[np.uint64(p)]
        if b0 < 0x80:  # tags and small values: one byte
            return int(b0), p + 1
    v = np.uint64(0)
    for k in range(10):
        if p + k >= end:
            return 0, -1
        b = buf[np.uint64(p + k)]
        v |= np.uint64(b & 0x7F) << np.uint64(7 * k)
        if b < 0x80:
            return int(np.int64(v)), p + k + 1
    return 0, -1


@njit_inline
def _head(buf: U8, p: int, end: int) -> tuple[int, int, np.uint8]:
    """(tag, position after it, the byte there or 128 past the message) of the field at ``p``
    (p < end); position -1 when the tag is malformed. Why: the three bytes are loaded at once,
    not each after the one before it is decoded (a field of a cycle took ~10 ns, measured: the
    walk from field to field is a chain of dependent loads and branches)."""
    b0 = buf[np.uint64(p)]
    b1 = buf[np.uint64(p + 1)] if p + 1 < end else np.uint8(0x80)
    if b0 < 0x80:
        return int(b0), p + 1, b1
    b2 = buf[np.uint64(p + 2)] if p + 2 < end else np.uint8(0x80)
    if b1 < 0x80:
        return int(b0 & 0x7F) | (int(b1) << 7), p + 2, b2
    tag, q = _varint(buf, p, end)
    return tag, q, buf[np.uint64(q)] if 0 <= q < end else np.uint8(0x80)


BLOCK = 64
"""Cycles staged row by row before their values go to their columns: ~50 columns written a
value at a time each (a cache-line fill from memory for every 8 rows of each) cost ~15 ns a
value; a block's values written out a column at a time, ~1 ns."""


@njit_inline
def _flush(stage: U64, stage32: U32, rows: int, row: int, cap: int, cols: U64, cols32: U32) -> None:
    """Staged rows 0..rows-1 to rows row..row+rows-1 of the columns."""
    for j in range(stage.shape[1]):
        at = j * cap + row
        for i in range(rows):
            cols[np.uint64(at + i)] = stage[i, j]
    for j in range(stage32.shape[1]):
        at = j * cap + row
        for i in range(rows):
            cols32[np.uint64(at + i)] = stage32[i, j]


@njit
def parse_into(
    buf: U8,
    starts: I64,
    ends: I64,
    row0: int,
    kind: I64,
    slot: I64,
    widths: I64,
    base: I64,
    cap: int,
    cols: U64,
    cols32: U32,
    mismatch: I64,
    dvals: tuple[U64, ...],
    uvals: tuple[U32, ...],
    room: I64,
    offsets: NDArray[np.int32],
    cursors: I64,
) -> int:
    """The messages ``buf[starts[m]:ends[m]]`` as rows ``row0 + m`` of the columns (each
    ``cap`` rows long, one after the other): ``cols`` holds the double scalars, then the fixed64
    ones, then vector field s's entry i at column ``base[s] + i``; ``cols32`` the fixed32 then
    the varint scalars. Variable list s (the double ones, then the uint ones: its slot) has the
    array ``dvals[s]`` (``uvals[s - len(dvals)]``) of ``room[s]`` entries, written
    from entry ``cursors[s]`` on, its end after row r to ``offsets[s, r + 1]``.
    ``mismatch[s]``: rows whose vector field s has another width; ``mismatch[len(widths) + s]``:
    of them, rows without it. ``kind`` / ``slot`` of a scalar field: its column."""
    nfix = widths.shape[0]
    top = kind.shape[0]
    nd = len(dvals)
    count = np.zeros(nfix, np.int64)
    n64 = cols.shape[0] // cap
    n32 = cols32.shape[0] // cap
    scalars = base[0] if nfix else n64
    stage = np.empty((BLOCK, n64), np.uint64)
    stage32 = np.empty((BLOCK, n32), np.uint32)
    n = starts.shape[0]
    for m in range(n):
        p = starts[m]
        e = ends[m]
        i = m % BLOCK
        row = row0 + m
        for s in range(nfix):
            count[s] = 0
        for j in range(scalars):  # a scalar a message leaves out is its default, 0
            stage[i, j] = 0
        for j in range(n32):
            stage32[i, j] = 0
        while p < e:
            # the tag (fields 1-15: one byte, 16-2047: two) and the byte after it read at once:
            # a value or length below 128 is that byte (see _head)
            tag, p, nxt = _head(buf, p, e)
            if p < 0:
                return NEEDS_GENERAL
            f = tag >> 3
            wt = tag & 7
            if f == 0 or tag > 0xFFFFFFFF or tag < 0:
                return NEEDS_GENERAL
            k = kind[np.uint64(f)] if f < top else SKIP
            s = slot[np.uint64(f)] if f < top else 0
            if wt == 0:
                if nxt < 0x80:
                    v, q = int(nxt), p + 1
                else:
                    v, q = _varint(buf, p, e)
                    if q < 0:
                        return NEEDS_GENERAL
                if k == VARINT:
                    stage32[i, s] = np.uint32(v & 0xFFFFFFFF)
                elif k == UINT_LIST:  # one unpacked entry
                    c = cursors[s]
                    if c < room[s]:
                        uvals[s - nd][np.uint64(c)] = np.uint32(v & 0xFFFFFFFF)
                    cursors[s] = c + 1
                elif k != SKIP:
                    return NEEDS_GENERAL
                p = q
            elif wt == 1:
                if p + 8 > e:
                    return NEEDS_GENERAL
                if k in (F64, FIX64):
                    stage[i, s] = _u64(buf, p)
                elif k == FIXED_LIST:  # one unpacked entry
                    c = count[s]
                    if c < widths[s]:
                        stage[i, base[s] + c] = _u64(buf, p)
                    count[s] = c + 1
                elif k == DOUBLE_LIST:
                    c = cursors[s]
                    if c < room[s]:
                        dvals[s][np.uint64(c)] = _u64(buf, p)
                    cursors[s] = c + 1
                elif k != SKIP:
                    return NEEDS_GENERAL
                p += 8
            elif wt == 5:
                if p + 4 > e:
                    return NEEDS_GENERAL
                if k == FIX32:
                    stage32[i, s] = _u32(buf, p)
                elif k != SKIP:
                    return NEEDS_GENERAL
                p += 4
            elif wt == 2:
                if nxt < 0x80:
                    ln, q = int(nxt), p + 1
                else:
                    ln, q = _varint(buf, p, e)
                if q < 0 or ln < 0 or ln > MAX_LENGTH or q + ln > e:
                    return NEEDS_GENERAL
                stop = q + ln
                if k in (FIXED_LIST, DOUBLE_LIST):
                    if ln & 7:
                        return NEEDS_GENERAL
                    n_new = ln >> 3
                    if k == FIXED_LIST:
                        c = count[s]
                        b = base[s]
                        for t in range(min(n_new, widths[s] - c)):
                            stage[i, np.uint64(b + c + t)] = _u64(buf, q + 8 * t)
                        count[s] = c + n_new
                    else:
                        c = cursors[s]
                        if c + n_new <= room[s]:
                            into = dvals[s]
                            for t in range(n_new):
                                into[np.uint64(c + t)] = _u64(buf, q + 8 * t)
                        cursors[s] = c + n_new
                elif k == UINT_LIST:
                    r = q
                    c = cursors[s]
                    into32 = uvals[s - nd]
                    high = np.uint8(0)
                    for t in range(ln):  # every index below 128 (one byte each): copied as is
                        high |= buf[np.uint64(q + t)]
                    if high < 0x80:
                        if c + ln <= room[s]:
                            for t in range(ln):
                                into32[np.uint64(c + t)] = np.uint32(buf[np.uint64(q + t)])
                        c += ln
                        r = stop
                    while r < stop:
                        b0 = buf[np.uint64(r)]
                        if b0 < 0x80:  # an index below 128: one byte
                            v = int(b0)
                            r += 1
                        else:
                            v, r = _varint(buf, r, stop)
                            if r < 0:
                                return NEEDS_GENERAL
                        if c < room[s]:
                            into32[np.uint64(c)] = np.uint32(v & 0xFFFFFFFF)
                        c += 1
                    cursors[s] = c
                elif k != SKIP:
                    return NEEDS_GENERAL
                p = stop
            else:  # groups (3, 4) and the wire types protobuf does not define
                return NEEDS_GENERAL
        for s in range(nfix):
            if count[s] != widths[s]:
                mismatch[s] += 1
                if count[s] == 0:
                    mismatch[nfix + s] += 1
        for s in range(cursors.shape[0]):
            offsets[s, row + 1] = cursors[s]
        if i == BLOCK - 1 or m == n - 1:
            _flush(stage, stage32, i + 1, row - i, cap, cols, cols32)
    for s in range(cursors.shape[0]):
        if cursors[s] > room[s]:
            return FULL
    return OK
