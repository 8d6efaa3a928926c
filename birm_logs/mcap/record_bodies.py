"""Bodies of MCAP records parsed defensively: mcap's own record reader (`parse_body`), and
a ChunkIndex by a few ``struct`` calls (`chunk_index`) where it is well formed."""

from __future__ import annotations

import io
import struct
from collections.abc import Iterator
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import ChunkIndex

from birm_logs.errors import CorruptLogError

_REC = struct.Struct("<BQ")

_PARSE_ERRORS = (
    struct.error,
    UnicodeDecodeError,
    ValueError,
    McapError,
    KeyError,
    IndexError,
    OverflowError,
    EOFError,
)


def parse_body(cls: type, body: bytes, path: Path, offset: int) -> object:
    """``cls.read`` of mcap.records over ``body``; CorruptLogError if it does not parse."""
    try:
        return cls.read(ReadDataStream(io.BytesIO(body)))  # type: ignore[attr-defined]
    except _PARSE_ERRORS as exc:
        raise CorruptLogError(
            f"malformed {cls.__name__} record: {exc}", path, offset=offset
        ) from None


_CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")
_CHUNK_INDEX_ENTRY = struct.Struct("<HQ")
_CHUNK_INDEX_TAIL = struct.Struct("<QQ")


def chunk_index(body: bytes, path: Path, offset: int) -> ChunkIndex:
    """`parse_body` of a ChunkIndex record, by a few ``struct`` calls where the record is well
    formed (mcap's stream reader takes ~20 calls of Python a record: ~15 us, 5 ms for the 340
    chunks of a 100 MB log); anything else goes to `parse_body`, whose answer (its error) it is."""
    try:
        start, end, chunk_start, chunk_length, n = _CHUNK_INDEX_HEAD.unpack_from(body, 0)
        p = _CHUNK_INDEX_HEAD.size
        if n % _CHUNK_INDEX_ENTRY.size or p + n + 12 > len(body):
            raise ValueError
        offsets = dict(_CHUNK_INDEX_ENTRY.iter_unpack(body[p : p + n]))
        p += n
        index_length, name_length = struct.unpack_from("<QI", body, p)
        p += 12
        if p + name_length + _CHUNK_INDEX_TAIL.size > len(body):
            raise ValueError
        compression = str(body[p : p + name_length], "utf-8")
        compressed, uncompressed = _CHUNK_INDEX_TAIL.unpack_from(body, p + name_length)
    except (struct.error, ValueError, UnicodeDecodeError):
        ci = parse_body(ChunkIndex, body, path, offset)
        assert isinstance(ci, ChunkIndex)
        return ci
    return ChunkIndex(
        message_start_time=start,
        message_end_time=end,
        chunk_start_offset=chunk_start,
        chunk_length=chunk_length,
        message_index_offsets=offsets,
        message_index_length=index_length,
        compression=compression,
        compressed_size=compressed,
        uncompressed_size=uncompressed,
    )


def iter_records(
    buf: bytes, start: int, end: int, path: Path, base: int
) -> Iterator[tuple[int, bytes, int]]:
    """Records of ``buf[start:end]``: (opcode, body, offset + base)."""
    p = start
    while p < end:
        if p + 9 > end:
            raise CorruptLogError("record header runs past its section", path, offset=base + p)
        op, ln = _REC.unpack_from(buf, p)
        if p + 9 + ln > end:
            raise CorruptLogError("record runs past its section", path, offset=base + p)
        yield op, buf[p + 9 : p + 9 + ln], base + p
        p += 9 + ln
