"""lz4, the recorder's default chunk compression, and zstd, the one it can be asked for: the same
cycles read the same table either way (the one-pass reader takes lz4 chunks into its reused
buffers, not through a fallback), the mcap library reads both, a damaged lz4 chunk gets the
answer the reader gives without buffers, and a truncated log of either kind recovers every
chunk written whole before the cut."""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
from mcap.reader import make_reader

import birm_logs
from birm_logs.format.names import COMPRESSION, Compression, Topic
from birm_logs.io.cycle_columns import log_joints
from birm_logs.io.direct_columns import direct_table
from birm_logs.io.log_file import LogFile
from birm_logs.io.log_reader import general_cycles_arrow
from birm_logs.mcap import reader
from birm_logs.mcap.reader import McapFile
from birm_logs.testing import synthetic_cycles, synthetic_run_info
from tests.logs.conftest import chunk_answers

CYCLES = 600


def _write(path: Path, compression: str | None, **kw: object) -> Path:
    extra = {} if compression is None else {"compression": compression}
    with birm_logs.Recorder(
        path,
        synthetic_run_info(),
        start_time_ns=1_700_000_000_000_000_000,
        flush_interval_s=math.inf,
        chunk_size=32 << 10,
        **extra,  # type: ignore[arg-type]
        **kw,  # type: ignore[arg-type]
    ) as rec:
        for r in synthetic_cycles(CYCLES, pairs=3):
            rec.write(r)
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("lz4")
    return {
        "default": _write(d / "default.mcap", None),
        **{c: _write(d / f"{c}.mcap", c) for c in Compression.ALL},
    }


def _compressions(path: Path) -> set[str]:
    with McapFile(path) as f:
        footer = f.footer()
        assert footer is not None
        summary = f.summary(footer)
        assert summary is not None
        return {ci.compression for ci in summary.chunk_indexes}


def test_lz4_by_default_zstd_on_request(logs: dict[str, Path]) -> None:
    assert COMPRESSION == Compression.LZ4
    assert _compressions(logs["default"]) == {Compression.LZ4}
    assert _compressions(logs[Compression.ZSTD]) == {Compression.ZSTD}
    assert logs[Compression.ZSTD].stat().st_size < logs[Compression.LZ4].stat().st_size


def test_an_unknown_compression_is_refused_before_a_file_is_made(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="gzip"):
        birm_logs.Recorder(tmp_path / "x.mcap", synthetic_run_info(), compression="gzip")
    assert not (tmp_path / "x.mcap").exists()


