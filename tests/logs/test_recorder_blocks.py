"""`Recorder.write_block` (a whole compiled block of `simulate`, planner/planners/cycle_block.py)
writes what `Recorder.write` of each of the block's records writes: every message of every
channel, byte for byte, with the same sequence numbers and log times (the publish time is the
wall clock either way). The blocks are those of one ke-qp run, written both ways, so the
wall-clock `solve_time` is the same in both."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from birm_logs.errors import RecorderClosedError
from birm_logs.io import block_frames
from birm_logs.io.recorder import Recorder
from birm_logs.runs import interrupts
from birm_logs.runs.interrupts import Interrupted, InterruptibleSink
from planner.planners.cycle_block import CycleBlock
from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.registry import make_planner
from planner.sim.run_info import run_info_for
from planner.sim.simulator import simulate
from planner.world.scenario import load_scenario

START_NS = 1_700_000_000_000_000_000


class BlockKeeper:
    """Keeps the blocks `simulate` hands it (and any record of a cycle run by `step`)."""

    def __init__(self) -> None:
        self.parts: list[CycleBlock | CycleRecord] = []

    def write(self, record: CycleRecord) -> None:
        self.parts.append(record)

    def write_block(self, block: CycleBlock) -> None:
        self.parts.append(block)


@pytest.fixture(scope="module")
def run() -> tuple[Any, list[CycleBlock | CycleRecord]]:
    scenario = load_scenario("bridge-i")
    planner = make_planner("ke-qp", scenario, collision=True)
    keeper = BlockKeeper()
    result = simulate(scenario, planner, keeper, cycles=3000)
    assert result.block_cycles == 3000
    return run_info_for(scenario, planner, {"seed": 0, "mode": "simulate"}), keeper.parts


def _messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    with path.open("rb") as f:
        return [
            (channel.topic, m.sequence, m.log_time, m.data)
            for _, channel, m in make_reader(f).iter_messages(log_time_order=False)
        ]


def _record(path: Path, info: Any, parts: list[Any], whole: bool, **kw: Any) -> None:
    with Recorder(path, info, start_time_ns=START_NS, flush_interval_s=math.inf, **kw) as rec:
        for part in parts:
            if isinstance(part, CycleRecord):
                rec.write(part)
            elif whole:
                rec.write_block(part)
            else:
                for record in part.records():
                    rec.write(record)


@pytest.mark.parametrize("foxglove", [True, False])
def test_a_block_writes_what_its_records_write(
    tmp_path: Path, run: tuple[Any, list[Any]], foxglove: bool
) -> None:
    info, parts = run
    # small chunks: chunks end inside blocks, so each starts with the name table again
    for whole in (False, True):
        _record(
            tmp_path / f"{whole}.mcap", info, parts, whole, chunk_size=1 << 14, foxglove=foxglove
        )
    by_record = _messages(tmp_path / "False.mcap")
    by_block = _messages(tmp_path / "True.mcap")
    assert by_block == by_record
    topics = [m[0] for m in by_block]
    assert topics.count("/birm/cycle") == 3000
    assert topics.count("/birm/names") > 20  # one per chunk and per new name table
    if foxglove:
        assert topics.count("/tf") > 3000 and topics.count("/birm/scene") > 2
    # one compiled version, the one the recorder has ready before the run (no compile in it)
    assert len(getattr(block_frames.frame_cycles, "signatures", [None])) == 1


def test_the_names_change_inside_blocks(run: tuple[Any, list[Any]]) -> None:
    """(What makes the test above cover a cycle that starts a new name table mid-block.)"""
    _, parts = run
    changes = [b.name_changes for b in parts if isinstance(b, CycleBlock)]
    assert sum(len(c) - 1 for c in changes) >= 2


def test_simulate_counts_and_progress_with_a_block_sink(run: tuple[Any, list[Any]]) -> None:
    scenario = load_scenario("bridge-i")
    seen: dict[str, list[tuple[int, int]]] = {"records": [], "blocks": []}
    results = {}
    for name, sink in (("records", ListSink()), ("blocks", BlockKeeper())):
        planner = make_planner("ke-qp", scenario, collision=True)
        results[name] = simulate(
            scenario,
            planner,
            sink,
            cycles=700,
            progress=lambda k, n, name=name: seen[name].append((k, n)),  # type: ignore[misc]
        )
    assert results["blocks"].status_counts == results["records"].status_counts
    np.testing.assert_array_equal(results["blocks"].q, results["records"].q)
    # per block, the last count the record-by-record loop reports in it; the end exactly
    assert seen["blocks"] == [(256, 700), (511, 700), (700, 700)]
    assert set(seen["blocks"]) <= set(seen["records"]) and seen["records"][-1] == (700, 700)


def test_a_signal_during_a_block_stops_after_its_first_cycle(
    tmp_path: Path, run: tuple[Any, list[Any]]
) -> None:
    """As record by record: a signal that came while the block was computed stops the run
    after the block's first cycle, and that cycle is in the log."""
    info, parts = run
    block = next(p for p in parts if isinstance(p, CycleBlock))
    with Recorder(tmp_path / "run.mcap", info) as rec:
        sink = InterruptibleSink(rec)
        interrupts._pending.append(2)
        try:
            with pytest.raises(Interrupted):
                sink.write_block(block)
        finally:
            interrupts._pending.clear()
        assert rec.cycles_written == 1
        sink.write_block(block)  # no signal: the whole block
        assert rec.cycles_written == 1 + block.count


def test_a_closed_recorder_refuses_a_block(tmp_path: Path, run: tuple[Any, list[Any]]) -> None:
    info, parts = run
    block = next(p for p in parts if isinstance(p, CycleBlock))
    rec = Recorder(tmp_path / "run.mcap", info)
    rec.close()
    with pytest.raises(RecorderClosedError):
        rec.write_block(block)
