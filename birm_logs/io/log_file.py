"""A birm log opened for reading: footer, summary, channels, schema version and the embedded
birm.Cycle descriptor checked; its chunks yielded one decompressed chunk at a time and its run
records (metadata and attachments) CRC-checked.

Strict by default (damage raises a ``LogError`` subclass); opened with a ``lost`` list it reads
tolerantly, which is what ``check`` uses.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.records import Channel, ChunkIndex, Schema
from numpy.typing import NDArray

from birm_logs.errors import (
    CorruptChunkError,
    CorruptLogError,
    LogError,
    MissingChannelError,
    NotBirmLogError,
    TruncatedLogError,
)
from birm_logs.format.names import (
    CHANNEL_SCHEMA_VERSION_KEY,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    Metadata,
    SchemaName,
    Topic,
)
from birm_logs.format.run_metadata import MAX_RUN_BYTES, check_schema_version
from birm_logs.io.cycle_schema import check_descriptor
from birm_logs.mcap.reader import (
    OP_ATTACHMENT,
    OP_CHANNEL,
    OP_CHUNK,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
    ChunkBuffers,
    ChunkData,
    ChunkView,
    McapFile,
    Summary,
    chunk_records,
    decode_chunk,
    parse_body,
    read_map,
    read_string,
)
from birm_logs.mcap.record_scan import (
    HEADER_PAST_END,
    MESSAGE_TOO_SHORT,
    OTHER_NAMES,
    RECORD_PAST_END,
    UNKNOWN_CHANNEL,
    scan_messages,
)
from birm_logs.mcap.record_scan import OK as SCAN_OK

BATCH_BYTES = 4 << 20
"""About how many bytes of chunks are decoded together (and loose messages grouped)."""


@dataclass
class ChunkContent:
    """One decompressed chunk: its bytes, where each cycle payload starts and ends in them,
    the name-table and event payloads, and the chunk's byte range in the file."""

    data: bytes | memoryview
    starts: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    ends: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    names: list[bytes] = field(default_factory=list)
    events: list[bytes] = field(default_factory=list)
    offset: int = 0
    length: int = 0


@dataclass
class LostChunk:
    """A chunk a tolerant read could not use: its byte range, why, and how many readable cycles
    came before it in file order (to name the cycle indexes it took with it)."""

    start: int
    end: int
    reason: str
    cycles_before: int = -1


