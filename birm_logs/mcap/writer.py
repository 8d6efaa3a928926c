"""A lean MCAP writer for the recorder's hot path.

Why not ``mcap.writer.Writer``: it costs ~4 µs per message in Python bookkeeping, writes the
schema and channel records only into the first chunk (so a file whose first chunk is damaged
loses its channels) and has no notion of a record to repeat per chunk. This writer:

* makes every chunk self-contained: it starts with every Schema and Channel record and the
  latest "prologue" message of each channel that has one (the birm.NameTable), so any intact
  chunk of a damaged file decodes on its own;
* builds the open chunk in one byte buffer (birm_logs.mcap.chunk_buffer) that compiled
  encoders write whole Message records into, and writes each finished chunk and its
  MessageIndex records with a single ``write`` call;
* compresses (lz4 frames by default, zstd on request) and writes on a background I/O thread
  (both release the GIL), so the caller's loop pays only for building the chunk in memory;
* computes the chunk CRCs, the data-section CRC (the reader's CRC-32, birm_logs/mcap/crc.py:
  ~3x zlib's, on the I/O thread), the summary CRC and a full summary
  (schemas, channels, statistics, chunk/attachment/metadata indexes, summary offsets).

Non-hot records are serialized with ``mcap.records`` so their layout is mcap-python's own.
"""

from __future__ import annotations

import functools
import os
import queue
import struct
import threading
from collections.abc import Callable
from pathlib import Path

import lz4.frame  # type: ignore[import-not-found]
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from birm_logs.format.names import COMPRESSION, Compression
from birm_logs.mcap.chunk_buffer import ChunkBuffer, message_index_entries
from birm_logs.mcap.chunk_split import split_chunk
from birm_logs.mcap.constants import MAGIC
from birm_logs.mcap.crc import crc32

_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, crc
_MAX_U64 = (1 << 64) - 1
_DEFAULT_LEVEL = {Compression.LZ4: 0, Compression.ZSTD: 3}
"""Each compression's level when none is given (lz4's 0: its fast default)."""


def _compressor(compression: str, level: int) -> Callable[[bytes | memoryview], bytes]:
    """One chunk's bytes to its compressed frame. lz4: a frame with the content size, no
    checksum of its own (the chunk's CRC covers the data)."""
    if compression == Compression.ZSTD:
        return zstandard.ZstdCompressor(level=level).compress  # type: ignore[no-any-return]
    return functools.partial(lz4.frame.compress, compression_level=level, store_size=True)


def record_bytes(*records: McapRecord) -> bytes:
    builder = RecordBuilder()
    for rec in records:
        rec.write(builder)
    return bytes(builder.end())


