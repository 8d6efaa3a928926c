"""``recover``: salvage the complete, CRC-valid chunks and the run description of a damaged
log into a new, valid, indexed log."""

from __future__ import annotations

import mmap
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from google.protobuf.message import DecodeError
from mcap.records import Channel, Schema

from birm_logs.errors import CorruptChunkError, CorruptLogError, LogError, NotBirmLogError
from birm_logs.format.foxglove_run import FoxgloveRun
from birm_logs.format.names import (
    COMPRESSION,
    VERSION,
    Attachment,
    FoxgloveTopic,
    Metadata,
    Topic,
)
from birm_logs.format.proto import cycle_pb2
from birm_logs.format.run_metadata import parse_run, start_time_ns
from birm_logs.io.cycle_columns import NameTable, iter_columns
from birm_logs.io.log_file import LogFile, parse_attachment
from birm_logs.io.outputs import atomic_output, refuse_inputs_as_outputs
from birm_logs.mcap.reader import (
    OP_ATTACHMENT,
    OP_CHANNEL,
    OP_CHUNK,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_SCHEMA,
    ChunkData,
    McapFile,
    chunk_records,
    decode_chunk,
    parse_body,
    read_map,
    read_string,
)
from birm_logs.mcap.writer import McapFileWriter

_MAX_LISTED = 5
"""Missing index ranges named in the summary."""


@dataclass
class RecoverReport:
    """What ``recover`` salvaged and what was lost."""

    source: Path
    out: Path
    cycles: int = 0
    chunks_recovered: int = 0
    chunks_lost: int = 0
    chunks_cut: int = 0
    """Chunks whose checksum held but a record did not parse: kept up to that record."""
    bytes_lost: list[tuple[int, int]] = field(default_factory=list)
    """Byte ranges [start, end) of the source that held nothing salvageable."""
    missing_indexes: list[tuple[int, int]] = field(default_factory=list)
    """Inclusive ranges of cycle indexes absent between the first and last recovered."""
    first_index: int | None = None
    last_index: int | None = None
    had_summary: bool = False
    lost_run_records: list[str] = field(default_factory=list)
    """``birm.run``, ``robot.urdf``, ``scenario.toml`` when they could not be salvaged."""

    @property
    def lossless(self) -> bool:
        return not (
            self.chunks_lost or self.chunks_cut or self.missing_indexes or self.lost_run_records
        )

    def summary(self) -> str:
        lines = [
            f"{self.source} -> {self.out}: {self.cycles} cycles in "
            f"{self.chunks_recovered} chunks (indexes {self.first_index}..{self.last_index})"
        ]
        if self.had_summary:
            lines.append("  the source had a valid summary")
        if self.chunks_lost:
            lines.append(f"  {self.chunks_lost} damaged chunk(s) dropped")
        if self.chunks_cut:
            lines.append(
                f"  {self.chunks_cut} chunk(s) with a malformed record kept up to that record"
            )
        if self.bytes_lost:
            total = sum(b - a for a, b in self.bytes_lost)
            lines.append(f"  {total} bytes in {len(self.bytes_lost)} range(s) unreadable")
        if self.missing_indexes:
            lines.append(
                "  missing cycle indexes: "
                + ", ".join(f"{a}..{b}" for a, b in self.missing_indexes[:_MAX_LISTED])
            )
        for name in self.lost_run_records:
            lines.append(f"  lost: {name}")
        return "\n".join(lines)


def _valid_records(cd: ChunkData, src: Path) -> tuple[list[tuple[int, int, int]], bool]:
    """The records of a chunk up to the first malformed one (after it the rest of the chunk
    cannot be framed), and whether one was malformed."""
    good: list[tuple[int, int, int]] = []
    try:
        for op, a, b in chunk_records(cd, src):
            body = cd.data[a:b]
            if op == OP_SCHEMA:
                parse_body(Schema, body, src, cd.offset)
            elif op == OP_CHANNEL:
                parse_body(Channel, body, src, cd.offset)
            elif op == OP_MESSAGE and len(body) < 22:
                raise CorruptChunkError("message record too short", src, offset=cd.offset)
            good.append((op, a, b))
    except LogError:
        return good, True
    return good, False


