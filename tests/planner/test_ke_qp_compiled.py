"""`ke-qp`'s compiled cycle (planner/planners/ke_qp_compiled.py, ke_qp_kernel.py) against the
general path of `KineticEnergyPlanner` (`compiled_cycle=False`): the same records, open loop
(batched and cycle by cycle) and closed loop, for the usual cycle and every fallback the compiled
cycle takes (crossed bounds, the task in the cost, the acceleration limit dropped), and the cycles
it leaves to the general path (the last fallback).

The two differ by rounding only: the compiled cycle takes the end-effector position and Jacobian
from the chain's frames, the general path from pinocchio, and builds the relaxed QP's H + w JᵀJ
in its own summation order; statuses, active sets, iteration counts and row names are equal."""

from __future__ import annotations

import dataclasses
import pickle
from collections import Counter
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from birm_logs.io.log_reader import read_cycles, read_run
from birm_logs.runs.recorded_runs import recorded_states, scenario_of_log
from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.ke_qp_compiled import CompiledKeQp
from planner.planners.ke_qp_kernel import (
    DONE_BOUNDS_RELAXED,
    DONE_OK,
    DONE_SAFE_RELAXED,
    DONE_TASK_RELAXED,
    NOT_DONE,
)
from planner.planners.open_loop import RecordedStates, _BatchPlan, open_loop_records
from planner.planners.registry import make_planner
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-10
"""Rounding of the chain's frames against pinocchio's, through one QP solve (seen: 2e-14)."""


@cache
def _log(name: str) -> tuple[Scenario, RecordedStates]:
    path = ROOT / "sample_logs" / name
    return scenario_of_log(read_run(path)), recorded_states(read_cycles(path))


def _assert_close(ref: list[CycleRecord], got: list[CycleRecord], tol: float = TOL) -> None:
    assert len(ref) == len(got)
    for a, b in zip(ref, got, strict=True):
        for f in dataclasses.fields(CycleRecord):
            if f.name == "solve_time":  # a wall-clock time, not a result
                continue
            va, vb = getattr(a, f.name), getattr(b, f.name)
            where = f"cycle {a.index} field {f.name}"
            if isinstance(va, np.ndarray):
                assert va.shape == vb.shape, where
                np.testing.assert_allclose(vb, va, rtol=0, atol=tol, err_msg=where)
            elif isinstance(va, float):
                assert vb == pytest.approx(va, rel=0, abs=tol), where
            else:
                assert va == vb, where


def _general(scenario: Scenario, **settings: object) -> object:
    planner = make_planner("ke-qp", scenario, **settings)
    planner.compiled_cycle = False  # type: ignore[attr-defined]
    return planner


def _codes(scenario: Scenario, states: RecordedStates) -> Counter[int]:
    plan = _BatchPlan.of(make_planner("ke-qp", scenario), states)
    assert plan is not None
    arrays = [
        np.ascontiguousarray(a)
        for a in (states.q, states.dq, states.x_ref, states.xdot_ref, states.base_pose)
    ]
    return Counter(plan._solve_block(*arrays, 0, len(states))[0].tolist())


def _perturbed(states: RecordedStates, n: int) -> RecordedStates:
    """Recorded states with random joint velocities and offsets: QPs that are infeasible, then
    also without the acceleration limit, then without a solution at all, and crossed bounds."""
    rng = np.random.default_rng(0)
    fields = {f.name: getattr(states, f.name)[:n].copy() for f in dataclasses.fields(states)}
    fields["dq"] = rng.uniform(-1.0, 1.0, fields["dq"].shape) * 1.2
    fields["q"] += rng.normal(size=fields["q"].shape) * 0.3
    return RecordedStates(**fields)


def _states_of(records: list[CycleRecord]) -> RecordedStates:
    return RecordedStates(
        np.array([r.t for r in records]),
        np.array([r.index for r in records]),
        *(np.array([getattr(r, k) for r in records]) for k in ("q", "dq", "x_ref", "xdot_ref")),
        np.array([r.base_pose for r in records]),
    )


@pytest.mark.parametrize("log", ["bridge-i.ke-qp.mcap", "bridge-i.ke-plan.drift-0.1.mcap"])
def test_open_loop_compiled_equals_the_general_path(log: str) -> None:
    """Whole recorded logs (the ke-plan one drifts and has QP (21) infeasible in most cycles:
    the task-in-the-cost fallback), batched and cycle by cycle."""
    scenario, states = _log(log)
    ref = list(open_loop_records(_general(scenario), states, batched=False))  # type: ignore[arg-type]
    planner = make_planner("ke-qp", scenario)
    one_by_one = list(open_loop_records(planner, states, batched=False))
    batched = list(open_loop_records(planner, states, batched=True))
    _assert_close(ref, one_by_one)
    _assert_close(ref, batched)
    codes = _codes(scenario, states)
    assert set(codes) == ({DONE_OK, DONE_TASK_RELAXED} if "ke-plan" in log else {DONE_OK})


