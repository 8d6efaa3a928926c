"""The recorder keeps the Foxglove channels in chunks of their own (McapFileWriter.keep_apart):
every chunk holds birm channels only or Foxglove channels only, each self-contained; other
readers (mcap, mcap-protobuf) read every message; birm's strict readers leave the Foxglove
chunks closed when the data-section CRC vouches for them, and a damaged one still fails the
read as any damaged chunk always did."""

from __future__ import annotations

import math
import struct
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Channel
from mcap_protobuf.decoder import DecoderFactory

import birm_logs
from birm_logs.format.names import FoxgloveTopic, Topic
from birm_logs.mcap.reader import OP_CHANNEL, OP_MESSAGE, McapFile, chunk_records, parse_body
from birm_logs.testing import synthetic_cycles, synthetic_run_info

CYCLES = 300
FOXGLOVE = {
    FoxgloveTopic.TF,
    FoxgloveTopic.SCENE,
    FoxgloveTopic.JOINT_STATES,
    FoxgloveTopic.ROBOT_DESCRIPTION,
    FoxgloveTopic.LOG,
}
BIRM = {str(Topic.CYCLE), str(Topic.NAMES), str(Topic.EVENT)}


@pytest.fixture
def log(tmp_path: Path) -> Path:
    path = tmp_path / "apart.mcap"
    with birm_logs.Recorder(
        path, synthetic_run_info(), watchdog=False, flush_interval_s=math.inf
    ) as rec:
        for r in synthetic_cycles(CYCLES):
            rec.write(r)
            if r.index == 120:
                rec.event("half way")
            if (r.index + 1) % 100 == 0:
                rec.flush()
    return path


def _chunk_topics(path: Path) -> list[tuple[int, set[str]]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    topics = {c.id: c.topic for c in summary.channels.values()}
    return [
        (ci.chunk_start_offset, {topics[c] for c in ci.message_index_offsets})
        for ci in summary.chunk_indexes
    ]


def test_each_chunk_holds_birm_or_foxglove_channels_and_declares_them(log: Path) -> None:
    chunks = _chunk_topics(log)
    assert len(chunks) == 6  # three flushes, each a birm chunk and a Foxglove chunk
    with McapFile(log) as f:
        footer = f.footer()
        assert footer is not None
        summary = f.summary(footer)
        assert summary is not None
        for ci in summary.chunk_indexes:
            cd = f.chunk(ci)
            declared: dict[int, str] = {}
            used: set[int] = set()
            for op, a, b in chunk_records(cd, log):
                if op == OP_CHANNEL:
                    ch = parse_body(Channel, cd.data[a:b], log, 0)
                    declared[ch.id] = ch.topic  # type: ignore[attr-defined]
                elif op == OP_MESSAGE:
                    used.add(struct.unpack_from("<H", cd.data, a)[0])
            side = BIRM if Topic.CYCLE in declared.values() else FOXGLOVE
            assert set(declared.values()) <= side  # only its side's channels
            assert used <= set(declared)  # self-contained: every message's channel declared


def test_other_readers_read_every_message_in_time_order(log: Path) -> None:
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        stats = reader.get_summary().statistics  # type: ignore[union-attr]
        seen: Counter[str] = Counter()
        last = -1
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert message.log_time >= last
            last = message.log_time
            assert decoded is not None
            seen[channel.topic] += 1
    assert seen[Topic.CYCLE] == CYCLES and seen[FoxgloveTopic.TF] >= CYCLES
    assert seen[FoxgloveTopic.JOINT_STATES] == CYCLES
    assert sum(seen.values()) == stats.message_count  # type: ignore[union-attr]


def test_the_strict_read_leaves_the_foxglove_chunks_closed(
    log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    opened: list[int] = []
    chunk = McapFile.chunk

    def counting(self: McapFile, index: object, *into: object) -> object:
        opened.append(index.chunk_start_offset)  # type: ignore[attr-defined]
        return chunk(self, index, *into)  # type: ignore[arg-type]

    monkeypatch.setattr(McapFile, "chunk", counting)
    table = birm_logs.read_cycles_arrow(log)
    assert table.num_rows == CYCLES and table.column("index").to_pylist() == list(range(CYCLES))
    assert list(birm_logs.read_events(log)["text"]).count("half way") == 1
    birm = {off for off, topics in _chunk_topics(log) if topics <= BIRM}
    assert opened and set(opened) <= birm
    opened.clear()
    assert birm_logs.check(log).ok  # check reads every chunk
    assert set(opened) == {off for off, _ in _chunk_topics(log)}


def test_a_damaged_foxglove_chunk_fails_the_strict_read(log: Path, tmp_path: Path) -> None:
    off = next(o for o, topics in _chunk_topics(log) if topics <= FOXGLOVE and o > 100)
    with McapFile(log) as f:
        footer = f.footer()
        assert footer is not None
        summary = f.summary(footer)
    assert summary is not None
    (ci,) = [c for c in summary.chunk_indexes if c.chunk_start_offset == off]
    blob = bytearray(log.read_bytes())
    blob[off + ci.chunk_length - 20] ^= 0xFF  # inside the compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(blob))
    with pytest.raises(birm_logs.CorruptChunkError) as err:
        birm_logs.read_cycles_arrow(bad)
    assert err.value.offset == off
    assert not birm_logs.check(bad).ok