class LogFile:
    """A birm log opened strictly: footer, summary, channels and schema version checked."""

    def __init__(self, path: str | Path, lost: list[LostChunk] | None = None) -> None:
        """``lost``: read tolerantly, appending each unusable chunk there instead of raising."""
        self.path = Path(path)
        self.lost = lost
        self.index_problems: list[str] = []
        """Read tolerantly: what is wrong with the summary's chunk index (chunks skipped)."""
        self.f = McapFile(path)
        self.truncation: TruncatedLogError | None = None
        """Read tolerantly: the file ends early (its complete records before are read)."""
        self.truncated_at: int | None = None
        """Read tolerantly: the offset of the record the end of the file cuts."""
        self._data_intact: bool | None = None
        self._run: tuple[dict[str, str] | None, dict[str, bytes], bool] | None = None
        self._known_ids: tuple[int, ...] | None = None
        self._known = np.zeros(0, np.bool_)
        try:
            footer = self._footer = self.f.footer()
            if footer is None:
                end = TruncatedLogError(
                    "the file ends without a footer (a crashed or unfinished recording); "
                    "`birm recover` salvages its complete cycles",
                    path,
                )
                if lost is None:
                    raise end
                self.truncation = end
            self.summary: Summary | None = None
            if footer is not None:
                try:
                    self.summary = self.f.summary(footer)
                except LogError as exc:
                    if lost is None:
                        raise
                    self.index_problems.append(f"{exc.message}; the records were scanned instead")
            self.schemas: dict[int, Schema] = {}
            self.channels: dict[int, Channel] = {}
            self.attachments: dict[str, bytes] = {}
            self.metadata: dict[str, dict[str, str]] = {}
            if self.summary is not None:
                self.schemas = dict(self.summary.schemas)
                self.channels = dict(self.summary.channels)
            self._linear: list[tuple[int, int, int]] | None = None
            if self.summary is None or not self.summary.chunk_indexes:
                self._linear_scan()
            else:
                self._chunk_order = self._check_chunk_index(self.summary.chunk_indexes)
            self.cycle_channel = self._find_channel(Topic.CYCLE, SchemaName.CYCLE)
            self.names_channel = self._optional_channel(Topic.NAMES)
            self.event_channel = self._optional_channel(Topic.EVENT)
        except BaseException:
            self.f.close()
            raise

    def close(self) -> None:
        self.f.close()

    def __enter__(self) -> LogFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- structure --------------------------------------------------------------------------
    def _linear_scan(self) -> None:
        """A file without chunk index: learn channels from the records themselves, keeping only
        where each chunk and message is (chunks are decompressed again, one at a time, when
        read: holding them all would take the file's inflated size in memory)."""
        self._linear = []
        for op, body, off in self._scan():
            if op == OP_CHUNK:
                try:
                    self._learn_chunk(decode_chunk(body, self.path, off))
                except LogError:
                    if self.lost is None:
                        raise  # read tolerantly, it fails again in its place in chunk_contents
                self._linear.append((op, off, len(body)))
            elif op in (OP_SCHEMA, OP_CHANNEL):
                self._learn(op, body, off)
            elif op == OP_MESSAGE:
                self._linear.append((op, off, len(body)))

    def _scan(self) -> Iterator[tuple[int, bytes, int]]:
        try:
            yield from self.f.scan()
        except TruncatedLogError as exc:
            if self.lost is None:
                raise
            self.truncated_at = exc.offset
            if self.truncation is None:
                self.truncation = exc

    def _check_chunk_index(self, indexes: list[ChunkIndex]) -> list[ChunkIndex]:
        """The summary's chunks in file order; a chunk listed twice or overlapping another
        (a forged or damaged index) would return its cycles twice, so it is refused (or, read
        tolerantly, reported and skipped)."""
        order: list[ChunkIndex] = []
        end = 0
        for ci in sorted(indexes, key=lambda c: c.chunk_start_offset):
            if ci.chunk_start_offset < end:
                msg = (
                    f"the summary lists the chunk at byte {ci.chunk_start_offset} twice or "
                    "overlapping another"
                )
                if self.lost is None:
                    raise CorruptLogError(msg, self.path, offset=ci.chunk_start_offset)
                self.index_problems.append(msg)
                continue
            order.append(ci)
            end = ci.chunk_start_offset + ci.chunk_length
        return order

    def _learn(self, op: int, body: bytes, off: int) -> None:
        if op == OP_SCHEMA:
            sc = parse_body(Schema, body, self.path, off)
            assert isinstance(sc, Schema)
            self.schemas.setdefault(sc.id, sc)
        else:
            ch = parse_body(Channel, body, self.path, off)
            assert isinstance(ch, Channel)
            self.channels.setdefault(ch.id, ch)

    def _learn_chunk(self, cd: ChunkData) -> None:
        for op, a, b in chunk_records(cd, self.path):
            if op in (OP_SCHEMA, OP_CHANNEL):
                self._learn(op, cd.data[a:b], cd.offset)

    def _find_channel(self, topic: str, schema_name: str) -> int:
        found = [c for c in self.channels.values() if c.topic == topic]
        if not found:
            raise MissingChannelError(
                f"no {topic} channel: not a birm log, or no cycles", self.path, topic=topic
            )
        ch = found[0]
        sc = self.schemas.get(ch.schema_id)
        if (
            sc is None
            or sc.name != schema_name
            or sc.encoding != SCHEMA_ENCODING
            or ch.message_encoding != MESSAGE_ENCODING
        ):
            raise NotBirmLogError(f"channel {topic} is not {schema_name} in protobuf", self.path)
        self.schema_version = check_schema_version(
            ch.metadata.get(CHANNEL_SCHEMA_VERSION_KEY), self.path
        )
        check_descriptor(sc.data, self.path)
        return ch.id

    def _optional_channel(self, topic: str) -> int | None:
        for c in self.channels.values():
            if c.topic == topic:
                return c.id
        return None

    # -- chunks -----------------------------------------------------------------------------
    def _skippable(self) -> set[int]:
        """Offsets of the chunks a strict read of the cycles, names and events may leave closed:
        the summary says they hold messages of other channels only (the Foxglove ones, which
        the recorder keeps in chunks of their own), and the data-section CRC vouches for their
        bytes, so skipping them misses no damage a chunk CRC would have caught. Empty when the
        log is read tolerantly, has no such chunk, or the CRC cannot vouch (then every chunk is
        read and checked, as it always was)."""
        foreign = self.foreign_chunks()
        if not foreign or self._footer is None:
            return set()
        if self._data_intact is None:
            self._data_intact = self.f.data_section_intact(self._footer)
        return foreign if self._data_intact else set()

    def foreign_chunks(self) -> set[int]:
        """Offsets of the chunks that, by the summary, hold messages of other channels than the
        cycles, names and events only (none when read tolerantly or without a summary)."""
        if self.lost is not None or self.summary is None or self._linear is not None:
            return set()
        wanted = {self.cycle_channel, self.names_channel, self.event_channel} - {None}
        return {
            ci.chunk_start_offset
            for ci in self._chunk_order
            if ci.message_index_offsets and not wanted.intersection(ci.message_index_offsets)
        }

    def chunk_contents(
        self, *, cycles_only: bool = False, reuse_buffers: bool = False
    ) -> Iterator[ChunkContent]:
        """Each chunk's messages in file order, one decompressed chunk held at a time (messages
        outside chunks come last, grouped into pieces of about BATCH_BYTES). ``cycles_only``:
        chunks without cycles, names or events may be skipped (``_skippable``).
        ``reuse_buffers``: every indexed chunk is read and decompressed into the same buffers,
        so a ``ChunkContent``'s ``data`` is valid only until the next one is yielded or the
        iteration ends (the buffers then serve the next read; its names and events are copies
        and stay valid)."""
        if self._linear is None:
            skip = self._skippable() if cycles_only else set()
            into = ChunkBuffers.lend() if reuse_buffers else None
            try:
                for ci in self._chunk_order:
                    if ci.chunk_start_offset in skip:
                        continue
                    got = self._tolerate(
                        ci.chunk_start_offset,
                        ci.chunk_length,
                        lambda ci=ci: self._split(self.f.chunk(ci, into)),  # type: ignore[misc]
                    )
                    if got is not None:
                        yield got
            finally:
                if into is not None:
                    into.give_back()
            return
        loose: list[bytes] = []
        size = 0
        for op, off, ln in self._linear:
            if op == OP_CHUNK:
                got = self._tolerate(
                    off,
                    9 + ln,
                    lambda off=off, ln=ln: self._split(  # type: ignore[misc]
                        decode_chunk(self.f.read_at(off + 9, ln), self.path, off)
                    ),
                )
                if got is not None:
                    yield got
            else:  # a message outside chunks: framed as a record of a synthetic chunk
                loose.append(b"\x05" + struct.pack("<Q", ln) + self.f.read_at(off + 9, ln))
                size += ln
                if size >= BATCH_BYTES:
                    yield self._split(ChunkData(0, b"".join(loose), 0, 0))
                    loose, size = [], 0
        if loose:
            yield self._split(ChunkData(0, b"".join(loose), 0, 0))

    def _tolerate(
        self, offset: int, length: int, read: Callable[[], ChunkContent]
    ) -> ChunkContent | None:
        try:
            cc = read()
        except LogError as exc:
            if self.lost is None:
                raise
            self.lost.append(LostChunk(offset, offset + length, exc.message))
            return None
        cc.offset, cc.length = offset, length
        return cc

    def _known_channels(self) -> NDArray[np.bool_]:
        """known[c]: channel c is defined (65536 entries), made once per set of channels (a
        linear scan learns channels chunk by chunk)."""
        ids = tuple(sorted(c for c in self.channels if 0 <= c < 1 << 16))
        if self._known_ids != ids:
            self._known = np.zeros(1 << 16, np.bool_)
            self._known[list(ids)] = True
            self._known_ids = ids
        return self._known

    def _split(self, cd: ChunkData | ChunkView) -> ChunkContent:
        data = cd.data
        names, events = self.names_channel, self.event_channel
        known = self._known_channels()
        status, bad, starts, ends, kinds, o_starts, o_ends = scan_messages(
            np.frombuffer(data, np.uint8),
            OP_MESSAGE,
            self.cycle_channel,
            -1 if names is None else names,
            -1 if events is None else events,
            known,
        )
        if status != SCAN_OK:
            why = {
                HEADER_PAST_END: "record header runs past its chunk",
                RECORD_PAST_END: "record runs past its chunk",
                MESSAGE_TOO_SHORT: "message record too short",
                UNKNOWN_CHANNEL: f"message on unknown channel {bad}",
            }[status]
            raise CorruptChunkError(why, self.path, offset=cd.offset)
        cc = ChunkContent(data, starts, ends)
        for kind, a, b in zip(kinds.tolist(), o_starts.tolist(), o_ends.tolist(), strict=True):
            (cc.names if kind == OTHER_NAMES else cc.events).append(bytes(data[a:b]))
        return cc

    # -- run description --------------------------------------------------------------------
    def run_records(
        self, *, attachments: bool = True
    ) -> tuple[dict[str, str] | None, dict[str, bytes]]:
        """The birm.run metadata and (unless ``attachments`` is False) the attachments
        (CRC-checked). Read from the file once per open log (a read asks three times: the
        joints, whether it is a field log, the measured columns), each caller given its own
        dicts; a read that fails is tried again, so each caller gets the error."""
        if self._run is None or (attachments and not self._run[2]):
            meta, atts = self._read_run_records(attachments)
            self._run = (meta, atts, attachments)
        meta, atts, _ = self._run
        return (None if meta is None else dict(meta)), (dict(atts) if attachments else {})

    def _read_run_records(
        self, attachments: bool
    ) -> tuple[dict[str, str] | None, dict[str, bytes]]:
        meta: dict[str, str] | None = None
        atts: dict[str, bytes] = {}
        if self.summary is not None and (
            self.summary.metadata_indexes or self.summary.attachment_indexes
        ):
            for mi in self.summary.metadata_indexes:
                if mi.name == Metadata.RUN:
                    _check_run_size(mi.length, self.path, mi.offset)
                    body = self.f.read_record(mi.offset, OP_METADATA, mi.length)
                    meta = _parse_metadata(body, self.path, mi.offset)[1]
            for ai in self.summary.attachment_indexes if attachments else ():
                body = self.f.read_record(ai.offset, OP_ATTACHMENT, ai.length)
                name, data = parse_attachment(body, self.path, ai.offset)
                atts[name] = data
            return meta, atts
        for op, body, off in self._scan():
            if op == OP_METADATA:
                name, items = _parse_metadata(body, self.path, off)
                if name == Metadata.RUN:
                    _check_run_size(len(body), self.path, off)
                    meta = items
            elif op == OP_ATTACHMENT and attachments:
                name, data = parse_attachment(body, self.path, off)
                atts[name] = data
        return meta, atts


