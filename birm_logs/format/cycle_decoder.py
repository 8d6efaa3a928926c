"""Columnar decoding of many ``birm.Cycle`` messages at once.

``decode_fast`` is a protobuf wire-format parser vectorized over messages with numpy: it walks
the tags of all messages in lock-step (one step per field occurrence), then gathers each
field's values for every message with one fancy-indexing operation. It handles any valid
encoding of the schema (packed or unpacked repeated fields, any field order, repeated
occurrences, unknown fields); whatever it does not handle (groups, a known field with an
unexpected wire type, a malformed message) makes it return None, and the caller decodes that
batch with ``decode_reference`` (the protobuf runtime), which is also the test oracle.

Fast path: the birm writer puts every scalar and fixed-size array first (see cycle.proto).
The layout of that prefix is read from the first message of a batch; every message is checked
byte for byte against it on its structural bytes (tags, lengths, varint continuation bits),
so a match proves the same parse. The prefix is then sliced out of a (N, prefix) byte matrix
and only the variable-length tail goes through the lock-step walk.

Both return ``Columns``: scalar fields as arrays of length N, repeated fields as
(offsets[N + 1], values).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import as_strided, sliding_window_view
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
from birm_logs.format.proto import cycle_pb2

I64 = NDArray[np.int64]

PAD = 16  # zero bytes after the data so that bounded over-reads stay in the buffer


# --------------------------------------------------------------------------------------------
# reference decoder (the protobuf runtime)
def decode_reference(payloads: list[bytes]) -> Columns:
    """Decode with ``cycle_pb2`` (raises google.protobuf.message.DecodeError if malformed)."""
    n = len(payloads)
    c = empty_columns()
    c.n = n
    msgs = [cycle_pb2.Cycle.FromString(p) for p in payloads]
    for name in DOUBLE_SCALARS.values():
        c.scalars[name] = np.array([getattr(m, name) for m in msgs], dtype=np.float64)
    c.scalars["index"] = np.array([m.index for m in msgs], dtype=np.uint64)  # fixed64
    for name in FIXED32_SCALARS.values():
        c.scalars[name] = np.array([getattr(m, name) for m in msgs], dtype=np.uint32)
    for name in VARINT_SCALARS.values():
        c.scalars[name] = np.array([getattr(m, name) for m in msgs], dtype=np.int32)
    for names, dtype in ((DOUBLE_LISTS, np.float64), (UINT_LISTS, np.uint32)):
        for name in names.values():
            seqs = [getattr(m, name) for m in msgs]
            counts = np.array([len(s) for s in seqs], dtype=np.int64)
            offsets = np.zeros(n + 1, np.int64)
            np.cumsum(counts, out=offsets[1:])
            values = np.fromiter((v for s in seqs for v in s), dtype=dtype, count=int(offsets[-1]))
            c.lists[name] = (offsets, values)
    return c


# --------------------------------------------------------------------------------------------
# vectorized decoder
class _Malformed(Exception):
    pass


WIRE = {
    1: 1,
    2: 1,
    3: 2,
    4: 2,
    5: 2,
    6: 2,
    7: 2,
    8: 2,
    9: 2,
    10: 2,
    11: 2,
    12: 2,
    13: 2,
    14: 2,
    15: 2,
    16: 2,
    17: 2,
    18: 5,
    19: 1,
    20: 1,
    21: 0,
    22: 1,
    23: 2,
    24: 1,
    25: 2,
    26: 5,
    27: 0,
}
"""Wire type of each field in the canonical (packed) encoding."""
PREFIX_FIELDS = (
    frozenset(DOUBLE_SCALARS)
    | frozenset(FIXED64_SCALARS)
    | frozenset(FIXED32_SCALARS)
    | frozenset(VARINT_SCALARS)
    | frozenset({3, 4, 5, 6, 7, 8, 9, 10, 11, 23, 25})
)
MAX_FIELD = max(WIRE)


def _varint(buf: np.ndarray, pos: I64) -> tuple[np.ndarray, I64]:
    """Varints at ``pos`` (uint64 values, byte lengths)."""
    b = buf[pos]
    val = (b & 0x7F).astype(np.uint64)
    n = np.ones(pos.shape, np.int64)
    more = np.flatnonzero(b & 0x80)
    k = 1
    while more.size:
        if k == 10:
            raise _Malformed
        bb = buf[pos[more] + k]
        val[more] |= (bb & 0x7F).astype(np.uint64) << np.uint64(7 * k)
        n[more] += 1
        more = more[(bb & 0x80) != 0]
        k += 1
    return val, n


def decode_fast(buf: np.ndarray, starts: I64, ends: I64) -> Columns | None:
    """Decode the messages ``buf[starts[i]:ends[i]]``; ``buf`` is uint8 with PAD zero bytes
    after the last message. None if some message needs the reference decoder."""
    from birm_logs.format.cycle_kernel import decode_compiled

    return decode_compiled(buf, starts, ends)
    try:
        n = len(starts)
        if n == 0:
            return empty_columns()
        tpl = _template(buf, int(starts[0]), int(ends[0]))
        if tpl is not None:
            got = _decode_prefixed(buf, starts, ends, tpl)
            if got is not None:
                return got
        return _assemble(n, buf, _walk(buf, starts, ends, np.arange(n)))
    except _Malformed:
        return None


@dataclass
class _Template:
    length: int
    fields: list[tuple[int, int, int]]  # (field, value offset, value length) in the prefix
    check_pos: I64
    check_val: np.ndarray
    check_mask: np.ndarray


def _py_varint(buf: np.ndarray, p: int, end: int) -> tuple[int, int]:
    v = 0
    for k in range(10):
        if p + k >= end:
            break
        b = int(buf[p + k])
        v |= (b & 0x7F) << (7 * k)
        if b < 0x80:
            return v, k + 1
    raise _Malformed


def _template(buf: np.ndarray, start: int, end: int) -> _Template | None:
    p = start
    fields: list[tuple[int, int, int]] = []
    pos: list[int] = []
    val: list[int] = []
    mask: list[int] = []
    seen: set[int] = set()
    while p < end:
        tag, tn = _py_varint(buf, p, end)
        f, wt = tag >> 3, tag & 7
        if f not in PREFIX_FIELDS or f in seen or WIRE[f] != wt:
            break
        seen.add(f)
        for k in range(tn):
            pos.append(p + k - start)
            val.append(int(buf[p + k]))
            mask.append(0xFF)
        q = p + tn
        if wt == 2:
            ln, lnn = _py_varint(buf, q, end)
            for k in range(lnn):
                pos.append(q + k - start)
                val.append(int(buf[q + k]))
                mask.append(0xFF)
            q += lnn
        elif wt == 0:
            _, ln = _py_varint(buf, q, end)
            for k in range(ln):
                pos.append(q + k - start)
                val.append(int(buf[q + k]) & 0x80)
                mask.append(0x80)
        else:
            ln = 8 if wt == 1 else 4
        if q + ln > end:
            break
        fields.append((f, q - start, ln))
        p = q + ln
    if not fields:
        return None
    return _Template(
        p - start,
        fields,
        np.array(pos, np.int64),
        np.array(val, np.uint8),
        np.array(mask, np.uint8),
    )


def _decode_prefixed(buf: np.ndarray, starts: I64, ends: I64, tpl: _Template) -> Columns | None:
    n = len(starts)
    L = tpl.length
    if ((ends - starts) < L).any():
        return None
    P = sliding_window_view(buf, L)[starts]  # row copies, no (N, L) index matrix
    if not ((P[:, tpl.check_pos] & tpl.check_mask) == tpl.check_val).all():
        return None
    tail = starts + L
    occ = _walk(buf, tail, ends, np.arange(n))
    if np.isin(occ[1], [f for f, _, _ in tpl.fields]).any():
        return None  # a prefix field occurs again in the tail: use the general path
    out = _assemble(n, buf, occ)
    for f, off, ln in tpl.fields:
        raw = np.ascontiguousarray(P[:, off : off + ln])
        if f in DOUBLE_SCALARS:
            out.scalars[DOUBLE_SCALARS[f]] = raw.view("<f8")[:, 0].astype(np.float64)
        elif f in FIXED64_SCALARS:
            out.scalars[FIXED64_SCALARS[f]] = raw.view("<u8")[:, 0].astype(np.uint64)
        elif f in FIXED32_SCALARS:
            out.scalars[FIXED32_SCALARS[f]] = raw.view("<u4")[:, 0].astype(np.uint32)
        elif f in VARINT_SCALARS:
            v = np.zeros(n, np.uint64)
            for k in range(ln):
                v |= (raw[:, k] & 0x7F).astype(np.uint64) << np.uint64(7 * k)
            out.scalars[VARINT_SCALARS[f]] = (
                (v & np.uint64(0xFFFFFFFF)).astype(np.uint32).view(np.int32)
            )
        else:
            if ln % 8:
                raise _Malformed
            c = ln // 8
            out.lists[DOUBLE_LISTS[f]] = (
                np.arange(n + 1, dtype=np.int64) * c,
                raw.view("<f8").astype(np.float64).reshape(n * c),
            )
    return out


Occ = tuple[I64, I64, I64, I64, I64]


def _walk(buf: np.ndarray, starts: I64, ends: I64, ids: I64) -> Occ:
    """Every field occurrence of the messages ``[starts, ends)``: (message id, field, wire
    type, value offset — or the value for varints —, value length), sorted by message and
    then by position."""
    msg_l, fno_l, wt_l, off_l, len_l = [], [], [], [], []
    act = np.flatnonzero(ends > starts)
    pos = starts.copy()
    while act.size:
        p = pos[act]
        tag, tn = _varint(buf, p)
        wt = (tag & np.uint64(7)).astype(np.int64)
        fno = (tag >> np.uint64(3)).astype(np.int64)
        p = p + tn
        off = p
        ln = np.empty(act.size, np.int64)
        m0 = wt == 0
        m1 = wt == 1
        m2 = wt == 2
        m5 = wt == 5
        if not (m0 | m1 | m2 | m5).all() or (fno == 0).any():
            raise _Malformed  # groups, invalid wire type or field 0
        o = off.copy()
        if m0.any():
            i0 = np.flatnonzero(m0)
            v, vn = _varint(buf, p[i0])
            ln[i0] = vn
            o[i0] = v.view(np.int64)  # a varint's "offset" slot carries its value
        ln[m1] = 8
        ln[m5] = 4
        if m2.any():
            i2 = np.flatnonzero(m2)
            v, vn = _varint(buf, p[i2])
            if (v > np.uint64(1 << 40)).any():
                raise _Malformed
            off[i2] = p[i2] + vn
            o[i2] = off[i2]
            ln[i2] = v.astype(np.int64)
        nxt = off + ln
        nxt[m0] = p[m0] + ln[m0]
        e = ends[act]
        if (nxt > e).any():
            raise _Malformed
        msg_l.append(ids[act])
        fno_l.append(fno)
        wt_l.append(wt)
        off_l.append(o)
        len_l.append(ln)
        pos[act] = nxt
        act = act[nxt < e]
    if not msg_l:
        z = np.zeros(0, np.int64)
        return z, z, z, z, z
    M = np.concatenate(msg_l)
    order = np.argsort(M, kind="stable")
    return (
        M[order],
        np.concatenate(fno_l)[order],
        np.concatenate(wt_l)[order],
        np.concatenate(off_l)[order],
        np.concatenate(len_l)[order],
    )


def _assemble(n: int, buf: np.ndarray, occ: Occ) -> Columns:
    M, F, W, Off, Ln = occ
    nbytes = buf.shape[0] - 8
    f64 = np.frombuffer(buf.data, dtype="<f8", count=nbytes // 8)
    f64v = as_strided(f64, shape=(8, nbytes // 8 - 1), strides=(1, 8), writeable=False)

    def gather(byte_offsets: I64) -> np.ndarray:
        return f64v[byte_offsets & 7, byte_offsets >> 3]

    out = empty_columns()
    out.n = n
    for name in DOUBLE_SCALARS.values():
        out.scalars[name] = np.zeros(n)
    out.scalars["index"] = np.zeros(n, np.uint64)
    for name in FIXED32_SCALARS.values():
        out.scalars[name] = np.zeros(n, np.uint32)
    for name in VARINT_SCALARS.values():
        out.scalars[name] = np.zeros(n, np.int32)
    for name in DOUBLE_LISTS.values():
        out.lists[name] = (np.zeros(n + 1, np.int64), np.zeros(0))
    for name in UINT_LISTS.values():
        out.lists[name] = (np.zeros(n + 1, np.int64), np.zeros(0, np.uint32))
    if M.size == 0:
        return out
    by_field = np.argsort(F, kind="stable")
    bounds = np.searchsorted(F[by_field], np.arange(MAX_FIELD + 2))
    for f in range(1, MAX_FIELD + 1):
        sel = by_field[bounds[f] : bounds[f + 1]]
        if sel.size == 0:
            continue
        w = W[sel]
        if f in DOUBLE_SCALARS or f in FIXED64_SCALARS:
            if (w != 1).any():
                raise _Malformed
            vals = gather(Off[sel])
            if f in DOUBLE_SCALARS:
                out.scalars[DOUBLE_SCALARS[f]][M[sel]] = vals  # repeated: the last one wins
            else:
                out.scalars["index"][M[sel]] = vals.view(np.uint64)
        elif f in FIXED32_SCALARS:
            if (w != 5).any():
                raise _Malformed
            o = Off[sel]
            raw = buf[o[:, None] + np.arange(4, dtype=np.int64)]
            out.scalars[FIXED32_SCALARS[f]][M[sel]] = np.ascontiguousarray(raw).view("<u4")[:, 0]
        elif f in VARINT_SCALARS:
            if (w != 0).any():
                raise _Malformed
            u = Off[sel].view(np.uint64)
            out.scalars[VARINT_SCALARS[f]][M[sel]] = (
                (u & np.uint64(0xFFFFFFFF)).astype(np.uint32).view(np.int32)
            )
        elif f in DOUBLE_LISTS:
            out.lists[DOUBLE_LISTS[f]] = _double_list(n, buf, M[sel], w, Off[sel], Ln[sel], gather)
        elif f in UINT_LISTS:
            out.lists[UINT_LISTS[f]] = _uint_list(n, buf, M[sel], w, Off[sel], Ln[sel])
    return out


def _double_list(
    n: int, buf: np.ndarray, m: I64, w: I64, o: I64, ln: I64, gather: Callable[[I64], np.ndarray]
) -> tuple[I64, np.ndarray]:
    offsets = np.zeros(n + 1, np.int64)
    if m.size == 0:
        return offsets, np.zeros(0)
    counts = np.where(w == 2, ln >> 3, 1)
    if ((w != 2) & (w != 1)).any() or ((w == 2) & (ln & 7 != 0)).any():
        raise _Malformed
    per_msg = np.bincount(m, weights=counts, minlength=n).astype(np.int64)
    np.cumsum(per_msg, out=offsets[1:])
    total = int(offsets[-1])
    if m.size == n and (w == 2).all() and (counts == counts[0]).all() and counts[0] > 0:
        # one packed occurrence per message (m is sorted, so m == arange(n)), equal lengths:
        # copy the byte rows and view them as doubles
        c = int(counts[0])
        rows = sliding_window_view(buf, 8 * c)[o]
        return offsets, rows.view("<f8").astype(np.float64).reshape(total)
    starts = np.zeros(m.size, np.int64)
    np.cumsum(counts[:-1], out=starts[1:])
    idx = np.repeat(o - 8 * starts, counts) + 8 * np.arange(total, dtype=np.int64)
    return offsets, gather(idx)


def _uint_list(n: int, buf: np.ndarray, m: I64, w: I64, o: I64, ln: I64) -> tuple[I64, np.ndarray]:
    offsets = np.zeros(n + 1, np.int64)
    if m.size == 0:
        return offsets, np.zeros(0, np.uint32)
    if ((w != 2) & (w != 0)).any():
        raise _Malformed
    packed = w == 2
    # each occurrence contributes a run of varints: its bytes (packed) or its value (varint)
    occ_counts = np.ones(m.size, np.int64)
    pk = np.flatnonzero(packed)
    vals = np.zeros(0, np.uint64)
    if pk.size:
        blen = ln[pk]
        total = int(blen.sum())
        bstart = np.zeros(pk.size, np.int64)
        np.cumsum(blen[:-1], out=bstart[1:])
        if total:
            bidx = np.repeat(o[pk] - bstart, blen) + np.arange(total, dtype=np.int64)
            b = buf[bidx]
            term = (b & 0x80) == 0
            nonempty = blen > 0
            if not term[(bstart + blen - 1)[nonempty]].all():
                raise _Malformed  # a varint runs past the end of its packed field
            t_idx = np.flatnonzero(term)
            vstart = np.empty_like(t_idx)
            vstart[0] = 0
            vstart[1:] = t_idx[:-1] + 1
            width = t_idx - vstart + 1
            if (width > 10).any():
                raise _Malformed
            if (width == 1).all():
                vals = b.astype(np.uint64)
            else:
                shift = (np.arange(total, dtype=np.int64) - np.repeat(vstart, width)) * 7
                contrib = (b & 0x7F).astype(np.uint64) << shift.astype(np.uint64)
                vals = np.add.reduceat(contrib, vstart)
            occ_counts[pk] = np.bincount(
                np.searchsorted(bstart, t_idx, side="right") - 1, minlength=pk.size
            )
        else:
            occ_counts[pk] = 0
    if pk.size == m.size:
        allvals = vals
    else:  # interleave unpacked values with the packed runs, in occurrence order
        first = np.zeros(m.size, np.int64)
        np.cumsum(occ_counts[:-1], out=first[1:])
        allvals = np.empty(int(occ_counts.sum()), np.uint64)
        up = np.flatnonzero(~packed)
        allvals[first[up]] = o[up].view(np.uint64)
        if vals.size:
            within = np.arange(vals.size) - np.repeat(
                np.cumsum(occ_counts[pk]) - occ_counts[pk], occ_counts[pk]
            )
            allvals[np.repeat(first[pk], occ_counts[pk]) + within] = vals
    per_msg = np.bincount(m, weights=occ_counts, minlength=n).astype(np.int64)
    np.cumsum(per_msg, out=offsets[1:])
    return offsets, (allvals & np.uint64(0xFFFFFFFF)).astype(np.uint32)
