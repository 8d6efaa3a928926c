"""Reading birm logs: pandas / Arrow tables, streaming records, the run description.

All readers are strict: a file that is truncated, fails a CRC, or is not a birm log of a
supported schema version raises a ``LogError`` subclass (``recover`` is the lenient path).
Cycles are returned in file order, which the recorder writes in index order.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
from google.protobuf.descriptor_pb2 import FileDescriptorProto, FileDescriptorSet
from google.protobuf.message import DecodeError
from mcap.records import Channel, ChunkIndex, Schema

from birm_logs.errors import (
    CorruptChunkError,
    CorruptLogError,
    LogError,
    MissingChannelError,
    NotBirmLogError,
    SchemaVersionError,
    TruncatedLogError,
)
from birm_logs.format.cycle_decoder import PAD, Columns, decode_fast, decode_reference
from birm_logs.format.names import (
    CHANNEL_SCHEMA_VERSION_KEY,
    MESSAGE_ENCODING,
    N_JOINTS,
    PLAN_STATUS_NAMES,
    SCHEMA_ENCODING,
    STATUS_NAMES,
    Attachment,
    Metadata,
    SchemaName,
    Topic,
)
from birm_logs.format.proto import cycle_pb2
from birm_logs.format.run_metadata import MAX_RUN_BYTES, check_schema_version, parse_run
from birm_logs.mcap.reader import (
    OP_ATTACHMENT,
    OP_CHANNEL,
    OP_CHUNK,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
    ChunkData,
    McapFile,
    Summary,
    chunk_records,
    decode_chunk,
    parse_body,
    read_map,
    read_string,
)
from planner.planners.cycle_record import CycleRecord, RunInfo

_MSG = struct.Struct("<HIQQ")
VECTOR_WIDTHS = {
    "q": N_JOINTS,
    "dq": N_JOINTS,
    "dq_cmd": N_JOINTS,
    "lower": N_JOINTS,
    "upper": N_JOINTS,
    "x": 3,
    "x_ref": 3,
    "xdot_ref": 3,
    "xdot_task": 3,
}
POSE_WIDTH = 7
LIST_FIELDS = ("a_rows", "b", "distances", "distance_points", "distance_obstacles", "active")
SCALARS_AFTER = (
    "iterations",
    "residual",
    "solve_time",
    "status",
    "kinetic_energy",
    "min_clearance",
)
STATUS_CATEGORIES = [*STATUS_NAMES.values(), "unknown"]
BATCH_BYTES = 4 << 20


@dataclass
class _ChunkContent:
    data: bytes
    starts: list[int] = field(default_factory=list)
    ends: list[int] = field(default_factory=list)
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


class _Log:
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
        try:
            footer = self.f.footer()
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

    def __enter__(self) -> _Log:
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
        _check_descriptor(sc.data, self.path)
        return ch.id

    def _optional_channel(self, topic: str) -> int | None:
        for c in self.channels.values():
            if c.topic == topic:
                return c.id
        return None

    # -- chunks -----------------------------------------------------------------------------
    def chunk_contents(self) -> Iterator[_ChunkContent]:
        """Each chunk's messages in file order, one decompressed chunk held at a time (messages
        outside chunks come last, grouped into pieces of about BATCH_BYTES)."""
        if self._linear is None:
            for ci in self._chunk_order:
                got = self._tolerate(
                    ci.chunk_start_offset,
                    ci.chunk_length,
                    lambda ci=ci: self._split(self.f.chunk(ci)),  # type: ignore[misc]
                )
                if got is not None:
                    yield got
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
        self, offset: int, length: int, read: Callable[[], _ChunkContent]
    ) -> _ChunkContent | None:
        try:
            cc = read()
        except LogError as exc:
            if self.lost is None:
                raise
            self.lost.append(LostChunk(offset, offset + length, exc.message))
            return None
        cc.offset, cc.length = offset, length
        return cc

    def _split(self, cd: ChunkData) -> _ChunkContent:
        cc = _ChunkContent(cd.data)
        data = cd.data
        cyc, names, events = self.cycle_channel, self.names_channel, self.event_channel
        unpack = _MSG.unpack_from
        for op, a, b in chunk_records(cd, self.path):
            if op == OP_MESSAGE:
                if b - a < 22:
                    raise CorruptChunkError("message record too short", self.path, offset=cd.offset)
                ch = unpack(data, a)[0]
                if ch == cyc:
                    cc.starts.append(a + 22)
                    cc.ends.append(b)
                elif ch == names:
                    cc.names.append(data[a + 22 : b])
                elif ch == events:
                    cc.events.append(data[a + 22 : b])
                elif ch not in self.channels:
                    raise CorruptChunkError(
                        f"message on unknown channel {ch}", self.path, offset=cd.offset
                    )
            elif op in (OP_SCHEMA, OP_CHANNEL) and self._linear is None:
                pass  # per-chunk copies of the summary's definitions
        return cc

    # -- run description --------------------------------------------------------------------
    def run_records(self) -> tuple[dict[str, str] | None, dict[str, bytes]]:
        """The birm.run metadata and the attachments (CRC-checked)."""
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
            for ai in self.summary.attachment_indexes:
                body = self.f.read_record(ai.offset, OP_ATTACHMENT, ai.length)
                name, data = _parse_attachment(body, self.path, ai.offset)
                atts[name] = data
            return meta, atts
        for op, body, off in self._scan():
            if op == OP_METADATA:
                name, items = _parse_metadata(body, self.path, off)
                if name == Metadata.RUN:
                    _check_run_size(len(body), self.path, off)
                    meta = items
            elif op == OP_ATTACHMENT:
                name, data = _parse_attachment(body, self.path, off)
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


def _parse_attachment(body: bytes, path: Path, off: int) -> tuple[str, bytes]:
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


def _expected_fields() -> dict[str, tuple[int, int, int]]:
    fdp = FileDescriptorProto()
    cycle_pb2.DESCRIPTOR.CopyToProto(fdp)
    (mt,) = [m for m in fdp.message_type if m.name == "Cycle"]
    return {f.name: (f.number, f.type, f.label) for f in mt.field}


_EXPECTED_FIELDS = _expected_fields()


def _check_descriptor(data: bytes, path: Path) -> None:
    """The log's embedded birm.Cycle must agree with ours on every field both define."""
    try:
        fds = FileDescriptorSet.FromString(data)
    except DecodeError:
        raise CorruptLogError("the birm.Cycle schema does not parse", path) from None
    for fd in fds.file:
        if fd.package != "birm":
            continue
        for mt in fd.message_type:
            if mt.name != "Cycle":
                continue
            for fld in mt.field:
                want = _EXPECTED_FIELDS.get(fld.name)
                got = (fld.number, fld.type, fld.label)
                if want is not None and want != got:
                    raise SchemaVersionError(
                        f"birm.Cycle field {fld.name!r} is {got} in the log, {want} here", path
                    )
            return
    raise NotBirmLogError("the schema data does not define birm.Cycle", path)


