"""`recover` salvages per chunk and per record, says what was lost, and never writes a 0-cycle
file (nor touches an earlier file at its output) from a file with no birm cycles."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest
import zstandard
from mcap.records import Channel

import birm_logs
from birm_logs.format.names import Topic
from birm_logs.format.proto import cycle_pb2
from birm_logs.io.outputs import find_partials
from birm_logs.mcap.reader import (
    OP_CHANNEL,
    OP_MESSAGE,
    McapFile,
    chunk_records,
    decode_chunk,
    parse_body,
)
from birm_logs.testing import synthetic_cycles, synthetic_run_info

CHUNKS = 4
PER_CHUNK = 50


@pytest.fixture
def log(tmp_path: Path) -> Path:
    path = tmp_path / "four-chunks.mcap"
    with birm_logs.Recorder(path, synthetic_run_info(), watchdog=False) as rec:
        for r in synthetic_cycles(CHUNKS * PER_CHUNK):
            rec.write(r)
            if (r.index + 1) % PER_CHUNK == 0:
                rec.flush()
    return path


def _chunks(path: Path) -> list[tuple[int, int]]:
    """The chunks holding cycles (the Foxglove channels are in chunks of their own)."""
    with McapFile(path) as f:
        footer = f.footer()
        assert footer is not None
        summary = f.summary(footer)
        assert summary is not None
        (cycle,) = [c.id for c in summary.channels.values() if c.topic == Topic.CYCLE]
        return [
            (c.chunk_start_offset, c.chunk_length)
            for c in summary.chunk_indexes
            if cycle in c.message_index_offsets
        ]


def _cycle_messages(data: bytes) -> list[tuple[int, int, int]]:
    """(record start, body start, cycle index) of each cycle message in decompressed chunk data."""
    found = []
    cycle_channel = None
    cd = type("C", (), {"data": data, "offset": 0})
    for op, a, b in chunk_records(cd, Path("x")):  # type: ignore[arg-type]
        if op == OP_CHANNEL:
            ch = parse_body(Channel, data[a:b], Path("x"), 0)
            if ch.topic == Topic.CYCLE:  # type: ignore[attr-defined]
                cycle_channel = ch.id  # type: ignore[attr-defined]
        elif op == OP_MESSAGE and struct.unpack_from("<H", data, a)[0] == cycle_channel:
            found.append((a - 9, a, cycle_pb2.Cycle.FromString(data[a + 22 : b]).index))
    return found


def _rewrite_chunk(path: Path, which: int, edit: object) -> bytes:
    """The file with chunk ``which`` decompressed, edited (``edit(data) -> data``), recompressed
    with a valid CRC: damage a checksum cannot see."""
    blob = path.read_bytes()
    start, length = _chunks(path)[which]
    cd = decode_chunk(blob[start + 9 : start + length], path, start)
    data = edit(cd.data)  # type: ignore[operator]
    comp = zstandard.ZstdCompressor().compress(data)
    body = (
        struct.pack(
            "<QQQI", cd.message_start_time, cd.message_end_time, len(data), zlib.crc32(data)
        )
        + struct.pack("<I", 4)
        + b"zstd"
        + struct.pack("<Q", len(comp))
        + comp
    )
    chunk = struct.pack("<BQ", 6, len(body)) + body
    return blob[:start] + chunk + blob[start + length :]


def test_a_bad_chunk_costs_only_itself(log: Path, tmp_path: Path) -> None:
    blob = bytearray(log.read_bytes())
    start, length = _chunks(log)[1]
    blob[start + length - 20] ^= 0xFF  # inside the compressed data: CRC or zstd fails
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(blob))
    rep = birm_logs.recover(bad, tmp_path / "rec.mcap")
    got = sorted(birm_logs.read_cycles(tmp_path / "rec.mcap")["index"])
    lost = set(range(PER_CHUNK, 2 * PER_CHUNK))
    assert got == sorted(set(range(CHUNKS * PER_CHUNK)) - lost)
    # every other chunk is recovered: the other cycle chunks and the Foxglove ones
    with McapFile(log) as f:
        summary = f.summary(f.footer())  # type: ignore[arg-type]
    assert summary is not None
    assert rep.chunks_lost == 1 and rep.chunks_recovered == len(summary.chunk_indexes) - 1
    assert rep.missing_indexes == [(PER_CHUNK, 2 * PER_CHUNK - 1)]
    assert "1 damaged chunk(s) dropped" in rep.summary()


def test_a_malformed_record_costs_only_the_rest_of_its_chunk(log: Path, tmp_path: Path) -> None:
    cut_at = 20  # the 21st cycle of chunk 2 claims to run past its chunk

    def overrun(data: bytes) -> bytes:
        rec_start, _, _ = _cycle_messages(data)[cut_at]
        b = bytearray(data)
        struct.pack_into("<Q", b, rec_start + 1, len(data) * 2)
        return bytes(b)

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(_rewrite_chunk(log, 2, overrun))
    rep = birm_logs.recover(bad, tmp_path / "rec.mcap")
    got = set(birm_logs.read_cycles(tmp_path / "rec.mcap")["index"])
    first = 2 * PER_CHUNK
    assert got == set(range(CHUNKS * PER_CHUNK)) - set(range(first + cut_at, first + PER_CHUNK))
    assert rep.chunks_cut == 1 and rep.chunks_lost == 0
    assert "kept up to that record" in rep.summary()


def test_a_meaningless_cycle_costs_only_the_rest_of_its_chunk(log: Path, tmp_path: Path) -> None:
    cut_at = 7

    def garbage(data: bytes) -> bytes:
        _, body, _ = _cycle_messages(data)[cut_at]
        b = bytearray(data)
        b[body + 22 : body + 30] = b"\xff" * 8  # not protobuf any more, same length
        return bytes(b)

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(_rewrite_chunk(log, 0, garbage))
    rep = birm_logs.recover(bad, tmp_path / "rec.mcap")
    got = set(birm_logs.read_cycles(tmp_path / "rec.mcap")["index"])
    assert got == set(range(CHUNKS * PER_CHUNK)) - set(range(cut_at, PER_CHUNK))
    assert rep.chunks_cut == 1


@pytest.mark.parametrize("what", ["empty MCAP", "MCAP of another tool"])
def test_no_birm_cycles_means_no_file(tmp_path: Path, what: str) -> None:
    src = tmp_path / "src.mcap"
    if what == "empty MCAP":
        src.write_bytes(b"\x89MCAP0\r\n")
    else:
        from mcap.writer import Writer

        with src.open("wb") as f:
            w = Writer(f)
            w.start()
            sid = w.register_schema("x", "jsonschema", b"{}")
            cid = w.register_channel("/other", "json", sid)
            w.add_message(cid, log_time=1, data=b"{}", publish_time=1)
            w.finish()
    out = tmp_path / "out.mcap"
    out.write_bytes(b"an earlier recovery\n")
    with pytest.raises(birm_logs.NotBirmLogError, match="nothing written"):
        birm_logs.recover(src, out)
    assert out.read_bytes() == b"an earlier recovery\n"
    assert find_partials(out) == []
