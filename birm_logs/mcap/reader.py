"""Low-level, defensive access to an MCAP file: footer, summary, chunks, records.

Every malformed byte sequence becomes a ``LogError`` subclass; lengths are checked against the
file size before anything is read or allocated, so a damaged file cannot make the reader
hang or exhaust memory.
"""

from __future__ import annotations

import os
import struct
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import overload

import lz4.frame  # type: ignore[import-not-found]
import zstandard
from mcap.records import (  # noqa: F401 - the record types, for the modules reading them here
    AttachmentIndex,
    Channel,
    ChunkIndex,
    Footer,
    MetadataIndex,
    Schema,
    Statistics,
)

from birm_logs.errors import (
    CorruptChunkError,
    CorruptLogError,
    LogError,
    NotMcapError,
    TruncatedLogError,
)
from birm_logs.format.names import Compression
from birm_logs.mcap.constants import (  # noqa: F401 - the opcodes, for the modules reading them here
    MAGIC,
    OP_ATTACHMENT,
    OP_ATTACHMENT_INDEX,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
)
from birm_logs.mcap.crc import crc32
from birm_logs.mcap.lz4_frames import decompress_into
from birm_logs.mcap.read_buffers import ChunkBuffers
from birm_logs.mcap.record_bodies import chunk_index, iter_records, parse_body  # noqa: F401
from birm_logs.mcap.summary_records import Summary, summary_of

FOOTER_LEN = 9 + 20
MAX_CHUNK = 1 << 30
"""Largest uncompressed chunk accepted (1 GiB): a bigger size is taken as damage."""
MAX_INFLATION = 1000
"""Largest uncompressed / compressed size of a chunk above CHUNK_FLOOR: a zstd bomb (1 GiB
from 80 kB) is refused before it is inflated. Real chunks inflate about 3 times."""
CHUNK_FLOOR = 64 << 20
"""Chunks up to this uncompressed size are accepted at any ratio (birm writes 1 MiB ones)."""

_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_DATA_END_LEN = 9 + 4
_CRC_BLOCK = 256 << 10
"""Bytes read at a time for the data-section CRC (into one reused buffer that stays in the
L2 cache, 1 MiB here; a fresh 8 MiB bytes object per block cost its pages' first-touch faults,
and a 1 MiB block, not quite in L2, 2.4 ms for the 5.4 MB of a 6000-cycle Bridge-I log against
0.9 for 128-512 KiB)."""
_MSG = struct.Struct("<HIQQ")
_CHUNK_FIXED = struct.Struct("<QQQI")


def read_string(buf: bytes | memoryview, p: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, p)
    end = p + 4 + n
    if end > len(buf):
        raise struct.error("string runs past its record")
    return str(buf[p + 4 : end], "utf-8"), end


