"""Columnar decoding of many ``birm.Cycle`` messages at once.

``decode_fast`` is the compiled wire-format parser of birm_logs/format/cycle_kernel.py; when it
cannot answer (a group, a known field with an unexpected wire type, a malformed message) it
returns None and the caller decodes that batch with ``decode_reference`` (the protobuf runtime),
which is also the test oracle.

Both return ``Columns``: scalar fields as arrays of length N, repeated fields as
(offsets[N + 1], values).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from birm_logs.format.columns import (
    DOUBLE_LISTS,
    DOUBLE_SCALARS,
    FIXED32_SCALARS,
    UINT_LISTS,
    VARINT_SCALARS,
    Columns,
    empty_columns,
)
from birm_logs.format.cycle_kernel import decode_compiled
from birm_logs.format.proto import cycle_pb2

I64 = NDArray[np.int64]

PAD = 16
"""Zero bytes a caller may leave after the data (the compiled parser never reads past a
message's end, so none are needed)."""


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


def decode_fast(buf: np.ndarray, starts: I64, ends: I64) -> Columns | None:
    """Decode the messages ``buf[starts[i]:ends[i]]`` of the uint8 array ``buf``; None if some
    message needs the reference decoder."""
    return decode_compiled(buf, starts, ends)
