"""The records of a batched open-loop run (planner/planners/block_records.py): made one object per
cycle with their fields on first access, and behaving as the `CycleRecord`s of the cycle-by-cycle
path (tests/planner/test_open_loop_batch.py holds every field of whole logs to that path)."""

from __future__ import annotations

import copy
import dataclasses
import pickle
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from birm_logs.io.log_reader import read_cycles, read_run
from birm_logs.runs.recorded_runs import recorded_states, scenario_of_log
from planner.planners.block_records import BlockRecord
from planner.planners.cycle_record import CycleRecord
from planner.planners.open_loop import RecordedStates, open_loop_records
from planner.planners.registry import make_planner
from planner.world.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
FIELDS = [f.name for f in dataclasses.fields(CycleRecord)]


@cache
def _inputs() -> tuple[Scenario, RecordedStates]:
    path = ROOT / "sample_logs" / "bridge-i.ke-qp.mcap"
    full = recorded_states(read_cycles(path))
    states = RecordedStates(*(getattr(full, f.name)[:300] for f in dataclasses.fields(full)))
    return scenario_of_log(read_run(path)), states


def _batched() -> list[CycleRecord]:
    scenario, states = _inputs()
    return list(open_loop_records(make_planner("ke-qp", scenario), states, batched=True))


@cache
def _records() -> tuple[list[CycleRecord], list[CycleRecord]]:
    scenario, states = _inputs()
    ref = list(open_loop_records(make_planner("ke-qp", scenario), states, batched=False))
    return ref, _batched()


def _same(a: CycleRecord, b: CycleRecord) -> None:
    for name in FIELDS:
        if name == "solve_time":
            continue
        va, vb = getattr(a, name), getattr(b, name)
        if isinstance(va, np.ndarray):
            assert type(vb) is np.ndarray and va.shape == vb.shape, name
            np.testing.assert_allclose(vb, va, rtol=0, atol=1e-12, err_msg=name)
        elif isinstance(va, float):
            assert type(vb) is float and va == pytest.approx(vb, rel=0, abs=1e-12), name
        else:
            assert type(va) is type(vb) and va == vb, name


def test_the_solved_cycles_are_block_records_not_filled_until_read() -> None:
    """The fast path is taken: every cycle of the log is solved in the block, and its record is a
    `BlockRecord` with nothing built until a field is read."""
    fresh = _batched()
    assert all(type(r) is BlockRecord for r in fresh)
    assert all(vars(r) == {} for r in fresh)
    assert isinstance(fresh[0], CycleRecord) and dataclasses.is_dataclass(fresh[0])
    fresh[5].dq_cmd  # noqa: B018  # one field read fills that record, and only it
    assert set(vars(fresh[5])) == set(FIELDS)
    assert vars(fresh[6]) == {}


def test_every_field_as_the_cycle_by_cycle_record() -> None:
    ref, got = _records()
    for a, b in zip(ref, got, strict=True):
        _same(a, b)
        assert b.q.flags.writeable and b.dq_cmd.flags.writeable  # the recorder's compiled encoder


def test_copies_pickles_and_replacements_are_the_same_record() -> None:
    _, got = _records()
    r = got[17]
    for other in (pickle.loads(pickle.dumps(r)), copy.copy(r), copy.deepcopy(r)):
        assert type(other) is CycleRecord
        _same(r, other)
    moved = dataclasses.replace(r, t=-1.0)
    assert moved.t == -1.0 and moved.index == r.index
    _same(dataclasses.replace(moved, t=r.t), r)
    assert dataclasses.asdict(r).keys() == set(FIELDS)


def test_equality_is_the_dataclass_one_whatever_the_class() -> None:
    _, got = _records()
    r = got[3]
    plain = CycleRecord(**{name: getattr(r, name) for name in FIELDS})  # the same objects
    assert plain == r and r == plain and r == r
    assert r != dataclasses.replace(plain, iterations=r.iterations + 1)
    assert r != object()


def test_a_field_set_before_any_is_read_keeps_its_value() -> None:
    ref, _ = _records()
    r = _batched()[10]
    r.status = "error"
    r.t = 99.0
    assert r.q is not None  # the other fields made: the assigned ones stay
    assert r.status == "error" and r.t == 99.0
    _same(dataclasses.replace(r, status=ref[10].status, t=ref[10].t), ref[10])