def read_map(buf: bytes, p: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from("<I", buf, p)
    end = p + 4 + n
    if end > len(buf):
        raise struct.error("map runs past its record")
    out: dict[str, str] = {}
    q = p + 4
    while q < end:
        k, q = read_string(buf, q)
        v, q = read_string(buf, q)
        out[k] = v
    if q != end:
        raise struct.error("map length mismatch")
    return out, end


@dataclass
class ChunkData:
    """A decompressed, CRC-checked chunk."""

    offset: int
    data: bytes
    message_start_time: int
    message_end_time: int


@dataclass
class ChunkView:
    """A decompressed, CRC-checked chunk read into `ChunkBuffers`: ``data`` is a read-only view
    of them, valid until the next chunk is read into the same buffers."""

    offset: int
    data: memoryview
    message_start_time: int
    message_end_time: int


class McapFile:
    """An open MCAP file. Use as a context manager."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._f = open(self.path, "rb")  # noqa: SIM115 - closed in close()
        except IsADirectoryError:
            raise NotMcapError("is a directory, not an MCAP file", path) from None
        except FileNotFoundError:
            raise LogError("no such file", path) from None
        except OSError as exc:
            raise LogError(f"cannot open: {exc.strerror or exc}", path) from None
        self.size = os.fstat(self._f.fileno()).st_size
        head = self.read_at(0, min(self.size, 8))
        if head != MAGIC:
            self.close()
            what = "empty file" if self.size == 0 else "bad magic"
            raise NotMcapError(f"not an MCAP file ({what})", path)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read_at(self, offset: int, length: int) -> bytes:
        if offset < 0 or length < 0 or offset + length > self.size:
            raise CorruptLogError(
                f"a length or offset points past the end of the file "
                f"({offset}+{length} > {self.size})",
                self.path,
                offset=offset,
            )
        self._f.seek(offset)
        data = self._f.read(length)
        if len(data) != length:
            raise TruncatedLogError("file shrank while reading", self.path, offset=offset)
        return data

    def read_into(self, offset: int, out: memoryview) -> memoryview:
        """`read_at` of ``len(out)`` bytes into ``out`` (no new bytes object); ``out``."""
        length = len(out)
        if offset < 0 or offset + length > self.size:
            self.read_at(offset, length)  # raises the same error
        self._f.seek(offset)
        if self._f.readinto(out) != length:
            raise TruncatedLogError("file shrank while reading", self.path, offset=offset)
        return out

    # -- footer and summary -----------------------------------------------------------------
    def footer(self) -> Footer | None:
        """The footer, or None if the file does not end in one (truncated, still recording)."""
        if self.size < 8 + FOOTER_LEN + 8:
            return None
        tail = self.read_at(self.size - FOOTER_LEN - 8, FOOTER_LEN + 8)
        if tail[-8:] != MAGIC or tail[0] != OP_FOOTER or _U64.unpack_from(tail, 1)[0] != 20:
            return None
        start, offset_start, crc = struct.unpack_from("<QQI", tail, 9)
        return Footer(summary_start=start, summary_offset_start=offset_start, summary_crc=crc)

    def summary(self, footer: Footer) -> Summary | None:
        """The summary section (None if the file has none); CRC-checked."""
        if footer.summary_start == 0:
            return None
        end = self.size - FOOTER_LEN - 8
        if not 8 <= footer.summary_start <= end:
            raise CorruptLogError("footer points outside the file", self.path)
        data = self.read_at(footer.summary_start, end - footer.summary_start)
        if footer.summary_crc != 0:
            head = struct.pack(
                "<BQQQ", OP_FOOTER, 20, footer.summary_start, footer.summary_offset_start
            )
            if crc32(head, crc32(data, 0)) != footer.summary_crc:
                raise CorruptLogError(
                    "summary section fails its CRC", self.path, offset=footer.summary_start
                )
        return summary_of(data, self.path, footer.summary_start)

    def data_section_intact(self, footer: Footer) -> bool:
        """The DataEnd record before the summary holds a data-section CRC (not 0) and every byte
        from the start of the file to it matches it: the chunks, the message indexes and the
        records between them are the ones the writer wrote. False when it cannot tell."""
        got = self.data_end_crc(footer)
        if got is None:
            return False
        end, want = got
        into = ChunkBuffers.lend()
        try:
            return self.crc_of_range(0, end, 0, into) == want
        finally:
            into.give_back()

    def data_end_crc(self, footer: Footer) -> tuple[int, int] | None:
        """(where the DataEnd record starts: the data section's end, its data-section CRC), or
        None when the file has no such record or its CRC is 0 (not computed)."""
        end = footer.summary_start - _DATA_END_LEN
        if footer.summary_start == 0 or end < 8:
            return None
        rec = self.read_at(end, _DATA_END_LEN)
        if rec[0] != OP_DATA_END or _U64.unpack_from(rec, 1)[0] != 4:
            return None
        (want,) = struct.unpack_from("<I", rec, 9)
        return None if want == 0 else (end, want)

    def crc_of_range(self, start: int, end: int, crc: int, into: ChunkBuffers) -> int:
        """``crc`` carried on over the file's bytes start..end, read into ``into``'s record
        buffer a block at a time."""
        for at in range(start, end, _CRC_BLOCK):
            block = into.record(min(_CRC_BLOCK, end - at))
            crc = crc32(self.read_into(at, block), crc)
        return crc

    # -- chunks -----------------------------------------------------------------------------
    def read_record(self, offset: int, expect: int, length: int | None = None) -> bytes:
        """The body of the record at ``offset``, which must have opcode ``expect``."""
        return self.read_at(offset + 9, self._record_length(offset, expect, length))

    def _record_length(self, offset: int, expect: int, length: int | None) -> int:
        head = self.read_at(offset, 9)
        op, ln = _REC.unpack(head)
        if op != expect or (length is not None and ln != length - 9):
            raise CorruptLogError(
                f"expected record opcode {expect} of the index, found {op}",
                self.path,
                offset=offset,
            )
        return int(ln)

    @overload
    def chunk(self, index: ChunkIndex) -> ChunkData: ...
    @overload
    def chunk(self, index: ChunkIndex, into: ChunkBuffers) -> ChunkView: ...
    @overload
    def chunk(self, index: ChunkIndex, into: ChunkBuffers | None) -> ChunkData | ChunkView: ...

    def chunk(self, index: ChunkIndex, into: ChunkBuffers | None = None) -> ChunkData | ChunkView:
        """The chunk of ``index``, decompressed and checked (into ``into`` when given)."""
        at = index.chunk_start_offset
        ln = self._record_length(at, OP_CHUNK, index.chunk_length)
        cd: ChunkData | ChunkView
        if into is None or at + 9 + ln > self.size:  # (past the end: read_at says so)
            cd = decode_chunk(self.read_at(at + 9, ln), self.path, at)
        else:
            body = self.read_into(at + 9, into.record(ln))
            cd = decode_chunk_into(body, self.path, at, into)
        self._check_agrees(index, cd)
        return cd

    def chunk_of_record(
        self, index: ChunkIndex, record: memoryview, into: ChunkBuffers
    ) -> ChunkView:
        """`chunk` of the chunk record ``record`` (header and body) already read from the file
        (the same checks; a record that is not a chunk of the index's length is refused)."""
        op, ln = _REC.unpack_from(record, 0)
        if op != OP_CHUNK or ln != len(record) - 9:
            raise CorruptLogError(
                f"expected record opcode {OP_CHUNK} of the index, found {op}",
                self.path,
                offset=index.chunk_start_offset,
            )
        cd = decode_chunk_into(record[9:], self.path, index.chunk_start_offset, into)
        self._check_agrees(index, cd)
        return cd

    def _check_agrees(self, index: ChunkIndex, cd: ChunkData | ChunkView) -> None:
        if (
            cd.message_start_time != index.message_start_time
            or cd.message_end_time != index.message_end_time
            or len(cd.data) != index.uncompressed_size
        ):
            raise CorruptChunkError(
                "chunk disagrees with its index", self.path, offset=index.chunk_start_offset
            )

    def scan(self, start: int = 8) -> Iterator[tuple[int, bytes, int]]:
        """Top-level records from ``start`` to the footer: (opcode, body, offset). Raises
        TruncatedLogError where the file ends early, CorruptLogError on an impossible one."""
        p = start
        while True:
            if p + 9 > self.size:
                raise TruncatedLogError(
                    "file ends inside a record header (no footer)", self.path, offset=p
                )
            op, ln = _REC.unpack(self.read_at(p, 9))
            if p + 9 + ln > self.size:
                raise TruncatedLogError(
                    f"file ends inside a record (opcode {op}, no footer)", self.path, offset=p
                )
            body = self.read_at(p + 9, ln)
            yield op, body, p
            if op == OP_FOOTER:
                return
            p += 9 + ln


_local = threading.local()


def _decompressor() -> zstandard.ZstdDecompressor:
    """This thread's zstd context, made once (a context is not for two threads at a time)."""
    dz: zstandard.ZstdDecompressor | None = getattr(_local, "zstd", None)
    if dz is None:
        dz = _local.zstd = zstandard.ZstdDecompressor()
    return dz


def _lz4_within(comp: bytes | memoryview, usize: int, path: Path, offset: int) -> bytes:
    """``lz4.frame.decompress(comp)``'s answer for a frame of at most ``usize`` bytes, found
    without ever holding more than ``usize + 1`` of them: a frame that claims no content size
    can inflate past what its chunk declares (an lz4 bomb: 1 GiB from 4.4 MB), and is refused
    once it has. A clean frame's bytes are the answer; anything else (damage, a cut frame,
    bytes after it) gets lz4.frame.decompress's own answer, which stops where this one did."""
    decompressor = lz4.frame.LZ4FrameDecompressor()
    try:
        head = decompressor.decompress(comp, max_length=usize + 1)
    except RuntimeError:
        return bytes(lz4.frame.decompress(comp))
    if len(head) > usize:
        raise CorruptChunkError(
            f"chunk decompresses to more than its {usize} bytes", path, offset=offset
        )
    if decompressor.eof and not decompressor.unused_data:
        return bytes(head)
    return bytes(lz4.frame.decompress(comp))


def _zstd_into(comp: memoryview, usize: int, into: ChunkBuffers) -> memoryview | None:
    """The zstd frame ``comp`` decompressed into ``into``'s data buffer; None when it does not
    give exactly ``usize`` bytes that way (the caller then decides with ``decompress``, so a
    damaged chunk gets the answer it always got)."""
    out = into.data(usize)
    try:
        reader = _decompressor().stream_reader(comp, read_across_frames=False)
        got = reader.readinto(out)
    except (zstandard.ZstdError, ValueError, MemoryError):
        return None
    return out if got == usize else None


def decode_chunk(body: bytes, path: Path, offset: int) -> ChunkData:
    """Decompress a Chunk record body and check its CRC."""
    data, start, end = _decode(body, path, offset, None)
    return ChunkData(offset, bytes(data), start, end)  # bytes already: no copy


def decode_chunk_into(body: memoryview, path: Path, offset: int, into: ChunkBuffers) -> ChunkView:
    """`decode_chunk` into ``into``'s data buffer (a damaged chunk gets the same errors)."""
    data, start, end = _decode(body, path, offset, into)
    # read-only as bytes are: numpy views of it then have the type the compiled scanners and
    # parsers were compiled for (a writable array would compile each a second time)
    return ChunkView(offset, memoryview(data).toreadonly(), start, end)


def _decode(
    body: bytes | memoryview, path: Path, offset: int, into: ChunkBuffers | None
) -> tuple[bytes | memoryview, int, int]:
    """The checked data of a Chunk record body and its message start and end times."""
    try:
        start, end, usize, crc = _CHUNK_FIXED.unpack_from(body, 0)
        compression, p = read_string(body, 28)
        (clen,) = _U64.unpack_from(body, p)
        p += 8
    except (struct.error, UnicodeDecodeError) as exc:
        raise CorruptChunkError(f"malformed chunk header: {exc}", path, offset=offset) from None
    if p + clen != len(body):
        raise CorruptChunkError("chunk data length disagrees with the record", path, offset=offset)
    if usize > MAX_CHUNK:
        raise CorruptChunkError(
            f"uncompressed chunk size {usize} is over the limit of {MAX_CHUNK} bytes",
            path,
            offset=offset,
        )
    if compression and usize > max(CHUNK_FLOOR, MAX_INFLATION * clen):
        raise CorruptChunkError(
            f"chunk would inflate {clen} bytes to {usize}: over the limit of {MAX_INFLATION}"
            f" times its compressed size for chunks over {CHUNK_FLOOR} bytes (a zstd bomb?)",
            path,
            offset=offset,
        )
    comp = body[p:]
    data: bytes | memoryview | None
    try:
        if compression == Compression.ZSTD:
            size = zstandard.frame_content_size(comp)
            if size != usize:
                raise CorruptChunkError(
                    "zstd frame size disagrees with the chunk", path, offset=offset
                )
            data = None if into is None else _zstd_into(memoryview(comp), usize, into)
            if data is None:
                data = _decompressor().decompress(comp, max_output_size=usize)
        elif compression == Compression.LZ4:
            size = lz4.frame.get_frame_info(comp)["content_size"]
            if size and size != usize:  # (0: the frame does not say)
                raise CorruptChunkError(
                    "lz4 frame size disagrees with the chunk", path, offset=offset
                )
            data = None
            if into is not None:
                out = into.data(usize)
                data = out if decompress_into(memoryview(comp), out) else None
            if data is None:
                data = _lz4_within(comp, usize, path, offset)
        elif compression == "":
            data = comp
        else:
            raise CorruptChunkError(
                f"unknown chunk compression {compression!r}", path, offset=offset
            )
    except CorruptChunkError:
        raise
    except (zstandard.ZstdError, RuntimeError, ValueError, MemoryError) as exc:
        raise CorruptChunkError(f"chunk does not decompress: {exc}", path, offset=offset) from None
    if len(data) != usize:
        raise CorruptChunkError("chunk decompresses to the wrong size", path, offset=offset)
    if crc != 0 and crc32(data, 0) != crc:
        raise CorruptChunkError("chunk fails its CRC", path, offset=offset)
    return data, start, end


def chunk_records(cd: ChunkData | ChunkView, path: Path) -> Iterator[tuple[int, int, int]]:
    """(opcode, body start, body end) of each record of a decompressed chunk."""
    data = cd.data
    p = 0
    end = len(data)
    unpack = _REC.unpack_from
    while p < end:
        if p + 9 > end:
            raise CorruptChunkError("record header runs past its chunk", path, offset=cd.offset)
        op, ln = unpack(data, p)
        q = p + 9 + ln
        if q > end:
            raise CorruptChunkError("record runs past its chunk", path, offset=cd.offset)
        yield op, p + 9, q
        p = q