# --------------------------------------------------------------------------------------------
class _NameTable:
    def __init__(self) -> None:
        self.points: list[str] = []
        self.obstacles: list[str] = []

    def update(self, payloads: list[bytes], path: Path) -> None:
        for p in payloads:
            try:
                t = cycle_pb2.NameTable.FromString(p)
            except DecodeError:
                raise CorruptLogError("a birm.NameTable does not parse", path) from None
            for mine, theirs in (
                (self.points, list(t.robot_points)),
                (self.obstacles, list(t.obstacles)),
            ):
                k = min(len(mine), len(theirs))
                if mine[:k] != theirs[:k]:
                    raise CorruptLogError("birm.NameTable messages disagree", path)
                mine.extend(theirs[k:])


def _decode_batch(batch: list[_ChunkContent], path: Path) -> Columns:
    datas = [c.data for c in batch]
    base = np.cumsum([0] + [len(d) for d in datas[:-1]])
    starts = np.concatenate(
        [np.asarray(c.starts, np.int64) + b for c, b in zip(batch, base, strict=True)]
    )
    ends = np.concatenate(
        [np.asarray(c.ends, np.int64) + b for c, b in zip(batch, base, strict=True)]
    )
    buf = np.frombuffer(b"".join([*datas, bytes(PAD)]), np.uint8)
    cols = decode_fast(buf, starts, ends)
    if cols is None:
        payloads = [bytes(buf[s:e]) for s, e in zip(starts, ends, strict=True)]
        try:
            cols = decode_reference(payloads)
        except DecodeError:
            raise CorruptLogError("a birm.Cycle message does not parse", path) from None
    return cols


