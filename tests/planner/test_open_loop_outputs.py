"""The batched open-loop replay reuses a block's output arrays (open_loop._OutputPool) only once
nothing holds them: records kept (read or not), or a view of one of their arrays, keep their
values while later replays run; and a consumer that drops its records gets its blocks' arrays
reused instead of new ones."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from birm_logs.io.log_reader import read_cycles, read_run
from birm_logs.runs.recorded_runs import recorded_states, scenario_of_log
from planner.planners import open_loop
from planner.planners.base import Planner
from planner.planners.cycle_record import CycleRecord
from planner.planners.open_loop import RecordedStates, open_loop_records
from planner.planners.registry import make_planner
from planner.world.scenario import Scenario

LOG = Path(__file__).resolve().parents[2] / "sample_logs" / "bridge-i.ke-qp.mcap"
CYCLES = 200
Replays = tuple[Scenario, RecordedStates, RecordedStates]


@pytest.fixture(scope="module")
def replays() -> Replays:
    """The planner and two sets of states whose records differ in every cycle."""
    states = recorded_states(read_cycles(LOG))
    fields = {f.name: getattr(states, f.name)[:CYCLES].copy() for f in dataclasses.fields(states)}
    first = RecordedStates(**fields)
    fields["x_ref"] = fields["x_ref"] + 0.01
    fields["q"] = fields["q"][::-1].copy()
    return scenario_of_log(read_run(LOG)), first, RecordedStates(**fields)


def _values(records: list[CycleRecord]) -> list[dict[str, object]]:
    return [copy.deepcopy(vars(copy.copy(r))) for r in records]


def _same(a: list[dict[str, object]], b: list[dict[str, object]]) -> bool:
    for ra, rb in zip(a, b, strict=True):
        for k, va in ra.items():
            if k == "solve_time":  # a wall-clock time
                continue
            vb = rb[k]
            if isinstance(va, np.ndarray):
                if va.tobytes() != np.asarray(vb).tobytes():
                    return False
            elif va != vb:
                return False
    return True


def _drain(planner: Planner, states: RecordedStates) -> None:
    for _ in open_loop_records(planner, states):
        pass


def test_kept_records_keep_their_values(replays: Replays, monkeypatch: pytest.MonkeyPatch) -> None:
    """Records kept unread and records kept read, across replays that drop theirs."""
    monkeypatch.setattr(open_loop, "BLOCK_CYCLES", 32)
    scenario, first, second = replays
    planner = make_planner("ke-qp", scenario)
    expected = _values(list(open_loop_records(planner, first)))
    unread = list(open_loop_records(planner, first))
    read = list(open_loop_records(planner, first))
    _ = [r.dq_cmd for r in read]
    for _ in range(3):
        _drain(planner, second)
    assert _same(_values(read), expected)
    assert _same(_values(unread), expected)
    assert not _same(_values(list(open_loop_records(planner, second))), expected)


def test_a_kept_view_keeps_its_block(replays: Replays, monkeypatch: pytest.MonkeyPatch) -> None:
    """Only views of the commands kept, their records dropped."""
    monkeypatch.setattr(open_loop, "BLOCK_CYCLES", 32)
    scenario, first, second = replays
    planner = make_planner("ke-qp", scenario)
    views = [r.dq_cmd for r in open_loop_records(planner, first)]
    expected = [v.copy() for v in views]
    for _ in range(3):
        _drain(planner, second)
    assert all(v.tobytes() == e.tobytes() for v, e in zip(views, expected, strict=True))


def test_dropped_blocks_are_reused(replays: Replays, monkeypatch: pytest.MonkeyPatch) -> None:
    """A consumer that drops each record: after a first replay, no new output arrays."""
    monkeypatch.setattr(open_loop, "BLOCK_CYCLES", 32)
    scenario, first, second = replays
    planner = make_planner("ke-qp", scenario)
    _drain(planner, first)
    made: list[tuple[int, ...]] = []
    block_out = open_loop.block_out

    def counted(*shape: int) -> tuple[object, ...]:
        made.append(shape)
        return block_out(*shape)  # type: ignore[no-any-return]

    monkeypatch.setattr(open_loop, "block_out", counted)
    _drain(planner, second)
    _drain(planner, first)
    assert made == []
