"""`ke-plan`'s compiled cycle layer (planner/planners/ke_plan_compiled.py, ke_plan_kernel.py)
against its general path (`compiled_cycle=False`): the same records in the closed loop with the
plan followed, re-planned and given up, and cycle by cycle through the fallbacks (crossed
bounds, the task in the cost, the acceleration limit dropped) and the cycles the compiled call
leaves to the general path (the last fallback, a state that is not finite).

The two differ by rounding only (the end-effector position and Jacobian, hence the plan weights
W, from the chain's frames instead of pinocchio); statuses, active sets, iteration counts, row
names, plan fields and re-plan events (but their wall-clock solve times) are equal."""

from __future__ import annotations

import dataclasses
import json
import pickle
from collections import Counter
from typing import Any

import numpy as np
import pytest

from planner.errors import InvalidStateError
from planner.planners.base import CycleInput
from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.ke_plan_compiled import CompiledKePlan
from planner.planners.ke_qp_kernel import (
    DONE_OK,
    DONE_SAFE_RELAXED,
    DONE_TASK_RELAXED,
    NOT_DONE,
)
from planner.planners.registry import make_planner
from planner.robot.frames import IDENTITY_POSE
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario, load_scenario

TOL = 1e-9
"""Rounding of the chain's frames against pinocchio's through the closed loop (seen: 1e-17)."""


def _events(events: list[str], tol: float) -> list[dict[str, Any]]:
    """The events' fields but the wall-clock solve time, floats as `pytest.approx` (the plan
    starts from the state, which differs by rounding)."""
    return [
        {
            k: pytest.approx(v, rel=0, abs=tol) if isinstance(v, float) else v
            for k, v in json.loads(e).items()
            if k != "solve_time_s"
        }
        for e in events
    ]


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
            elif f.name == "plan_events":
                assert _events(vb, 0.0) == _events(va, tol), where
            else:
                assert va == vb, where


def _pair(scenario: Scenario, **settings: object) -> tuple[Any, Any]:
    """(general, compiled) ke-plan planners of the same settings."""
    general = make_planner("ke-plan", scenario, **settings)
    general.compiled_cycle = False  # type: ignore[attr-defined]
    return general, make_planner("ke-plan", scenario, **settings)


def _closed_loop(
    scenario: Scenario, cycles: int, drift_m: float | None = None, **settings: object
) -> tuple[list[list[CycleRecord]], Any]:
    runs = []
    pose = IDENTITY_POSE.copy()
    pose[1] = 0.03  # without drift: 3 cm off the nominal pose, so the first cycle re-plans
    planners = _pair(scenario, **settings)
    for planner in planners:
        sink = ListSink()
        if drift_m is None:
            simulate(scenario, planner, sink, cycles=cycles, base_poses=lambda _k, _t: pose)
        else:
            simulate(scenario, planner, sink, cycles=cycles, platform_drift_m=drift_m)
        runs.append(sink.records)
    fast = planners[1]._compiled_plan
    assert isinstance(fast, CompiledKePlan) and planners[0]._compiled_plan is None
    return runs, fast


def test_closed_loop_with_drift_and_a_replan_equals_the_general_path() -> None:
    """Bridge-I drifting 0.1 m: the platform feedforward every cycle, the first plan followed,
    a re-plan at ~5.7 s (sync: in the cycle) and the new plan followed."""
    scenario = load_scenario("bridge-i")
    (general, compiled), fast = _closed_loop(scenario, 400, drift_m=0.1)
    _assert_close(general, compiled)
    assert {r.plan_version for r in compiled} == {1, 2}
    assert any(r.plan_events for r in compiled)
    assert fast.codes == [0, 400, 0, 0, 0]
    assert {r.plan_status for r in compiled} == {"ok"}
    assert np.isfinite(np.array([r.plan_velocity for r in compiled])).all()


def test_closed_loop_without_a_plan_equals_the_general_path() -> None:
    """Every re-plan rejected: from 4 s the plan is `failed` and the cycle is the paper's QP
    (with the platform feedforward); the plan velocity is NaN."""
    scenario = load_scenario("bridge-i")
    runs, fast = _closed_loop(scenario, 320, replan_accept_clearance_m=10.0, replan_max_age_s=4.0)
    _assert_close(*runs)
    assert Counter(r.plan_status for r in runs[1]).keys() == {"ok", "failed"}
    assert all(np.isnan(r.plan_velocity).all() for r in runs[1] if r.plan_status == "failed")
    assert fast.codes[0] == 0


