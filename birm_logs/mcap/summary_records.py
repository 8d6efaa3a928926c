"""The records of a summary section parsed into a `Summary`, the parse kept for the summary
bytes it came from (`summary_of`).

Why kept: parsing a summary takes mcap's stream reader ~20 Python calls a record (its schemas,
channels, statistics and indexes: ~0.2-0.35 ms for a 6000-cycle Bridge-I log, a tenth of a
short log's read), and reading a log again, or another log of the same run, meets the same
bytes. The key is the section's bytes themselves (compared whole on a hit), so a changed file
is parsed afresh, never served another's records; only parses that succeed are kept, so an
error always names its own log and offset. Each caller gets its own copy of every record and
of their dicts (a caller may change them), never the kept ones.

Memory: the last KEPT sections and their records, about twice a section's bytes each (~15 KB
for a 6000-cycle log, ~60 KB for a 100,000-cycle one).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import (
    AttachmentIndex,
    Channel,
    ChunkIndex,
    MetadataIndex,
    Schema,
    Statistics,
)

from birm_logs.mcap.constants import (
    OP_ATTACHMENT_INDEX,
    OP_CHANNEL,
    OP_CHUNK_INDEX,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
)
from birm_logs.mcap.kept import Kept
from birm_logs.mcap.record_bodies import chunk_index, iter_records, parse_body

KEPT = 8
"""Summary sections kept (a process reading a few logs over and over)."""


@dataclass
class Summary:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    statistics: Statistics | None = None
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    attachment_indexes: list[AttachmentIndex] = field(default_factory=list)
    metadata_indexes: list[MetadataIndex] = field(default_factory=list)


def _record_copy(record: object) -> object:
    """The record with its own dicts (channel metadata, message counts, message index offsets);
    its other fields are ints, strings and bytes. (``copy.copy`` takes ~3 us a record, a parse
    of the summary's ~50 almost as long as parsing them.)"""
    out = object.__new__(type(record))
    values = record.__dict__.copy()
    for name, value in values.items():
        if type(value) is dict:
            values[name] = value.copy()
    out.__dict__ = values
    return out


def _copy(s: Summary) -> Summary:
    def each(records: list) -> list:  # type: ignore[type-arg]
        return [_record_copy(r) for r in records]

    return Summary(
        {k: _record_copy(v) for k, v in s.schemas.items()},  # type: ignore[misc]
        {k: _record_copy(v) for k, v in s.channels.items()},  # type: ignore[misc]
        None if s.statistics is None else _record_copy(s.statistics),  # type: ignore[arg-type]
        each(s.chunk_indexes),
        each(s.attachment_indexes),
        each(s.metadata_indexes),
    )


_kept: Kept[bytes, Summary] = Kept(KEPT)


def summary_of(data: bytes, path: Path, base: int) -> Summary:
    """The summary section ``data`` (at file offset ``base``, its CRC already checked) as a
    `Summary` (CorruptLogError for a malformed record)."""
    kept = _kept.get(data)
    if kept is None:
        kept = _parse(data, path, base)
        _kept.put(data, kept)
    return _copy(kept)


def clear() -> None:
    """Forget the kept summaries (a process's first read, for the benchmark)."""
    _kept.clear()


def _parse(data: bytes, path: Path, base: int) -> Summary:
    s = Summary()
    for op, body, off in iter_records(data, 0, len(data), path, base):
        if op == OP_SCHEMA:
            sc = parse_body(Schema, body, path, off)
            assert isinstance(sc, Schema)
            s.schemas[sc.id] = sc
        elif op == OP_CHANNEL:
            ch = parse_body(Channel, body, path, off)
            assert isinstance(ch, Channel)
            s.channels[ch.id] = ch
        elif op == OP_STATISTICS:
            st = parse_body(Statistics, body, path, off)
            assert isinstance(st, Statistics)
            s.statistics = st
        elif op == OP_CHUNK_INDEX:
            s.chunk_indexes.append(chunk_index(body, path, off))
        elif op == OP_ATTACHMENT_INDEX:
            ai = parse_body(AttachmentIndex, body, path, off)
            assert isinstance(ai, AttachmentIndex)
            s.attachment_indexes.append(ai)
        elif op == OP_METADATA_INDEX:
            mi = parse_body(MetadataIndex, body, path, off)
            assert isinstance(mi, MetadataIndex)
            s.metadata_indexes.append(mi)
    return s
