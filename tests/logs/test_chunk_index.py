"""The summary's ChunkIndex records read by `reader.chunk_index` (a few struct calls) give what
mcap's record reader gives (`reader.parse_body`): the same record, or the same error, for every
record of a log, cut at every length, and with bytes changed."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.records import ChunkIndex

import birm_logs
from birm_logs.errors import CorruptLogError
from birm_logs.mcap.reader import OP_CHUNK_INDEX, McapFile, iter_records
from birm_logs.mcap.record_bodies import chunk_index, parse_body
from birm_logs.testing import synthetic_cycles, synthetic_run_info


def _answer(read: object, body: bytes, path: Path) -> object:
    try:
        return read(body)  # type: ignore[operator]
    except CorruptLogError as exc:
        return ("error", exc.message, exc.offset)


@pytest.fixture(scope="module")
def bodies(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[bytes]]:
    path = tmp_path_factory.mktemp("index") / "chunks.mcap"
    with birm_logs.Recorder(path, synthetic_run_info(), chunk_size=32 << 10) as rec:
        for r in synthetic_cycles(600):
            rec.write(r)
    with McapFile(path) as f:
        footer = f.footer()
        assert footer is not None
        data = f.read_at(footer.summary_start, f.size - footer.summary_start - 37)
    found = [
        bytes(body)
        for op, body, _ in iter_records(data, 0, len(data), path, 0)
        if op == OP_CHUNK_INDEX
    ]
    assert len(found) > 3
    return path, found


def _both(body: bytes, path: Path) -> tuple[object, object]:
    fast = _answer(lambda b: chunk_index(b, path, 7), body, path)
    mcap = _answer(lambda b: parse_body(ChunkIndex, b, path, 7), body, path)
    return fast, mcap


def test_every_record_reads_the_same(bodies: tuple[Path, list[bytes]]) -> None:
    path, found = bodies
    for body in found:
        fast, mcap = _both(body, path)
        assert isinstance(fast, ChunkIndex) and fast == mcap
        assert fast.message_index_offsets  # the channels' message indexes were read


def test_cut_or_changed_records_get_mcaps_answer(bodies: tuple[Path, list[bytes]]) -> None:
    path, found = bodies
    body = found[1]
    rng = np.random.default_rng(5)
    variants = [body[:n] for n in range(len(body))]
    variants.append(body + b"\x00" * 3)  # bytes after the record: ignored by both
    for _ in range(300):
        bad = bytearray(body)
        for at in rng.integers(0, len(bad), rng.integers(1, 4)):
            bad[at] = int(rng.integers(0, 256))
        variants.append(bytes(bad))
    # the offsets' length not a multiple of an entry, the compression name not UTF-8
    variants.append(body[:32] + struct.pack("<I", 15) + body[36:])
    name_at = 36 + struct.unpack_from("<I", body, 32)[0] + 8
    variants.append(body[: name_at + 4] + b"\xff" + body[name_at + 5 :])
    kinds = set()
    for v in variants:
        fast, mcap = _both(v, path)
        assert fast == mcap
        kinds.add(type(fast))
    assert kinds == {ChunkIndex, tuple}  # both answers were seen
