"""200 damaged variants of a log: each reads correctly or raises LogError; none hangs.
``recover`` salvages every chunk the damage did not touch."""

from __future__ import annotations

import contextlib
import random
from pathlib import Path

import pandas as pd
import pytest

import birm_logs
from birm_logs import LogError
from birm_logs.io.log_reader import read_cycles as read_logged  # the logged columns only


def _variants(data: bytes, n: int, seed: int = 5) -> list[tuple[str, bytes]]:
    rng = random.Random(seed)
    out: list[tuple[str, bytes]] = []
    size = len(data)
    for i in range(n):
        kind = i % 4
        if kind == 0:  # truncation
            cut = rng.randrange(0, size)
            out.append((f"truncate@{cut}", data[:cut]))
        elif kind == 1:  # one flipped byte
            pos = rng.randrange(0, size)
            b = bytearray(data)
            b[pos] ^= 1 << rng.randrange(8)
            out.append((f"flip@{pos}", bytes(b)))
        elif kind == 2:  # zeroed range
            pos = rng.randrange(0, size)
            ln = rng.choice([1, 8, 64, 512, 4096])
            b = bytearray(data)
            b[pos : pos + ln] = bytes(len(b[pos : pos + ln]))
            out.append((f"zero@{pos}+{ln}", bytes(b)))
        else:  # several flips, sometimes in the tail (summary, footer)
            b = bytearray(data)
            region = rng.choice([(0, size), (max(0, size - 2000), size), (0, 200)])
            for _ in range(rng.randint(2, 6)):
                pos = rng.randrange(*region)
                b[pos] = rng.randrange(256)
            out.append(("scramble", bytes(b)))
    return out


def test_200_damaged_variants(sample_log: tuple[Path, list], tmp_path: Path) -> None:  # type: ignore[type-arg]
    path, _ = sample_log
    good = read_logged(path)
    run = birm_logs.read_run(path)
    data = path.read_bytes()
    outcomes = {"correct": 0, "error": 0}
    for i, (what, blob) in enumerate(_variants(data, 200)):
        p = tmp_path / f"v{i}.mcap"
        p.write_bytes(blob)
        try:
            df = read_logged(p)
        except LogError as exc:
            assert str(exc)
            outcomes["error"] += 1
        else:
            pd.testing.assert_frame_equal(df, good, obj=what)
            outcomes["correct"] += 1
        with contextlib.suppress(LogError):
            assert birm_logs.read_run(p) == run, what
        rep = birm_logs.check(p)  # never raises
        assert rep.ok or rep.problems
        try:
            rec = birm_logs.recover(p, tmp_path / f"r{i}.mcap")
        except LogError:
            pass
        else:
            if rec.cycles == 0:  # nothing salvaged: an empty or channel-less file
                continue
            back = read_logged(tmp_path / f"r{i}.mcap")
            # whatever was salvaged is exactly the original rows
            if len(back):
                idx = back["index"].to_numpy().astype(int)
                want = good.iloc[idx].reset_index(drop=True)
                pd.testing.assert_frame_equal(back, want, obj=f"recovered {what}")
            assert rec.cycles == len(back)
    assert outcomes["error"] > 50 and outcomes["correct"] > 10, outcomes


def test_recover_cut_mid_chunk_keeps_every_complete_chunk(
    sample_log: tuple[Path, list], tmp_path: Path
) -> None:  # type: ignore[type-arg]
    path, _records = sample_log
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.raises(birm_logs.TruncatedLogError):
        read_logged(cut)
    rep = birm_logs.recover(cut, tmp_path / "out.mcap")
    df = read_logged(tmp_path / "out.mcap")
    assert rep.cycles == len(df) > 0
    assert list(df["index"]) == list(range(len(df)))
    assert rep.chunks_lost <= 1 and rep.bytes_lost
    assert birm_logs.check(tmp_path / "out.mcap").ok


def test_recover_corrupt_middle_chunk_reports_the_gap(
    sample_log: tuple[Path, list], tmp_path: Path
) -> None:  # type: ignore[type-arg]
    path, records = sample_log
    b = bytearray(path.read_bytes())
    mid = len(b) // 2
    b[mid : mid + 50] = bytes(50)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(b))
    with pytest.raises(birm_logs.CorruptLogError):
        read_logged(bad)
    rep = birm_logs.recover(bad, tmp_path / "out.mcap")
    assert rep.chunks_lost == 1 and len(rep.missing_indexes) == 1
    a, z = rep.missing_indexes[0]
    df = read_logged(tmp_path / "out.mcap")
    assert len(df) + (z - a + 1) == len(records)
    report = birm_logs.check(tmp_path / "out.mcap")
    assert not report.ok and any(p.kind == "gap" for p in report.problems)
