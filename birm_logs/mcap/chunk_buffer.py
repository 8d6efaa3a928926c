"""The open chunk of an MCAP file as one growable byte buffer, written from Python and from
compiled encoders alike.

Why: the recorder's per-cycle messages are encoded by compiled kernels
(birm_logs.io.cycle_frames) straight into the chunk, MCAP Message record included, so a cycle
costs one compiled call instead of a bytes object, a header and a list append per message. The
MessageIndex entries are rows (channel, log time, offset in the chunk) of one array, grouped per
channel when the chunk is sealed (on the I/O thread, birm_logs.mcap.writer).

``state`` holds [write position, index rows used]; a kernel that writes a message calls
`frame_message` after writing the message's data at ``state[0] + MESSAGE_HEAD``.
"""

from __future__ import annotations

import struct
from array import array
from typing import Final

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit_inline

MESSAGE_HEAD: Final = 1 + 8 + 2 + 4 + 8 + 8
"""Opcode, record length, channel id, sequence, log time, publish time."""
_OPCODE_MESSAGE: Final = 5
_HEAD = struct.Struct("<BQHIQQ")
POS, ROWS = 0, 1
U8 = NDArray[np.uint8]
U64 = NDArray[np.uint64]
I64 = NDArray[np.int64]


@njit_inline
def put_uint(buf: U8, at: int, value: int, n_bytes: int) -> int:
    """``value`` little endian in ``n_bytes`` bytes at ``buf[at]``; the index after it."""
    v = np.uint64(value)
    for i in range(n_bytes):
        buf[at + i] = np.uint8(v & np.uint64(0xFF))
        v >>= np.uint64(8)
    return at + n_bytes


@njit_inline
def frame_message(
    buf: U8,
    idx: U64,
    state: I64,
    channel: int,
    sequence: int,
    log_time: int,
    publish_time: int,
    end: int,
) -> None:
    """Close the message whose data was written at ``state[POS] + MESSAGE_HEAD`` up to ``end``:
    its Message record header, its index row, the new position."""
    at = state[POS]
    buf[at] = _OPCODE_MESSAGE
    a = put_uint(buf, at + 1, end - at - 9, 8)
    a = put_uint(buf, a, channel, 2)
    a = put_uint(buf, a, sequence, 4)
    a = put_uint(buf, a, log_time, 8)
    put_uint(buf, a, publish_time, 8)
    row = state[ROWS]
    idx[row, 0] = channel
    idx[row, 1] = log_time
    idx[row, 2] = at
    state[ROWS] = row + 1
    state[POS] = end


class ChunkBuffer:
    """The bytes of the open chunk (``buf[:state[POS]]``) and its index rows
    (``idx[:state[ROWS]]``: channel, log time, offset)."""

    def __init__(self, capacity: int) -> None:
        self.state: I64 = np.zeros(2, np.int64)
        self._spares: list[U8] = []
        self._state = self.state.data  # Python writes through memoryviews: no numpy
        self._set(np.empty(max(capacity, 1 << 12), np.uint8))  # call per message
        self._set_idx(np.empty((max(capacity // 256, 64), 3), np.uint64))

    def _set(self, buf: U8) -> None:
        self.buf = buf
        self._buf = buf.data

    def _set_idx(self, idx: U64) -> None:
        self.idx = idx
        self._idx = idx.data.cast("B").cast("Q")

    @property
    def size(self) -> int:
        return self._state[POS]  # type: ignore[no-any-return]

    @property
    def rows(self) -> int:
        return self._state[ROWS]  # type: ignore[no-any-return]

    def reserve(self, n_bytes: int, n_rows: int = 1) -> None:
        """Room for ``n_bytes`` more bytes and ``n_rows`` more index rows."""
        pos, rows = self._state[POS], self._state[ROWS]
        if pos + n_bytes > len(self.buf):
            grown = np.empty(max(2 * len(self.buf), pos + n_bytes), np.uint8)
            grown[:pos] = self.buf[:pos]
            self._set(grown)
        if rows + n_rows > len(self.idx):
            more = np.empty((max(2 * len(self.idx), rows + n_rows), 3), np.uint64)
            more[:rows] = self.idx[:rows]
            self._set_idx(more)

    def put_raw(self, data: bytes) -> None:
        """Bytes that are no message (the chunk's Schema and Channel records)."""
        n = len(data)
        self.reserve(n, 0)
        pos = self._state[POS]
        self._buf[pos : pos + n] = data
        self._state[POS] = pos + n

    def put_message(
        self, channel: int, log_time: int, publish_time: int, data: bytes, sequence: int
    ) -> None:
        n = len(data)
        self.reserve(MESSAGE_HEAD + n)
        st = self._state
        pos, row = st[POS], st[ROWS]
        head = (_OPCODE_MESSAGE, MESSAGE_HEAD - 9 + n, channel, sequence, log_time, publish_time)
        _HEAD.pack_into(self._buf, pos, *head)
        end = pos + MESSAGE_HEAD + n
        self._buf[pos + MESSAGE_HEAD : end] = data
        self._idx[3 * row : 3 * row + 3] = array("Q", (channel, log_time, pos))
        st[POS] = end
        st[ROWS] = row + 1

    def take(self) -> tuple[U8, U64]:
        """The chunk's bytes and index rows (the caller owns them until it hands the bytes
        back with `recycle`); empty after."""
        pos, rows = self._state[POS], self._state[ROWS]
        data, idx = self.buf[:pos], self.idx[:rows].copy()
        # another buffer for the next chunk (the I/O thread still reads this one): a written
        # one handed back if there is one, its pages already mapped (a fresh one page-faults
        # every other cycle as it fills)
        spare = self._spares.pop() if self._spares else None
        if spare is None or len(spare) < len(self.buf):
            spare = np.empty(len(self.buf), np.uint8)
        self._set(spare)
        self._state[POS] = self._state[ROWS] = 0
        return data, idx

    def recycle(self, data: U8) -> None:
        """``data`` from `take` is written: its buffer may take a later chunk (called from the
        I/O thread; a list append is atomic)."""
        base = data.base if isinstance(data.base, np.ndarray) else None
        if base is not None and len(self._spares) < 2:
            self._spares.append(base)


def message_index_entries(idx: U64) -> dict[int, bytes]:
    """Per channel, the MessageIndex records' (log time, offset) pairs as little-endian u64s,
    in the order the messages were written."""
    out: dict[int, bytes] = {}
    if len(idx) == 0:
        return out
    order = np.argsort(idx[:, 0], kind="stable")
    rows = idx[order]
    channels, starts = np.unique(rows[:, 0], return_index=True)
    ends = [*starts[1:], len(rows)]
    for cid, a, b in zip(channels, starts, ends, strict=True):
        out[int(cid)] = rows[a:b, 1:3].astype("<u8").tobytes()
    return out
