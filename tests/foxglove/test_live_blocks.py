"""`LiveView.write_block` (a compiled block of the closed loop, through `TeeSink`): the same
status lines as `write` of each record, its last cycle shown when the display is due, and the
recorder beside it still written whole per block.

The live view's checks run in a child Python started from the repository's root: inside pytest,
`tests/` is on sys.path and its package `tests/foxglove` hides the foxglove SDK."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from birm_logs.runs.recorded_runs import TeeSink
from birm_logs.viz.live_view import LiveView
from planner.planners.cycle_block import CycleBlock
from planner.planners.registry import make_planner
from planner.sim.run_info import run_info_for
from planner.sim.simulator import simulate
from planner.world.scenario import load_scenario


class _Blocks:
    def __init__(self) -> None:
        self.blocks: list[CycleBlock] = []
        self.records: list[Any] = []

    def write(self, record: Any) -> None:
        self.records.append(record)

    def write_block(self, block: CycleBlock) -> None:
        self.blocks.append(block)


def _run() -> tuple[Any, list[CycleBlock]]:
    sc = load_scenario("bridge-i")
    planner = make_planner("ke-qp", sc)
    sink = _Blocks()
    simulate(sc, planner, sink, cycles=600)
    assert len(sink.blocks) >= 3 and not sink.records
    return run_info_for(sc, planner), sink.blocks


def _planted(block: CycleBlock, relaxed: set[int]) -> CycleBlock:
    """`block` with the cycles at `relaxed` (block positions) relaxed, in its codes and records."""
    status = np.zeros(block.count, np.int64)
    status[sorted(relaxed)] = 1
    names = block.status_names
    real = block.record

    def record(j: int) -> Any:
        return dataclasses.replace(real(j), status=names[status[j]])

    def all_records() -> list[Any]:
        return [record(j) for j in range(block.count)]

    return dataclasses.replace(block, status=status, record=record, all_records=all_records)


def _status_lines(live: LiveView) -> list[bytes]:
    lines: list[bytes] = []
    status_log = live._run.status_log

    def spy(record: Any, t_ns: int) -> bytes | None:
        line = status_log(record, t_ns)
        if line is not None:
            lines.append(line)
        return line

    live._run.status_log = spy  # type: ignore[method-assign]
    return lines


def check_status_lines() -> None:
    info, blocks = _run()
    planted = [
        _planted(blocks[0], {0, 1, 2, 50}),
        _planted(blocks[1], {0, 255}),
        _planted(blocks[2], set()),
    ]
    by_block = LiveView(info, port=0, start_time_ns=0)
    by_record = LiveView(info, port=0, start_time_ns=0)
    try:
        block_lines, record_lines = _status_lines(by_block), _status_lines(by_record)
        for block in planted:
            by_block.write_block(block)
            for record in block.records():
                by_record.write(record)
        # block 0: →relaxed at 0 and 50, →ok at 3 and 51; block 1: →relaxed at 0 and 255, →ok at
        # 1; block 2: →ok at 0
        assert len(record_lines) == 8
        assert block_lines == record_lines
        assert by_block._run.status == by_record._run.status == "ok"
    finally:
        by_block.close()
        by_record.close()


def check_display() -> None:
    info, blocks = _run()
    live = LiveView(info, port=0, display_hz=1e-3)  # one display, then none for 1000 s
    try:
        live.write_block(blocks[0])
        assert live._last is None  # shown (no client: nothing sent)
        live.write_block(blocks[1])
        assert live._last is not None
        assert live._last.index == blocks[1].index[blocks[1].count - 1]
    finally:
        live.close()


def _in_child(check: str) -> None:
    root = Path(__file__).resolve().parents[2]
    code = f"from tests.foxglove.test_live_blocks import {check}; {check}()"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]


def test_a_block_gives_the_status_lines_of_its_records() -> None:
    _in_child("check_status_lines")


def test_a_block_shows_its_last_cycle_when_the_display_is_due() -> None:
    _in_child("check_display")


def test_tee_sink_hands_blocks_whole_to_sinks_that_take_them() -> None:
    _, blocks = _run()
    whole, by_record = _Blocks(), _RecordsOnly()
    tee = TeeSink(whole, by_record)
    for block in blocks:
        tee.write_block(block)
    assert whole.blocks == blocks
    assert [r.index for r in by_record.records] == [
        int(i) for b in blocks for i in b.index[: b.count]
    ]


class _RecordsOnly:
    def __init__(self) -> None:
        self.records: list[Any] = []

    def write(self, record: Any) -> None:
        self.records.append(record)