def _check_run_size(length: int, path: Path, off: int) -> None:
    if length > MAX_RUN_BYTES:
        raise CorruptLogError(
            f"the {Metadata.RUN} metadata record is {length} bytes, over the limit of "
            f"{MAX_RUN_BYTES}",
            path,
            offset=off,
        )


def _parse_metadata(body: bytes, path: Path, off: int) -> tuple[str, dict[str, str]]:
    try:
        name, p = read_string(body, 0)
        items, p = read_map(body, p)
    except (struct.error, UnicodeDecodeError) as exc:
        raise CorruptLogError(f"malformed metadata record: {exc}", path, offset=off) from None
    return name, items


def parse_attachment(body: bytes, path: Path, off: int) -> tuple[str, bytes]:
    """The name and data of an Attachment record's body, its CRC checked (``CorruptLogError``
    if malformed or failing it)."""
    try:
        name, p = read_string(body, 16)
        _media, p = read_string(body, p)
        (n,) = struct.unpack_from("<Q", body, p)
        p += 8
        if p + n + 4 != len(body):
            raise struct.error("attachment length mismatch")
        data = body[p : p + n]
        (crc,) = struct.unpack_from("<I", body, p + n)
    except (struct.error, UnicodeDecodeError) as exc:
        raise CorruptLogError(f"malformed attachment: {exc}", path, offset=off) from None
    if crc != 0 and zlib.crc32(body[:-4]) != crc:
        raise CorruptLogError(f"attachment {name!r} fails its CRC", path, offset=off)
    return name, data
