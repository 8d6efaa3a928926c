"""Chunks read into reused buffers (`McapFile.chunk(index, ChunkBuffers())`, the strict read of
the cycles) give the bytes and the errors of the reference path (`McapFile.chunk(index)`, a new
bytes object per chunk), chunk after chunk; the cycles table read that way is the one read
chunk by chunk without them."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import zstandard

import birm_logs
from birm_logs.io.cycle_columns import NameTable, iter_columns
from birm_logs.io.log_file import LogFile
from birm_logs.mcap.reader import ChunkBuffers, McapFile
from birm_logs.testing import synthetic_cycles, synthetic_run_info
from tests.logs.conftest import chunk_answers


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Many chunks of growing and shrinking sizes (Foxglove channels too, in their own)."""
    path = tmp_path_factory.mktemp("buffers") / "chunks.mcap"
    with birm_logs.Recorder(path, synthetic_run_info(), chunk_size=48 << 10) as rec:
        for r in synthetic_cycles(1500):
            rec.write(r)
    return path


def test_every_chunk_reads_the_same_bytes(log_path: Path) -> None:
    into = ChunkBuffers()
    with LogFile(log_path) as log:
        indexes = log._chunk_order
        assert len(indexes) > 2
        views = []
        for ci in indexes:
            want = log.f.chunk(ci)
            got = log.f.chunk(ci, into)
            assert bytes(got.data) == want.data
            assert got.data.readonly  # numpy views keep the compiled parsers' read-only type
            assert (got.offset, got.message_start_time, got.message_end_time) == (
                want.offset,
                want.message_start_time,
                want.message_end_time,
            )
            views.append(got)
    # the buffers are reused (a new one only for a chunk larger than every one before)
    assert len({id(v.data.obj) for v in views}) < len(views)


def _zstd_chunk(data: bytes, tail: bytes = b"", size: int | None = None) -> bytes:
    comp = zstandard.ZstdCompressor().compress(data) + tail
    name = b"zstd"
    usize = len(data) if size is None else size
    return (
        struct.pack("<QQQI", 1, 2, usize, zlib.crc32(data))
        + struct.pack("<I", len(name))
        + name
        + struct.pack("<Q", len(comp))
        + comp
    )


@pytest.mark.parametrize(
    "case",
    ["intact", "bytes after the frame", "frame cut short", "a byte changed", "size too large"],
)
def test_a_damaged_chunk_gets_the_reference_answer(case: str, tmp_path: Path) -> None:
    data = np.random.default_rng(2).integers(0, 40, 50_000, dtype=np.uint8).tobytes()
    body = _zstd_chunk(data, b"xyz" if case == "bytes after the frame" else b"")
    if case == "size too large":
        body = _zstd_chunk(data, size=len(data) + 8)
    elif case == "frame cut short":
        body = body[:-9]
        body = body[:36] + struct.pack("<Q", len(body) - 44) + body[44:]
    elif case == "a byte changed":
        bad = bytearray(body)
        bad[len(bad) // 2] ^= 0x40
        body = bytes(bad)
    want, got = chunk_answers(body, tmp_path, len(data))
    assert got == want
    assert (want == data) == (case in ("intact", "bytes after the frame"))


def test_the_table_read_through_the_buffers_is_the_one_read_without(
    log_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def columns(log_path: Path) -> list[dict[str, np.ndarray]]:
        with LogFile(log_path) as log:
            parts = list(iter_columns(log, NameTable(), per_chunk=True))
        return [{**p.scalars, **{k: v for k, (_, v) in p.lists.items()}} for p in parts]

    fast = columns(log_path)
    chunk = McapFile.chunk
    used: list[bool] = []

    def without_buffers(self: McapFile, index: object, *into: object) -> object:
        used.append(bool(into))
        return chunk(self, index)  # type: ignore[arg-type]

    monkeypatch.setattr(McapFile, "chunk", without_buffers)
    slow = columns(log_path)
    assert used and all(used)  # the strict read asked for the buffers
    assert len(fast) == len(slow)
    for a, b in zip(fast, slow, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_two_reads_at_once_each_have_their_own_buffers(log_path: Path) -> None:
    """A finished read gives its buffers to the next one (no fresh pages to fault in), and two
    reads under way at once, in one thread, never share them."""
    with LogFile(log_path) as a, LogFile(log_path) as b:
        want = {ci.chunk_start_offset: bytes(a.f.chunk(ci).data) for ci in a._chunk_order}
        both = zip(
            a.chunk_contents(cycles_only=True, reuse_buffers=True),
            b.chunk_contents(cycles_only=True, reuse_buffers=True),
            strict=True,
        )
        owners = set()
        for ca, cb in both:
            assert bytes(ca.data) == bytes(cb.data) == want[ca.offset]
            owners.add((id(ca.data.obj), id(cb.data.obj)))
        assert all(x != y for x, y in owners)
    with LogFile(log_path) as log:
        first = {id(cc.data.obj) for cc in log.chunk_contents(reuse_buffers=True)}
        again = {id(cc.data.obj) for cc in log.chunk_contents(reuse_buffers=True)}
    assert first & again  # the second read was lent the first one's buffers
