"""The buffers a sequential read of a log's chunks reuses (`ChunkBuffers`), lent from a small
pool so that a read after a read takes them with their pages already mapped."""

from __future__ import annotations

import threading


class ChunkBuffers:
    """Two growable buffers a sequential read reuses for every chunk: the Chunk record as read
    from the file and its decompressed bytes. Why: a new bytes object per chunk (the record,
    its compressed part sliced off it, the decompressed data: ~1.5 MB per chunk) takes fresh
    pages from the allocator that fault on first touch, which on this machine cost about as
    much as the chunks' CRC; reused, they stay mapped (and mostly in cache). `lend` hands out
    the buffers a finished read gave back (`give_back`), so a read of a short log does not
    fault them in afresh either (~1 ms a read: as much as parsing 2000 cycles)."""

    def __init__(self) -> None:
        self._record = bytearray()
        self._data = bytearray()

    @staticmethod
    def _fit(buf: bytearray, n: int) -> bytearray:
        # a larger one replaces it (views of the old one, still held, keep theirs alive)
        return buf if len(buf) >= n else bytearray(max(n, 2 * len(buf)))

    def record(self, n: int) -> memoryview:
        """Room for a record body of ``n`` bytes (the previous one is overwritten)."""
        self._record = self._fit(self._record, n)
        return memoryview(self._record)[:n]

    def data(self, n: int) -> memoryview:
        """Room for ``n`` decompressed bytes (the previous chunk's are overwritten)."""
        self._data = self._fit(self._data, n)
        return memoryview(self._data)[:n]

    @classmethod
    def lend(cls) -> ChunkBuffers:
        """Buffers for one sequential read: a set given back by a finished one, or new ones."""
        with _SPARE_LOCK:
            return _SPARES.pop() if _SPARES else cls()

    def give_back(self) -> None:
        """The read that was lent these is done with them (and with every view of them): the
        next `lend` may hand them out. Kept only while small (a damaged or odd log's huge chunk
        does not stay in memory), at most two sets."""
        if len(self._record) + len(self._data) > _SPARE_BYTES:
            return
        with _SPARE_LOCK:
            if len(_SPARES) < 2 and all(s is not self for s in _SPARES):
                _SPARES.append(self)


_SPARES: list[ChunkBuffers] = []
_SPARE_LOCK = threading.Lock()
_SPARE_BYTES = 64 << 20
"""The largest buffers kept for the next read (birm writes chunks of about 1 MiB)."""