def _iter_columns(
    log: _Log, names: _NameTable, events: list[bytes] | None = None
) -> Iterator[Columns]:
    if log.lost is not None:
        yield from _iter_columns_tolerant(log, names, events, log.lost)
        return
    batch: list[_ChunkContent] = []
    size = 0
    for cc in log.chunk_contents():
        names.update(cc.names, log.path)
        if events is not None:
            events.extend(cc.events)
        if not cc.starts:
            continue
        batch.append(cc)
        size += len(cc.data)
        if size >= BATCH_BYTES:
            yield _decode_batch(batch, log.path)
            batch, size = [], 0
    if batch:
        yield _decode_batch(batch, log.path)


def _iter_columns_tolerant(
    log: _Log, names: _NameTable, events: list[bytes] | None, lost: list[LostChunk]
) -> Iterator[Columns]:
    """One chunk at a time, so a chunk whose records do not parse costs only itself and each
    loss knows how many cycles came before it."""
    cycles = 0
    for cc in log.chunk_contents():
        for loss in lost:
            if loss.cycles_before < 0:
                loss.cycles_before = cycles
        try:
            names.update(cc.names, log.path)
            cols = _decode_batch([cc], log.path) if cc.starts else None
        except LogError as exc:
            lost.append(LostChunk(cc.offset, cc.offset + cc.length, exc.message, cycles))
            continue
        if events is not None:
            events.extend(cc.events)
        if cols is not None:
            cycles += cols.n
            yield cols
    for loss in lost:
        if loss.cycles_before < 0:
            loss.cycles_before = cycles


def _read_columns(path: str | Path) -> tuple[Columns, _NameTable, int]:
    names = _NameTable()
    with _Log(path) as log:
        parts = list(_iter_columns(log, names))
        version = log.schema_version
    return Columns.concat(parts), names, version


# --------------------------------------------------------------------------------------------
def _fixed_columns(
    name: str, offsets: np.ndarray, values: np.ndarray, n: int, nominal: int
) -> list[tuple[str, pa.Array]]:
    counts = np.diff(offsets)
    width = max(nominal, int(counts.max()) if n else 0)
    if n and (counts == width).all():
        mat = values.reshape(n, width)
        return [(f"{name}_{i}", pa.array(np.ascontiguousarray(mat[:, i]))) for i in range(width)]
    mat = np.full((n, width), np.nan)
    mask = np.ones((n, width), bool)
    rows = np.repeat(np.arange(n), counts)
    cols = np.arange(values.size) - np.repeat(offsets[:-1], counts)
    mat[rows, cols] = values
    mask[rows, cols] = False
    return [(f"{name}_{i}", pa.array(mat[:, i], mask=mask[:, i])) for i in range(width)]


def _list_array(offsets: np.ndarray, values: pa.Array) -> pa.Array:
    if offsets[-1] < 2**31 - 1:
        return pa.ListArray.from_arrays(pa.array(offsets.astype(np.int32)), values)
    return pa.LargeListArray.from_arrays(pa.array(offsets), values)


def _names_array(ids: np.ndarray, table: list[str], what: str, path: Path) -> pa.Array:
    if ids.size and int(ids.max()) >= len(table):
        raise CorruptLogError(f"a {what} index is outside the name table", path)
    return pa.array(table, pa.string()).take(pa.array(ids.astype(np.int64)))