def _parses(payload: bytes, names: bool) -> bool:
    try:
        (cycle_pb2.NameTable if names else cycle_pb2.Cycle).FromString(payload)
    except DecodeError:
        return False
    return True


_MARKERS = (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4")
_CHUNK_MARK_AT = 9 + 28  # offset of the compression string inside a Chunk record


@dataclass
class _Salvage:
    chunks: list[ChunkData] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[tuple[str, str, bytes, int, int]] = field(default_factory=list)
    lost_chunks: int = 0
    covered: list[tuple[int, int]] = field(default_factory=list)


def recover(path: str | Path, out: str | Path, *, compression: str = COMPRESSION) -> RecoverReport:
    """Salvage every complete, CRC-valid chunk (and the run description) of a truncated or
    damaged log into a new, valid, indexed log ``out``, and report what was lost.

    Chunks are found by scanning for their headers, so damage anywhere (a missing summary, a
    cut mid-chunk, a corrupt chunk, a damaged record between chunks) only costs the chunks it
    touches: birm chunks carry their own schema, channel and name-table records. ``out``'s
    chunks are compressed with ``compression`` whatever the source's were.
    """
    src, dst = Path(path), Path(out)
    refuse_inputs_as_outputs([src], [dst])
    rep = RecoverReport(src, dst)
    summary_start = None
    with McapFile(src) as f:
        footer = f.footer()
        if footer is not None:
            try:
                rep.had_summary = f.summary(footer) is not None
                summary_start = footer.summary_start or None
            except LogError:
                rep.had_summary = False
        sv = _salvage(f)
        size = f.size
    with atomic_output(dst) as tmp:
        _write_salvage(sv, rep, src, tmp, compression)
        if rep.cycles == 0:
            # an empty "recovered" log would pass for data; the previous `out`, if any, stays
            raise NotBirmLogError(
                "no birm cycle could be salvaged (not a birm log, or every chunk is damaged); "
                "nothing written",
                src,
            )
    rep.bytes_lost = _gaps(sv.covered, size, summary_start)
    return rep


def _salvage(f: McapFile) -> _Salvage:
    sv = _Salvage()
    with open(f.path, "rb") as fh:
        if f.size == 0:
            return sv
        mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            _scan_chunks(mm, f, sv)
            _scan_run_records(mm, f, sv)
        finally:
            mm.close()
    return sv


def _scan_chunks(mm: mmap.mmap, f: McapFile, sv: _Salvage) -> None:
    candidates: set[int] = set()
    for marker in _MARKERS:
        p = mm.find(marker, 0)
        while p != -1:
            candidates.add(p - _CHUNK_MARK_AT)
            p = mm.find(marker, p + 1)
    end_ok = 0
    for start in sorted(candidates):
        if start < 8 or start < end_ok:
            continue
        if mm[start] != OP_CHUNK:
            continue
        (ln,) = struct.unpack_from("<Q", mm, start + 1)
        if start + 9 + ln > f.size:
            sv.lost_chunks += 1  # cut mid-chunk
            continue
        try:
            cd = decode_chunk(bytes(mm[start + 9 : start + 9 + ln]), f.path, start)
        except LogError:
            sv.lost_chunks += 1
            continue
        sv.chunks.append(cd)
        end_ok = start + 9 + ln
        # the chunk's message index records follow it; they are rebuilt, not lost
        while end_ok + 9 <= f.size and mm[end_ok] == OP_MESSAGE_INDEX:
            (mln,) = struct.unpack_from("<Q", mm, end_ok + 1)
            if end_ok + 9 + mln > f.size:
                break
            end_ok += 9 + mln
        sv.covered.append((start, end_ok))


def _scan_run_records(mm: mmap.mmap, f: McapFile, sv: _Salvage) -> None:
    # metadata: opcode, length, name string "birm.run", map
    name = Metadata.RUN.encode()
    pat = struct.pack("<I", len(name)) + name
    p = mm.find(pat)
    while p != -1:
        start = p - 9
        if start >= 8 and mm[start] == OP_METADATA:
            (ln,) = struct.unpack_from("<Q", mm, start + 1)
            if start + 9 + ln <= f.size:
                body = bytes(mm[start + 9 : start + 9 + ln])
                try:
                    got, q = read_string(body, 0)
                    items, q = read_map(body, q)
                    if q == len(body) and got == Metadata.RUN:
                        sv.metadata.setdefault(got, items)
                        sv.covered.append((start, start + 9 + ln))
                except (struct.error, UnicodeDecodeError):
                    pass
        p = mm.find(pat, p + 1)
    # attachments: opcode, length, log_time, create_time, name string ...
    for att in ("robot.urdf", "scenario.toml"):
        nb = att.encode()
        pat = struct.pack("<I", len(nb)) + nb
        p = mm.find(pat)
        while p != -1:
            start = p - 9 - 16
            if start >= 8 and mm[start] == OP_ATTACHMENT:
                (ln,) = struct.unpack_from("<Q", mm, start + 1)
                if start + 9 + ln <= f.size:
                    body = bytes(mm[start + 9 : start + 9 + ln])
                    try:
                        got, data = parse_attachment(body, f.path, start)
                        lt, ct = struct.unpack_from("<QQ", body, 0)
                        _, q = read_string(body, 16)
                        media, _ = read_string(body, q)
                        if got == att and all(a[0] != att for a in sv.attachments):
                            sv.attachments.append((got, media, data, lt, ct))
                            sv.covered.append((start, start + 9 + ln))
                    except LogError:
                        pass
            p = mm.find(pat, p + 1)


def _write_salvage(
    sv: _Salvage, rep: RecoverReport, src: Path, dst: Path, compression: str
) -> None:
    w = McapFileWriter(
        dst, library=f"birm_logs/{VERSION} recover", compression=compression, background=False
    )
    try:
        for name, media, data, lt, ct in sv.attachments:
            w.add_attachment(name, media, data, lt, ct)
        for name, items in sv.metadata.items():
            w.add_metadata(name, items)
        schema_ids: dict[tuple[str, str, bytes], int] = {}
        channel_ids: dict[tuple[str, str, int, tuple[tuple[str, str], ...]], int] = {}
        names_new: int | None = None
        cycle_new: int | None = None
        topics: dict[int, str] = {}
        copied: set[int] = set()
        indexes: list[int] = []
        for cd in sv.chunks:
            local_schema: dict[int, int] = {}
            local_channel: dict[int, int] = {}
            records, cut = _valid_records(cd, src)
            rep.chunks_cut += cut
            for op, a, b in records:
                body = cd.data[a:b]
                if op == OP_SCHEMA:
                    sc = parse_body(Schema, body, src, cd.offset)
                    assert isinstance(sc, Schema)
                    key = (sc.name, sc.encoding, sc.data)
                    if key not in schema_ids:
                        schema_ids[key] = w.register_schema(*key)
                    local_schema[sc.id] = schema_ids[key]
                elif op == OP_CHANNEL:
                    ch = parse_body(Channel, body, src, cd.offset)
                    assert isinstance(ch, Channel)
                    sid = local_schema.get(ch.schema_id, 0)
                    ckey = (ch.topic, ch.message_encoding, sid, tuple(sorted(ch.metadata.items())))
                    if ckey not in channel_ids:
                        channel_ids[ckey] = w.register_channel(ckey[0], ckey[1], sid, dict(ckey[3]))
                    local_channel[ch.id] = channel_ids[ckey]
                    topics[channel_ids[ckey]] = ckey[0]
                    if ckey[0] == Topic.NAMES:
                        names_new = channel_ids[ckey]
                    if ckey[0] == Topic.CYCLE:
                        cycle_new = channel_ids[ckey]
                elif op == OP_MESSAGE:
                    cid, seq, lt, pt = struct.unpack_from("<HIQQ", body, 0)
                    new = local_channel.get(cid)
                    if new is None:
                        continue  # its channel record was lost with an earlier chunk
                    payload = body[22:]
                    if new in (names_new, cycle_new) and not _parses(payload, new == names_new):
                        # checksum-valid but meaningless: it and the rest of its chunk go
                        rep.chunks_cut += 1
                        break
                    if new == names_new:
                        w.set_prologue(new, payload)
                        if w.chunk_open:
                            w.add_message(new, lt, pt, payload, seq)
                        continue
                    w.add_message(new, lt, pt, payload, seq)
                    copied.add(new)
            rep.chunks_recovered += 1
        _restore_foxglove_statics(
            w, sv, {t: c for c, t in topics.items()}, {topics[c] for c in copied}
        )
        w.finish()
    except BaseException:
        w.abort()
        raise
    rep.chunks_lost = sv.lost_chunks
    for name in (Metadata.RUN, "robot.urdf", "scenario.toml"):
        if name not in sv.metadata and all(a[0] != name for a in sv.attachments):
            rep.lost_run_records.append(name)
    # what the new file holds
    if cycle_new is not None:
        try:
            names = NameTable()
            with LogFile(dst) as log:
                for cols in iter_columns(log, names):
                    indexes.extend(cols.scalars["index"].tolist())
        except LogError as exc:  # pragma: no cover - the file was just written
            raise CorruptLogError(f"recovered file does not read back: {exc.message}", dst) from exc
    rep.cycles = len(indexes)
    if indexes:
        k = np.array(indexes, np.int64)
        rep.first_index, rep.last_index = int(k[0]), int(k[-1])
        d = np.diff(k)
        rep.missing_indexes = [(int(k[g]) + 1, int(k[g + 1]) - 1) for g in np.flatnonzero(d > 1)]


def _restore_foxglove_statics(
    w: McapFileWriter, sv: _Salvage, channels: dict[str, int], copied: set[str]
) -> None:
    """The Foxglove messages a log carries once, in its first chunk (the URDF, the static scene,
    the fixed links on /tf), rebuilt from the salvaged run description when that chunk was lost
    (its /robot_description channel is there, without its message)."""
    if (
        FoxgloveTopic.ROBOT_DESCRIPTION not in channels
        or FoxgloveTopic.ROBOT_DESCRIPTION in copied
        or Metadata.RUN not in sv.metadata
    ):
        return
    files = {a[0]: a[2].decode("utf-8", "replace") for a in sv.attachments}
    items = sv.metadata[Metadata.RUN]
    try:
        info = parse_run(items, files[Attachment.URDF], files.get(Attachment.SCENARIO, ""))
        t0 = start_time_ns(items)
        statics = FoxgloveRun(info).static_messages(t0)
    except (LogError, KeyError, ValueError):
        return  # not a run description birm can rebuild them from: the log stays without them
    for topic, data in statics:
        cid = channels.get(topic)
        if cid is not None:
            w.add_message(cid, t0, t0, data)


def _gaps(
    covered: list[tuple[int, int]], size: int, summary_start: int | None
) -> list[tuple[int, int]]:
    """Byte ranges of the data section outside every salvaged record (the header, and the
    summary that is rebuilt anyway, do not count)."""
    spans = sorted(covered)
    end = summary_start if summary_start else size
    gaps = []
    prev = min([a for a, _ in spans] + [end])
    prev = min(prev, 8 + 64) if spans else 8
    for a, b in spans:
        if a > prev:
            gaps.append((prev, a))
        prev = max(prev, b)
    if end - prev > 13:  # a DataEnd record is 13 bytes
        gaps.append((prev, end))
    return gaps