def test_every_fallback_equals_the_general_path() -> None:
    scenario, states = _log("bridge-i.ke-qp.mcap")
    sub = _perturbed(states, 200)
    codes = _codes(scenario, sub)
    assert {NOT_DONE, DONE_TASK_RELAXED, DONE_SAFE_RELAXED} <= set(codes)
    ref = list(open_loop_records(_general(scenario), sub, batched=False))  # type: ignore[arg-type]
    planner = make_planner("ke-qp", scenario)
    _assert_close(ref, list(open_loop_records(planner, sub, batched=False)))
    _assert_close(ref, list(open_loop_records(planner, sub, batched=True)))
    assert "infeasible" in {r.status for r in ref}  # the NOT_DONE cycles: the general path's


@pytest.mark.parametrize(
    ("scenario_name", "cycles", "drift_m"), [("bridge-i", 5300, 0.0), ("bridge-ii", 600, 0.1)]
)
def test_closed_loop_compiled_equals_the_general_path(
    scenario_name: str, cycles: int, drift_m: float
) -> None:
    """`simulate`: the state feeds back, the rounding stays rounding. Bridge-I's run ends on its
    joint 5 limit (from cycle ~5160: crossed bounds, then QP (21) infeasible); the Bridge-II run
    has the platform drifting."""
    scenario = load_scenario(scenario_name)
    runs = []
    for planner in (_general(scenario), make_planner("ke-qp", scenario)):
        sink = ListSink()
        simulate(scenario, planner, sink, cycles=cycles, platform_drift_m=drift_m)  # type: ignore[arg-type]
        runs.append(sink.records)
    _assert_close(runs[0], runs[1], tol=1e-9)
    assert any(r.base_pose[1] != 0.0 for r in runs[1]) == (drift_m > 0)
    if scenario_name == "bridge-i":
        codes = _codes(scenario, _states_of(runs[1]))
        assert {DONE_OK, DONE_BOUNDS_RELAXED, DONE_TASK_RELAXED} <= set(codes)


def test_closed_loop_with_the_band_on_the_previous_command() -> None:
    scenario = load_scenario("bridge-i")
    runs = []
    for planner in (
        _general(scenario, accel_band="command"),
        make_planner("ke-qp", scenario, accel_band="command"),
    ):
        sink = ListSink()
        simulate(scenario, planner, sink, cycles=300)  # type: ignore[arg-type]
        runs.append(sink.records)
    _assert_close(runs[0], runs[1], tol=1e-9)


def test_only_ke_qp_has_a_compiled_cycle() -> None:
    scenario = load_scenario("bridge-i")
    assert CompiledKeQp.of(make_planner("ke-qp", scenario)) is not None
    for name in ("ke-alm", "wpinv", "pnn"):
        assert CompiledKeQp.of(make_planner(name, scenario)) is None, name


def test_a_planner_with_its_compiled_cycle_pickles() -> None:
    """A planner goes to worker processes (fleet replay): the compiled cycle (a ctypes struct) is
    left behind and found again by the copy."""
    scenario = load_scenario("bridge-i")
    planner = make_planner("ke-qp", scenario)
    simulate(scenario, planner, ListSink(), cycles=3)
    copy = pickle.loads(pickle.dumps(planner))
    a, b = ListSink(), ListSink()
    simulate(scenario, planner, a, cycles=20)
    simulate(scenario, copy, b, cycles=20)
    _assert_close(a.records, b.records, tol=0.0)


def test_kept_records_do_not_share_their_arrays_across_cycles() -> None:
    """Record arrays are views of the compiled cycle's output slots: each cycle its own slot."""
    scenario = load_scenario("bridge-i")
    sink = ListSink()
    simulate(scenario, make_planner("ke-qp", scenario), sink, cycles=600)
    cmds = np.array([r.dq_cmd for r in sink.records])
    assert len({c.tobytes() for c in cmds}) > 500
    sink.records[10].dq_cmd[0] = 123.0  # a consumer writing into one record changes only it
    assert sink.records[11].dq_cmd[0] != 123.0
    assert [r.plan_events for r in sink.records[:2]] == [[], []]
    assert sink.records[0].plan_events is not sink.records[1].plan_events