def columns_to_arrow(cols: Columns, names: _NameTable, path: Path, schema_version: int) -> pa.Table:
    n = cols.n
    out: list[tuple[str, pa.Array]] = [
        ("t", pa.array(cols.scalars["t"])),
        ("index", pa.array(cols.scalars["index"])),
    ]
    for name, width in VECTOR_WIDTHS.items():
        out += _fixed_columns(name, *cols.lists[name], n, width)
    for name in LIST_FIELDS:
        offsets, values = cols.lists[name]
        if name == "distance_points":
            arr = _names_array(values, names.points, "robot point", path)
        elif name == "distance_obstacles":
            arr = _names_array(values, names.obstacles, "obstacle", path)
        else:
            arr = pa.array(values)
        out.append((name, _list_array(offsets, arr)))
    status = cols.scalars["status"]
    codes = np.where(
        (status >= 0) & (status < len(STATUS_NAMES)), status, len(STATUS_NAMES)
    ).astype(np.int8)
    for name in SCALARS_AFTER:
        if name == "status":
            out.append(
                (name, pa.DictionaryArray.from_arrays(pa.array(codes), pa.array(STATUS_CATEGORIES)))
            )
        else:
            out.append((name, pa.array(cols.scalars[name])))
    out += _fixed_columns("base_pose", *cols.lists["base_pose"], n, POSE_WIDTH)
    plan_status = cols.scalars["plan_status"]
    if plan_status.size and (plan_status != 0).any():
        # a planner with a plan layer (ke-plan): its columns, absent from every other log
        out += _fixed_columns("plan_velocity", *cols.lists["plan_velocity"], n, N_JOINTS)
        out.append(("plan_version", pa.array(cols.scalars["plan_version"])))
        out.append(
            (
                "plan_status",
                pa.array([PLAN_STATUS_NAMES.get(int(v), "unknown") for v in plan_status]),
            )
        )
    table = pa.table(dict(out))
    return table.replace_schema_metadata(
        {"birm.schema_version": str(schema_version), "birm.source": str(path)}
    )


def read_cycles_arrow(path: str | Path) -> pa.Table:
    """One row per cycle: ``t``, ``index``, ``q_0``…``q_4``, … (see the module docs)."""
    cols, names, version = _read_columns(path)
    return columns_to_arrow(cols, names, Path(path), version)


def read_cycles(path: str | Path) -> pd.DataFrame:
    """One row per cycle as a DataFrame; list columns hold numpy arrays, ``status`` is a
    categorical of ok / relaxed / infeasible / error (unspecified / unknown if a writer
    left it unset or used a newer value)."""
    return read_cycles_arrow(path).to_pandas()


def iter_cycles_arrow(path: str | Path) -> Iterator[pa.Table]:
    """Stream the cycles table in consecutive pieces (one per few MB of chunks, bounded
    memory), each with the columns of ``read_cycles_arrow``; concatenated, they equal it
    (except that a ragged vector field may be wider in some pieces than in others)."""
    names = _NameTable()
    with _Log(path) as log:
        for cols in _iter_columns(log, names):
            yield columns_to_arrow(cols, names, log.path, log.schema_version)


def iter_cycles(path: str | Path) -> Iterator[CycleRecord]:
    """Stream the cycles as ``CycleRecord`` a batch of chunks at a time (bounded memory).
    Damage is raised when the stream reaches it, after the cycles before it."""
    names = _NameTable()
    with _Log(path) as log:
        for cols in _iter_columns(log, names):
            yield from _records(cols, names, log.path)


