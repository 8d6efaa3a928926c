"""The name-list columns of the cycles table (``distance_points``, ``distance_obstacles``:
``list<string>``'s string values) from the cycles' indexes into the log's name table.

Why not Arrow's ``take`` of the name table: it handles each index as a general string copy
(~6 ns an entry, 0.6 ms a column of a 6000-cycle Bridge-I log); the names are a handful of short
strings, and two compiled passes (the offsets, then the bytes) give the same array in about
half the time. The array is the one ``take`` gives: int32 offsets from 0, the names' UTF-8
bytes back to back, no nulls (its Arrow IPC bytes are the same).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from planner.jit import njit

I64 = NDArray[np.int64]
U8 = NDArray[np.uint8]
U32 = NDArray[np.uint32]
I32 = NDArray[np.int32]
MAX_BYTES = 2**31 - 1
"""More bytes than int32 offsets count: Arrow's ``take`` decides (as it always did)."""


@njit
def _offsets(ids: U32, lengths: I64, offsets: I32) -> int:
    """``offsets[k + 1]``: the bytes of the names of ids[0..k] (wrapped past int32: the caller
    then does not use them); the total (every id is known to index ``lengths``)."""
    at = 0
    offsets[0] = 0
    for k in range(ids.shape[0]):
        at += lengths[np.uint64(ids[k])]
        offsets[k + 1] = np.int32(at & 0xFFFFFFFF)
    return at


@njit
def _gather(ids: U32, starts: I64, offsets: I32, table: U8, data: U8) -> None:
    """The names of ``ids`` back to back into ``data`` where `_offsets` put them (name i:
    ``table[starts[i]:]``)."""
    for k in range(ids.shape[0]):
        s = starts[np.uint64(ids[k])]
        a = np.int64(offsets[k])
        for t in range(np.int64(offsets[k + 1]) - a):
            data[np.uint64(a + t)] = table[np.uint64(s + t)]


def names_array(ids: np.ndarray, table: list[str]) -> pa.Array:
    """The strings ``table[ids[k]]`` as an Arrow string array (every id indexes ``table``)."""
    if ids.dtype != np.uint32 or not table:
        return pa.array(table, pa.string()).take(pa.array(ids))
    encoded = [name.encode("utf-8") for name in table]
    lengths = np.array([len(b) for b in encoded], np.int64)
    starts = np.zeros(len(encoded), np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    ids = np.ascontiguousarray(ids)
    # Arrow's buffers (its allocator keeps freed pages mapped: a read after a read does not
    # fault fresh ones in, as numpy's ~1 MB arrays did, ~1 ms a column at load)
    offsets_buffer = pa.allocate_buffer(4 * (ids.size + 1))
    offsets = np.frombuffer(offsets_buffer, np.int32)
    total = _offsets(ids, lengths, offsets)
    if total > MAX_BYTES:
        return pa.array(table, pa.string()).take(pa.array(ids))
    data_buffer = pa.allocate_buffer(total)
    data = np.frombuffer(data_buffer, np.uint8)
    _gather(ids, starts, offsets, np.frombuffer(b"".join(encoded), np.uint8), data)
    return pa.Array.from_buffers(pa.string(), ids.size, [None, offsets_buffer, data_buffer])
