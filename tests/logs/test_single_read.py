"""A log whose Foxglove chunks the reader leaves closed is read with its data section read from
the file once (birm_logs/io/single_read.py), into the table the general path reads; a log
damaged anywhere, in a closed chunk, an opened one or between them, gets the general path's
table or its error (which is what the reader gave before it read the file once)."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from birm_logs.io import direct_columns
from birm_logs.io.log_file import LogFile
from birm_logs.io.log_reader import log_cycles_arrow
from birm_logs.mcap.reader import McapFile
from tests.logs.conftest import write_log
from tests.logs.test_direct_columns import _check


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("single") / "log.mcap"
    write_log(path, 300, chunk_size=16 << 10)  # with the Foxglove channels, in their own chunks
    return path


def _layout(path: Path) -> tuple[list[tuple[int, int]], set[int], int]:
    """(start, length) of every chunk, the closed ones' starts, the data section's end."""
    with LogFile(path) as log:
        assert log._footer is not None
        got = log.f.data_end_crc(log._footer)
        assert got is not None
        chunks = [(ci.chunk_start_offset, ci.chunk_length) for ci in log._chunk_order]
        return chunks, log.foreign_chunks(), got[0]


def test_the_data_section_is_read_once(log_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    chunks, closed, end = _layout(log_path)
    assert closed and len(closed) < len(chunks)
    reads: list[tuple[int, int]] = []
    read_into = McapFile.read_into

    def counted(self: McapFile, offset: int, out: memoryview) -> memoryview:
        reads.append((offset, len(out)))
        return read_into(self, offset, out)

    monkeypatch.setattr(McapFile, "read_into", counted)
    onces: list[object] = []
    single = direct_columns.single_read
    monkeypatch.setattr(
        direct_columns, "single_read", lambda log: onces.append(single(log)) or onces[-1]
    )
    outcomes = {"same table": 0, "same error": 0}
    _check(log_path, outcomes)
    assert outcomes["same table"] == 1
    assert onces and onces[0] is not None and onces[0].vouched  # type: ignore[attr-defined]
    # the reader's own read (after the general path's): every byte of the data section once
    mine = reads[[i for i, (o, _) in enumerate(reads) if o == 0][-1] :]
    assert sum(n for o, n in mine if o < end) == end
    assert sorted(o for o, _ in mine) == [o for o, _ in mine]


def test_a_damaged_log_gets_the_general_answer(log_path: Path, tmp_path: Path) -> None:
    chunks, closed, end = _layout(log_path)
    data = log_path.read_bytes()
    opened = [(s, n) for s, n in chunks if s not in closed]
    shut = [(s, n) for s, n in chunks if s in closed]
    places = [
        shut[1][0] + shut[1][1] // 2,  # inside a closed chunk's data
        opened[2][0] + opened[2][1] // 2,  # inside an opened one's
        opened[1][0] + opened[1][1] + 3,  # just after a chunk (its message index)
        end + 10,  # the data-section CRC itself
        shut[0][0] + 1,  # a closed chunk's record length
    ]
    rng = random.Random(4)
    places += [rng.randrange(8, end) for _ in range(40)]
    outcomes = {"same table": 0, "same error": 0}
    # two chunks damaged, a closed one before an opened one: the closed one's error, as every
    # chunk is checked in file order when the data-section CRC fails
    first = shut[0]
    later = next((s, n) for s, n in opened if s > first[0])
    both = (first[0] + first[1] // 2, later[0] + later[1] // 2)
    for i, at in enumerate([*places, both]):
        b = bytearray(data)
        for a in (at,) if isinstance(at, int) else at:
            b[a] ^= 1 << (i % 8)
        p = tmp_path / f"v{i}.mcap"
        p.write_bytes(bytes(b))
        _check(p, outcomes)
        if i == 0:  # the damage in a chunk left closed is still found
            with pytest.raises(Exception, match="chunk"), LogFile(p) as log:
                log_cycles_arrow(log)
    assert outcomes["same error"] >= 3 and outcomes["same table"] >= 3, outcomes