def test_both_read_the_same_table_in_one_pass(
    logs: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    into: list[bool] = []

    def spy(comp: memoryview, out: memoryview) -> bool:
        into.append(decompress_into(comp, out))
        return into[-1]

    decompress_into = reader.decompress_into
    monkeypatch.setattr(reader, "decompress_into", spy)
    tables = {}
    for c in Compression.ALL:
        with LogFile(logs[c]) as log:
            joints = log_joints(log)
            got = direct_table(log, joints)
            want = general_cycles_arrow(log, joints)
        assert got is not None  # the one-pass path took it
        assert got.equals(want, check_metadata=True)
        tables[c] = got
    lz4_table, zstd_table = tables[Compression.LZ4], tables[Compression.ZSTD]
    assert lz4_table.schema.remove_metadata() == zstd_table.schema.remove_metadata()
    for name in lz4_table.column_names:
        a, b = (t.column(name).combine_chunks() for t in (lz4_table, zstd_table))
        assert a.equals(b), name
    assert into and all(into)  # every lz4 chunk went into the reused buffer


def test_the_mcap_library_reads_both(logs: dict[str, Path]) -> None:
    def messages(path: Path) -> list[tuple[str, int, bytes]]:
        with open(path, "rb") as f:
            return [(ch.topic, m.log_time, m.data) for _, ch, m in make_reader(f).iter_messages()]

    lz4_messages = messages(logs[Compression.LZ4])
    assert lz4_messages == messages(logs[Compression.ZSTD])
    assert sum(t == Topic.CYCLE for t, _, _ in lz4_messages) == CYCLES


def _lz4_chunk(data: bytes, tail: bytes = b"", size: int | None = None, **kw: object) -> bytes:
    comp = lz4.frame.compress(data, **kw) + tail
    name = Compression.LZ4.encode()
    usize = len(data) if size is None else size
    return (
        struct.pack("<QQQI", 1, 2, usize, zlib.crc32(data))
        + struct.pack("<I", len(name))
        + name
        + struct.pack("<Q", len(comp))
        + comp
    )


CASES = [
    "intact",
    "no size in the frame",
    "bytes after the frame",
    "frame cut short",
    "a byte changed",
    "size too large",
    "size too large, no size in the frame",
    "size too small, no size in the frame",
]


@pytest.mark.parametrize("case", CASES)
def test_a_damaged_lz4_chunk_gets_the_reference_answer(case: str, tmp_path: Path) -> None:
    data = np.random.default_rng(2).integers(0, 40, 50_000, dtype=np.uint8).tobytes()
    sized = "no size" not in case
    size = {"too large": len(data) + 8, "too small": len(data) - 8}
    body = _lz4_chunk(
        data,
        b"xyz" if case == "bytes after the frame" else b"",
        next((v for k, v in size.items() if k in case), None),
        store_size=sized,
    )
    if case == "frame cut short":
        body = body[:-9]
        body = body[:35] + struct.pack("<Q", len(body) - 43) + body[43:]
    elif case == "a byte changed":
        bad = bytearray(body)
        bad[len(bad) // 2] ^= 0x40
        body = bytes(bad)
    want, got = chunk_answers(body, tmp_path, len(data))
    assert got == want
    assert (want == data) == (case in ("intact", "no size in the frame", "bytes after the frame"))


@pytest.mark.parametrize("compression", Compression.ALL)
def test_a_truncated_log_recovers_every_chunk_written_before_the_cut(
    logs: dict[str, Path], compression: str, tmp_path: Path
) -> None:
    path = logs[compression]
    data = path.read_bytes()
    with McapFile(path) as f:
        footer = f.footer()
        assert footer is not None
        summary = f.summary(footer)
        assert summary is not None
        chunks = sorted(summary.chunk_indexes, key=lambda ci: ci.chunk_start_offset)
    table = birm_logs.read_cycles_arrow(path)
    for fraction in (0.3, 0.55, 0.8):
        cut = int(len(data) * fraction)
        src = tmp_path / f"cut-{fraction}.mcap"
        src.write_bytes(data[:cut])
        rep = birm_logs.recover(src, tmp_path / f"out-{fraction}.mcap", compression=compression)
        whole = [ci for ci in chunks if ci.chunk_start_offset + ci.chunk_length <= cut]
        # the cycles of the chunks written whole before the cut, and only the one cut loses
        with McapFile(path) as f:
            kept = sum(len(_cycles_in(f, ci)) for ci in whole)
        assert rep.cycles == kept > 0
        assert rep.chunks_lost <= 1
        back = birm_logs.read_cycles_arrow(tmp_path / f"out-{fraction}.mcap")
        assert back.column("index").to_pylist() == list(range(kept))
        assert back.column("q_0").equals(table.column("q_0").slice(0, kept))
        assert _compressions(tmp_path / f"out-{fraction}.mcap") == {compression}


def _cycles_in(f: McapFile, ci: object) -> list[int]:
    """The cycle indexes a chunk of the intact log holds."""
    from birm_logs.format.proto import cycle_pb2

    cd = f.chunk(ci)  # type: ignore[arg-type]
    channel = None
    found = []
    for op, a, b in reader.chunk_records(cd, f.path):
        body = cd.data[a:b]
        if op == reader.OP_CHANNEL:
            ch = reader.parse_body(reader.Channel, body, f.path, 0)
            if ch.topic == Topic.CYCLE:  # type: ignore[attr-defined]
                channel = ch.id  # type: ignore[attr-defined]
        elif op == reader.OP_MESSAGE and struct.unpack_from("<H", body, 0)[0] == channel:
            found.append(cycle_pb2.Cycle.FromString(body[22:]).index)
    return found