class McapFileWriter:
    """Writes one MCAP file. The caller serializes calls (the recorder holds a lock); file
    I/O and compression run on one background thread, in submission order."""

    def __init__(
        self,
        path: str | Path,
        *,
        library: str,
        profile: str = "",
        chunk_size: int = 1 << 20,
        compression: str = COMPRESSION,
        compression_level: int | None = None,
        fsync: bool = False,
        background: bool = True,
        max_pending_chunks: int = 64,
    ) -> None:
        if compression not in Compression.ALL:
            raise ValueError(
                f"unknown chunk compression {compression!r} (one of {Compression.ALL})"
            )
        self._file = open(path, "wb", buffering=0)  # noqa: SIM115 - closed in finish()
        # state owned by the I/O side
        self._pos = 0
        self._crc = 0
        self._fsync = fsync
        self.compression = compression
        level = _DEFAULT_LEVEL[compression] if compression_level is None else compression_level
        self._compress = _compressor(compression, level)
        self._compression_name = struct.pack("<I", len(compression)) + compression.encode()
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._start_time = 0
        self._end_time = 0
        self._chunk_count = 0
        self._counts: dict[int, int] = {}  # messages per channel, counted as chunks are written
        self.error: BaseException | None = None
        # state owned by the caller side
        self._chunk_size = chunk_size
        self._apart: frozenset[int] = frozenset()
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._preamble = b""
        self._prologue: dict[int, bytes] = {}
        self.chunk = ChunkBuffer(chunk_size + (chunk_size >> 3))
        """The open chunk; compiled encoders write into it between `begin_chunk` and
        `chunk_written`."""
        self.chunk_open = False
        self.finished = False
        self._queue: queue.Queue[tuple[str, object]] | None = None
        self._thread: threading.Thread | None = None
        if background:
            self._queue = queue.Queue(maxsize=max_pending_chunks)
            self._thread = threading.Thread(target=self._io_loop, name="birm-mcap-io", daemon=True)
            self._thread.start()
        self._submit("raw", MAGIC + record_bytes(Header(profile=profile, library=library)))

    # -- the I/O side -----------------------------------------------------------------------
    def _submit(self, kind: str, payload: object) -> None:
        if self.error is not None:
            raise self.error
        self._enqueue(kind, payload)

    def _enqueue(self, kind: str, payload: object) -> None:
        if self._queue is None:
            if self.error is None:
                try:
                    self._do(kind, payload)
                except BaseException as exc:
                    self.error = exc
                    raise
        else:
            self._queue.put((kind, payload))

    def _io_loop(self) -> None:
        assert self._queue is not None
        while True:
            kind, payload = self._queue.get()
            if self.error is None:
                try:
                    self._do(kind, payload)
                except BaseException as exc:  # reported to the caller on its next call
                    self.error = exc
            if kind in ("finish", "abort"):
                return
            if kind == "sync":
                assert isinstance(payload, threading.Event)
                payload.set()

    def _do(self, kind: str, payload: object) -> None:
        if kind == "raw":
            assert isinstance(payload, bytes)
            self._write(payload)
        elif kind == "attachment":
            self._write_attachment(*payload)  # type: ignore[misc]
        elif kind == "metadata":
            self._write_metadata(*payload)  # type: ignore[misc]
        elif kind == "chunk":
            self._write_chunk(*payload)  # type: ignore[misc]
        elif kind == "finish":
            assert isinstance(payload, dict)
            self._write_summary(**payload)

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = self._file.write(view)
            if n is None:  # pragma: no cover - only for non-blocking files
                continue
            view = view[n:]
        self._crc = crc32(data, self._crc)
        self._pos += len(data)

    def _write_chunk(self, data: np.ndarray, rows: np.ndarray) -> None:
        channels, counts = np.unique(rows[:, 0], return_counts=True)
        for cid, k in zip(channels.tolist(), counts.tolist(), strict=True):
            self._counts[cid] = self._counts.get(cid, 0) + k
        index = message_index_entries(rows)
        apart = self._apart
        if apart and any(c in apart for c in index) and any(c not in apart for c in index):
            for piece in split_chunk(data.tobytes(), index, apart):
                self._write_one_chunk(*piece)
        else:
            times = rows[:, 1]
            c_start, c_end = (int(times.min()), int(times.max())) if len(times) else (0, 0)
            self._write_one_chunk(data.data, index, c_start, c_end)
        self.chunk.recycle(data)

    def _write_one_chunk(
        self, data: bytes | memoryview, index: dict[int, bytes], c_start: int, c_end: int
    ) -> None:
        crc = crc32(data, 0)
        comp = self._compress(data)
        name = self._compression_name
        body_len = 8 + 8 + 8 + 4 + len(name) + 8 + len(comp)
        chunk = b"".join(
            [
                _CHUNK_HEAD.pack(Opcode.CHUNK, body_len, c_start, c_end, len(data), crc),
                name,
                struct.pack("<Q", len(comp)),
                comp,
            ]
        )
        chunk_start = self._pos
        offsets: dict[int, int] = {}
        pieces = [chunk]
        at = chunk_start + len(chunk)
        for cid in sorted(index):
            entries = index[cid]
            rec = (
                struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(entries), cid, len(entries))
                + entries
            )
            offsets[cid] = at
            at += len(rec)
            pieces.append(rec)
        blob = b"".join(pieces)
        self._write(blob)
        if self._fsync:
            os.fsync(self._file.fileno())
        self._start_time = c_start if self._chunk_count == 0 else min(self._start_time, c_start)
        self._end_time = max(self._end_time, c_end)
        self._chunk_count += 1
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=c_start,
                message_end_time=c_end,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk),
                message_index_offsets=offsets,
                message_index_length=len(blob) - len(chunk),
                compression=self.compression,
                compressed_size=len(comp),
                uncompressed_size=len(data),
            )
        )

    def _write_attachment(
        self, name: str, media_type: str, data: bytes, log_time: int, create_time: int
    ) -> None:
        rec = record_bytes(
            Attachment(
                create_time=create_time,
                log_time=log_time,
                name=name,
                media_type=media_type,
                data=data,
            )
        )
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=self._pos,
                length=len(rec),
                log_time=log_time,
                create_time=create_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )
        self._write(rec)

    def _write_metadata(self, name: str, data: dict[str, str]) -> None:
        rec = record_bytes(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(rec), name=name))
        self._write(rec)

    def _write_summary(
        self,
        schemas: list[Schema],
        channels: list[Channel],
    ) -> None:
        counts = {c.id: self._counts.get(c.id, 0) for c in channels}
        message_count = sum(self._counts.values())
        self._write(record_bytes(DataEnd(data_section_crc=self._crc)))
        summary_start = self._pos
        stats = Statistics(
            message_count=message_count,
            schema_count=len(schemas),
            channel_count=len(channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunk_count,
            message_start_time=self._start_time,
            message_end_time=self._end_time,
            channel_message_counts=counts,
        )
        groups: list[tuple[int, bytes]] = [
            (Opcode.SCHEMA, record_bytes(*schemas)),
            (Opcode.CHANNEL, record_bytes(*channels)),
            (Opcode.STATISTICS, record_bytes(stats)),
            (Opcode.CHUNK_INDEX, record_bytes(*self._chunk_indexes)),
            (Opcode.ATTACHMENT_INDEX, record_bytes(*self._attachment_indexes)),
            (Opcode.METADATA_INDEX, record_bytes(*self._metadata_indexes)),
        ]
        summary = bytearray()
        offsets = []
        for opcode, blob in groups:
            if blob:
                offsets.append(
                    SummaryOffset(
                        group_opcode=opcode,
                        group_start=summary_start + len(summary),
                        group_length=len(blob),
                    )
                )
                summary += blob
        summary_offset_start = summary_start + len(summary)
        summary += record_bytes(*offsets)
        footer_head = struct.pack(
            "<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start
        )
        crc = crc32(footer_head, crc32(bytes(summary), 0))
        footer = Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        )
        self._write(bytes(summary) + record_bytes(footer) + MAGIC)
        if self._fsync:
            os.fsync(self._file.fileno())
        self._file.close()

    # -- the caller side --------------------------------------------------------------------
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        self._schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._rebuild_preamble()
        return sid

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        cid = len(self._channels) + 1
        self._channels[cid] = Channel(
            id=cid,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self._rebuild_preamble()
        return cid

    def _rebuild_preamble(self) -> None:
        if self.chunk_open:
            self.close_chunk()
        self._preamble = record_bytes(*self._schemas.values(), *self._channels.values())

    def keep_apart(self, channel_id: int) -> None:
        """Write ``channel_id``'s messages in chunks of their own, apart from the channels not
        kept apart (see ``split_chunk``): a reader that needs only those decompresses only
        their chunks."""
        self._apart = self._apart | {channel_id}

    def set_prologue(self, channel_id: int, data: bytes) -> None:
        """``data`` is re-sent on ``channel_id`` at the start of every later chunk."""
        self._prologue[channel_id] = data

    def add_message(
        self, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0
    ) -> None:
        if not self.chunk_open:
            self.begin_chunk(log_time)
        self.chunk.put_message(channel_id, log_time, publish_time, data, sequence)
        self.chunk_written()

    # -- chunk layout: what a chunk holds and when it is sealed (all of it is here) ----------
    def begin_chunk(self, log_time: int) -> None:
        """Open a chunk: every Schema and Channel record, then each channel's prologue message
        (stamped ``log_time``, the chunk's first message's), so the chunk decodes alone."""
        self.chunk_open = True
        self.chunk.put_raw(self._preamble)
        for cid, data in self._prologue.items():
            self.chunk.put_message(cid, log_time, log_time, data, 0)

    @property
    def chunk_size(self) -> int:
        """The size (bytes) at which `chunk_written` seals the open chunk."""
        return self._chunk_size

    def chunk_written(self) -> None:
        """After messages were added to the open chunk: seal it once it holds ``chunk_size``
        bytes (the recorder also seals it by age)."""
        if self.chunk.size >= self._chunk_size:
            self.close_chunk()

    def close_chunk(self) -> None:
        """Seal the open chunk and hand it to the I/O side."""
        if not self.chunk_open:
            return
        self.chunk_open = False
        self._submit("chunk", self.chunk.take())

    def add_attachment(
        self, name: str, media_type: str, data: bytes, log_time: int, create_time: int
    ) -> None:
        self.close_chunk()
        self._submit("attachment", (name, media_type, data, log_time, create_time))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self.close_chunk()
        self._submit("metadata", (name, dict(data)))

    def flush(self, wait: bool = False) -> None:
        """Seal the open chunk; with ``wait``, return once it is written (and fsync'ed with
        ``fsync=True``)."""
        self.close_chunk()
        if wait and self._queue is not None:
            done = threading.Event()
            self._submit("sync", done)
            done.wait()
        if self.error is not None:
            raise self.error

    def finish(self) -> None:
        """Last chunk, summary, footer; waits for the I/O side and closes the file."""
        if self.finished:
            return
        self.finished = True
        try:
            if self.chunk_open:
                self.chunk_open = False
                self._enqueue("chunk", self.chunk.take())
            self._enqueue(
                "finish",
                {
                    "schemas": list(self._schemas.values()),
                    "channels": list(self._channels.values()),
                },
            )
        except BaseException:
            if self._queue is None:
                self._file.close()
            raise
        finally:
            if self._thread is not None:
                self._thread.join()
            if not self._file.closed:
                self._file.close()
        if self.error is not None:
            raise self.error

    def abort(self) -> None:
        """Close the file without a summary (what a crash leaves)."""
        if self.finished:
            return
        self.finished = True
        if self._queue is not None and self._thread is not None:
            self._queue.put(("abort", None))
            self._thread.join()
        self._file.close()