def _perturbed_inputs(scenario: Scenario, cycles: int) -> list[CycleInput]:
    """A drifting run's states with random joint velocities and offsets: QPs that are
    infeasible, then also without the acceleration limit, then without a solution at all, and
    solver errors (daqp's exit -6: an overdetermined initial active set) whose points miss."""
    sink = ListSink()
    planner = make_planner("ke-plan", scenario, replan="off")
    simulate(scenario, planner, sink, cycles=cycles, platform_drift_m=0.1)
    rng = np.random.default_rng(0)
    scale = np.resize([0.0, 0.1, 1.0, 3.0], len(sink.records))  # a quarter as they were
    inputs = []
    for r, s in zip(sink.records, scale, strict=True):
        q = r.q + rng.normal(size=r.q.shape) * 0.3 * s
        dq = r.dq + rng.uniform(-1.0, 1.0, r.dq.shape) * 1.2 * s
        inputs.append(CycleInput(r.t, r.index, q, dq, r.x_ref, r.xdot_ref, r.base_pose))
    return inputs


def test_every_fallback_equals_the_general_path() -> None:
    scenario = load_scenario("bridge-i")
    inputs = _perturbed_inputs(scenario, 200)
    general, compiled = _pair(scenario, replan="off")
    ref = [general.step(inp) for inp in inputs]
    got = [compiled.step(inp) for inp in inputs]
    _assert_close(ref, got)
    statuses = Counter(r.status for r in ref)
    assert {"ok", "relaxed", "infeasible"} <= statuses.keys()
    codes = compiled._compiled_plan.codes
    # ok, both relaxations and cycles left to the general path (crossed bounds with QP (21)
    # feasible, DONE_BOUNDS_RELAXED, is ke_qp_kernel's test, reached in test_ke_qp_compiled.py)
    assert all(codes[c] for c in (NOT_DONE, DONE_OK, DONE_TASK_RELAXED, DONE_SAFE_RELAXED))
    # the `infeasible` cycles are the general path's (the compiled call leaves them), and so
    # are those with a pair the compiled distance does not answer (the ×3 offsets)
    assert codes[NOT_DONE] >= statuses["infeasible"]


def test_a_state_that_is_not_finite_is_the_general_paths_error() -> None:
    scenario = load_scenario("bridge-i")
    inputs = _perturbed_inputs(scenario, 3)
    for planner in _pair(scenario, replan="off"):
        planner.step(inputs[0])
        bad = dataclasses.replace(inputs[1], dq=np.array([0.0, np.nan, 0.0, 0.0, 0.0]))
        with pytest.raises(InvalidStateError, match="dq"):
            planner.step(bad)
        assert planner.step(inputs[2]).status in ("ok", "relaxed", "infeasible")


def test_only_a_daqp_cycle_layer_is_compiled() -> None:
    scenario = load_scenario("bridge-i")
    assert CompiledKePlan.of(make_planner("ke-plan", scenario)) is not None
    assert CompiledKePlan.of(make_planner("ke-plan", scenario, cycle_solver="alm")) is None
    assert CompiledKePlan.of(make_planner("ke-qp", scenario)) is None  # no plan layer


def test_a_ke_plan_with_its_compiled_cycle_pickles() -> None:
    scenario = load_scenario("bridge-i")
    planner = make_planner("ke-plan", scenario, replan="off")
    simulate(scenario, planner, ListSink(), cycles=3)
    copy = pickle.loads(pickle.dumps(planner))
    a, b = ListSink(), ListSink()
    simulate(scenario, planner, a, cycles=20)
    simulate(scenario, copy, b, cycles=20)
    _assert_close(a.records, b.records, tol=0.0)
    assert copy._compiled_plan is not None and copy._compiled_plan is not planner._compiled_plan


def test_kept_records_do_not_share_their_arrays_across_cycles() -> None:
    scenario = load_scenario("bridge-i")
    sink = ListSink()
    simulate(scenario, make_planner("ke-plan", scenario, replan="off"), sink, cycles=300)
    sink.records[10].plan_velocity[0] = 123.0
    assert sink.records[11].plan_velocity[0] != 123.0
    assert sink.records[0].plan_events is not sink.records[1].plan_events