def _records(cols: Columns, names: _NameTable, path: Path) -> Iterator[CycleRecord]:
    s = cols.scalars
    lists = {k: (o.tolist(), v) for k, (o, v) in cols.lists.items()}
    t, index, it = s["t"].tolist(), s["index"].tolist(), s["iterations"].tolist()
    res, st, ke, mc = (
        s["residual"].tolist(),
        s["solve_time"].tolist(),
        s["kinetic_energy"].tolist(),
        s["min_clearance"].tolist(),
    )
    status = s["status"].tolist()
    plan_version, plan_status = s["plan_version"].tolist(), s["plan_status"].tolist()
    for i in range(cols.n):

        def arr(name: str, i: int = i) -> np.ndarray:
            o, v = lists[name]
            return v[o[i] : o[i + 1]].copy()

        a = arr("a_rows")
        if a.size % N_JOINTS:
            raise CorruptLogError(
                f"cycle {index[i]}: a_rows has {a.size} entries, not a multiple of {N_JOINTS}", path
            )
        try:
            dp = [names.points[j] for j in arr("distance_points").tolist()]
            do = [names.obstacles[j] for j in arr("distance_obstacles").tolist()]
        except IndexError:
            raise CorruptLogError("a distance name index is outside the name table", path) from None
        yield CycleRecord(
            t=t[i],
            index=index[i],
            q=arr("q"),
            dq=arr("dq"),
            dq_cmd=arr("dq_cmd"),
            lower=arr("lower"),
            upper=arr("upper"),
            x=arr("x"),
            x_ref=arr("x_ref"),
            xdot_ref=arr("xdot_ref"),
            xdot_task=arr("xdot_task"),
            a_rows=a.reshape(-1, N_JOINTS),
            b=arr("b"),
            distances=arr("distances"),
            distance_points=dp,
            distance_obstacles=do,
            active=arr("active").astype(int).tolist(),
            iterations=it[i],
            residual=res[i],
            solve_time=st[i],
            status=STATUS_NAMES.get(status[i], "unknown"),  # type: ignore[arg-type]
            kinetic_energy=ke[i],
            base_pose=arr("base_pose"),
            min_clearance=mc[i],
            plan_velocity=arr("plan_velocity"),
            plan_version=plan_version[i],
            plan_status=PLAN_STATUS_NAMES.get(plan_status[i], "unknown"),
        )


def read_run(path: str | Path) -> RunInfo:
    """The run description: ``birm.run`` metadata plus the robot.urdf and scenario.toml
    attachments, as a ``planner.planners.cycle_record.RunInfo``."""
    with _Log(path) as log:
        return log_run(log)


def log_run(log: _Log) -> RunInfo:
    """``read_run`` of an open log (read tolerantly, the records before a cut count)."""
    path = log.path
    meta, atts = log.run_records()
    if meta is None:
        raise NotBirmLogError(f"no {Metadata.RUN} metadata record", path)
    for name in (Attachment.URDF, Attachment.SCENARIO):
        if name not in atts:
            raise NotBirmLogError(f"no {name} attachment", path)
    try:
        urdf = atts[Attachment.URDF].decode("utf-8")
        scenario = atts[Attachment.SCENARIO].decode("utf-8")
    except UnicodeDecodeError:
        raise CorruptLogError("an attachment is not UTF-8 text", path) from None
    return parse_run(meta, urdf, scenario, path)


def read_events(path: str | Path) -> pd.DataFrame:
    """The /birm/event messages: columns t, index, level, text."""
    events: list[bytes] = []
    names = _NameTable()
    with _Log(path) as log:
        for cc in log.chunk_contents():
            names.update(cc.names, log.path)
            events.extend(cc.events)
    rows = []
    levels = {
        v.number: v.name.removeprefix("LEVEL_").lower()
        for v in cycle_pb2.Event.Level.DESCRIPTOR.values
    }
    for p in events:
        try:
            e = cycle_pb2.Event.FromString(p)
        except DecodeError:
            raise CorruptLogError("a birm.Event does not parse", path) from None
        rows.append(
            {"t": e.t, "index": e.index, "level": levels.get(e.level, "unknown"), "text": e.text}
        )
    return pd.DataFrame(rows, columns=["t", "index", "level", "text"])


def export_parquet(path: str | Path, out: str | Path) -> Path:
    """Write the cycles table of ``path`` to the Parquet file ``out`` (zstd), with the run
    description in the file's key-value metadata (``birm.run.*``). Returns ``out``."""
    import pyarrow.parquet as pq

    from birm_logs.io.outputs import atomic_output, refuse_inputs_as_outputs

    refuse_inputs_as_outputs([path], [out])
    table = read_cycles_arrow(path)
    meta = dict(table.schema.metadata or {})
    with _Log(path) as log:
        log_run(log)  # a missing or broken run description is refused, as by every reader
        run, _ = log.run_records()
    for k, v in (run or {}).items():
        meta[f"birm.run.{k}".encode()] = v.encode()
    table = table.replace_schema_metadata(meta)
    out = Path(out)
    try:
        with atomic_output(out) as tmp:
            pq.write_table(table, tmp, compression="zstd")
    except OSError as exc:
        raise LogError(f"cannot write {out}: {exc.strerror or exc}", path) from None
    return out


_ = json
