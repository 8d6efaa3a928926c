from __future__ import annotations

from pathlib import Path

import pytest

import birm_logs
from birm_logs.errors import CorruptChunkError
from birm_logs.mcap import reader
from birm_logs.mcap.reader import ChunkBuffers
from birm_logs.testing import synthetic_cycles, synthetic_run_info


def write_log(
    path: Path, n: int = 300, *, chunk_size: int = 1 << 20, seed: int = 0, **kw: object
) -> list:  # type: ignore[type-arg]
    records = list(synthetic_cycles(n, seed=seed))
    with birm_logs.Recorder(path, synthetic_run_info(), chunk_size=chunk_size, **kw) as rec:  # type: ignore[arg-type]
        for r in records:
            rec.write(r)
    return records


@pytest.fixture(scope="session")
def sample_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:  # type: ignore[type-arg]
    path = tmp_path_factory.mktemp("logs") / "sample.mcap"
    # birm's own channels only: the damage and round-trip tests are about them, and the
    # Foxglove channels (tests/foxglove) would double the bytes test_damage corrupts and reads
    records = write_log(path, 400, chunk_size=16 << 10, foxglove=False)
    return path, records


def chunk_answers(body: bytes, path: Path, data_len: int) -> tuple[bytes | str, bytes | str]:
    """What the reader answers for the chunk record ``body`` (its data, or its error's message):
    decoded the plain way (`reader.decode_chunk`) and into buffers that hold a longer chunk's
    stale bytes (`reader.decode_chunk_into`), whose answer must be the same."""
    into = ChunkBuffers()
    into.data(data_len + 100)[:] = b"\xff" * (data_len + 100)  # stale bytes of a chunk before
    try:
        want: bytes | str = reader.decode_chunk(body, path, 0).data
    except CorruptChunkError as exc:
        want = exc.message
    try:
        got: bytes | str = bytes(reader.decode_chunk_into(memoryview(body), path, 0, into).data)
    except CorruptChunkError as exc:
        got = exc.message
    return want, got
