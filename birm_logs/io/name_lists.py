"""The name-list columns of the cycles table (``distance_points``, ``distance_obstacles``:
``list<string>``'s string values) from the cycles' indexes into the log's name table.

Why not Arrow's ``take`` of the name table: it handles each index as a general string copy
(~6 ns an entry, 0.6 ms a column of a 6000-cycle Bridge-I log); the names are a handful of short
strings, and one compiled pass (the offsets and the bytes, a word at a time) gives the same
array in 2.3-2.6 ns an entry (Bridge-I's names, up to 11 bytes; two passes copying a byte at
a time took 3.5-4.1). The array is the one ``take`` gives: int32 offsets from 0, the names'
UTF-8 bytes back to back, no nulls (its Arrow IPC bytes are the same); its data buffer has room
for the longest name at every index (the pages past the names are not written to).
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
"""More bytes than int32 offsets count (room for as many of the longest name as there are
indexes): Arrow's ``take`` decides (as it always did)."""


WORD = 8
"""Bytes copied at a time: a name is copied in whole 8-byte words (an 8-byte load and store,
not a byte at a time), the table and the data with a word of room past their ends; what a word
writes past a name's end is the next name's place, written after it, or the room past the
data's end, which the array does not include."""


@njit
def _names_into(ids: U32, lengths: I64, starts: I64, table: U8, offsets: I32, data: U8) -> int:
    """The names of ``ids`` back to back into ``data`` (room for the longest name per id and a
    word), ``offsets[k + 1]`` the end of the k-th (name i: ``table[starts[i]:]``, a word of
    room past it); their bytes (every id is known to index ``lengths``)."""
    at = np.uint64(0)
    offsets[0] = 0
    for k in range(ids.shape[0]):
        i = np.uint64(ids[k])
        s = np.uint64(starts[i])
        n = np.uint64(lengths[i])
        w = np.uint64(0)
        while w < n:
            v = np.uint64(0)
            for b in range(WORD):
                v |= np.uint64(table[s + w + np.uint64(b)]) << np.uint64(8 * b)
            for b in range(WORD):
                data[at + w + np.uint64(b)] = np.uint8((v >> np.uint64(8 * b)) & np.uint64(0xFF))
            w += np.uint64(WORD)
        at += n
        offsets[k + 1] = np.int32(at)
    return int(at)


def names_array(ids: np.ndarray, table: list[str]) -> pa.Array:
    """The strings ``table[ids[k]]`` as an Arrow string array (every id indexes ``table``)."""
    if ids.dtype != np.uint32 or not table:
        return pa.array(table, pa.string()).take(pa.array(ids))
    encoded = [name.encode("utf-8") for name in table]
    lengths = np.array([len(b) for b in encoded], np.int64)
    starts = np.zeros(len(encoded), np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    room = int(lengths.max()) * ids.size
    if room > MAX_BYTES:
        return pa.array(table, pa.string()).take(pa.array(ids))
    ids = np.ascontiguousarray(ids)
    # Arrow's buffers (its allocator keeps freed pages mapped: a read after a read does not
    # fault fresh ones in, as numpy's ~1 MB arrays did, ~1 ms a column at load)
    offsets_buffer = pa.allocate_buffer(4 * (ids.size + 1))
    data_buffer = pa.allocate_buffer(room + WORD)
    names = np.frombuffer(b"".join(encoded) + bytes(WORD), np.uint8)
    total = _names_into(
        ids,
        lengths,
        starts,
        names,
        np.frombuffer(offsets_buffer, np.int32),
        np.frombuffer(data_buffer, np.uint8),
    )
    return pa.Array.from_buffers(
        pa.string(), ids.size, [None, offsets_buffer, data_buffer.slice(0, total)]
    )
