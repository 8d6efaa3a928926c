"""The chunks a strict read of a log's cycles opens, with every byte of its data section read
from the file once (the one-pass table, birm_logs/io/direct_columns.py).

Why: a log's Foxglove chunks are left closed when the data-section CRC vouches for them
(`LogFile._skippable`), and that CRC was taken over the whole data section first, so the chunks
that are opened were read from the file twice: 77 of the 108 MB of the 100,000-cycle benchmark
log. Here the data section is read in file order once: the closed chunks and what lies between
the chunks go into the CRC only, an opened chunk into the CRC and then into its decompression.

The CRC is known only when the pass is done, so a damaged log cannot be judged here as
`LogFile.chunk_contents` judges it (which, when the CRC fails, checks every chunk before it
yields any). The caller therefore takes any error of the pass, or a pass whose CRC does not
vouch (`vouched` False), as "read the log the general way": that reads it again through
`chunk_contents` and gives the answer it always gave. Only a damaged log pays the second read.
"""

from __future__ import annotations

from collections.abc import Iterator

from birm_logs.io.log_file import ChunkContent, LogFile
from birm_logs.mcap.crc import crc32
from birm_logs.mcap.read_buffers import ChunkBuffers

MIN_CHUNK_RECORD = 9 + 8 + 8 + 8 + 4 + 4 + 8
"""A Chunk record's bytes without a compression name or data (opcode, length, fixed fields)."""


class SingleRead:
    """The opened chunks of a strict read of the cycles (`LogFile.chunk_contents` with
    ``cycles_only`` and ``reuse_buffers``), read with the data section read once; ``vouched``:
    after the last chunk, whether the data-section CRC vouches for the chunks left closed."""

    def __init__(self, log: LogFile, closed: set[int], end: int, want: int) -> None:
        self.log = log
        self.closed = closed
        self.end = end
        self.want = want
        self.vouched: bool | None = None

    def __iter__(self) -> Iterator[ChunkContent]:
        log, f = self.log, self.log.f
        into = ChunkBuffers.lend()
        try:
            crc = pos = 0
            for ci in log._chunk_order:
                start, length = ci.chunk_start_offset, ci.chunk_length
                crc = f.crc_of_range(pos, start, crc, into)
                pos = start + length
                if start in self.closed:
                    crc = f.crc_of_range(start, pos, crc, into)
                    continue
                record = f.read_into(start, into.record(length))
                crc = crc32(record, crc)
                cc = log._split(f.chunk_of_record(ci, record, into))
                cc.offset, cc.length = start, length
                yield cc
            self.vouched = f.crc_of_range(pos, self.end, crc, into) == self.want
            log._data_intact = self.vouched
        finally:
            into.give_back()


def single_read(log: LogFile) -> SingleRead | None:
    """The log's opened chunks read with its data section read once, or None when it is not a
    log whose closed chunks the data-section CRC vouches for (then nothing is read twice)."""
    closed = log.foreign_chunks()
    footer = log._footer
    if not closed or footer is None or log._data_intact is not None:
        return None
    got = log.f.data_end_crc(footer)
    if got is None:
        return None
    end, want = got
    inside = all(
        ci.chunk_length >= MIN_CHUNK_RECORD and ci.chunk_start_offset + ci.chunk_length <= end
        for ci in log._chunk_order
    )
    return SingleRead(log, closed, end, want) if inside else None
