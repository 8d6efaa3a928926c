"""Batched open-loop replay (planner/planners/open_loop.py) against the cycle-by-cycle path: every
field of every record of whole recorded logs equal to 1e-12 (names, statuses, active sets and
iteration counts exactly), including the cycles the compiled loop hands back to `planner.step`,
and DAQP's C entry point against the `daqp.solve` wrapper."""

from __future__ import annotations

import dataclasses
from functools import cache
from pathlib import Path

import daqp
import numpy as np
import pytest

from birm_logs.io.log_reader import read_cycles, read_run
from birm_logs.runs.recorded_runs import recorded_states, scenario_of_log
from planner.errors import InvalidStateError
from planner.planners import open_loop
from planner.planners.cycle_record import CycleRecord
from planner.planners.open_loop import RecordedStates, batchable, open_loop_records
from planner.planners.registry import make_planner
from planner.qp.solvers import daqp_direct, daqp_workspace
from planner.world.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-12


def test_the_installed_daqp_has_the_known_layout() -> None:
    """The lock pins daqp; a new release needs its structs checked (daqp_direct.py)."""
    assert daqp_direct.available()


@cache
def _log(name: str) -> tuple[Scenario, RecordedStates]:
    path = ROOT / "sample_logs" / name
    states = recorded_states(read_cycles(path))
    return scenario_of_log(read_run(path)), states


def _assert_same(ref: list[CycleRecord], got: list[CycleRecord]) -> None:
    assert len(ref) == len(got)
    for a, b in zip(ref, got, strict=True):
        for f in dataclasses.fields(CycleRecord):
            if f.name == "solve_time":  # a wall-clock time, not a result
                continue
            va, vb = getattr(a, f.name), getattr(b, f.name)
            where = f"cycle {a.index} field {f.name}"
            if isinstance(va, np.ndarray):
                assert va.shape == vb.shape, where
                np.testing.assert_allclose(vb, va, rtol=0, atol=TOL, err_msg=where)
            elif isinstance(va, float):
                assert vb == pytest.approx(va, rel=0, abs=TOL), where
            else:
                assert va == vb, where


def _both(scenario: Scenario, states: RecordedStates, **settings: object) -> list[CycleRecord]:
    planner = make_planner("ke-qp", scenario, **settings)
    assert batchable(planner)
    ref = list(open_loop_records(planner, states, batched=False))
    got = list(open_loop_records(planner, states, batched=True))
    _assert_same(ref, got)
    return got


@pytest.mark.parametrize("log", ["bridge-i.ke-qp.mcap", "bridge-i.ke-alm.drift-0.2.mcap"])
def test_whole_log_batched_equals_cycle_by_cycle(log: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A recorded Bridge-I log (the drift one moves the platform: the obstacle velocity from the
    previous pose), in blocks small enough that the previous pose crosses block boundaries."""
    monkeypatch.setattr(open_loop, "BLOCK_CYCLES", 500)
    scenario, states = _log(log)
    got = _both(scenario, states)
    assert {r.status for r in got} <= {"ok", "relaxed"}
    assert any(r.base_pose[1] != 0.0 for r in got) == ("drift" in log)


def test_without_collision_rows_the_distances_are_still_recorded() -> None:
    scenario, states = _log("bridge-i.ke-qp.mcap")
    sub = RecordedStates(*(getattr(states, f.name)[:200] for f in dataclasses.fields(states)))
    got = _both(scenario, sub, collision=False)
    assert all(r.a_rows.shape == (0, 5) and r.distances.size > 0 for r in got)


def test_cycles_off_the_compiled_path_go_through_step() -> None:
    """Infeasible tasks (the reference moved far away: daqp's exit is not optimal, the planner's
    fallbacks relax the cycle) and crossed bounds (a measured velocity outside the band), in the
    middle of a block: the compiled loop's fallbacks, or `planner.step` for a cycle it leaves, give
    the reference's records (tests/planner/test_ke_qp_compiled.py holds both to the general
    path)."""
    scenario, states = _log("bridge-i.ke-qp.mcap")
    n = 300
    fields = {f.name: getattr(states, f.name)[:n].copy() for f in dataclasses.fields(states)}
    fields["x_ref"][100:110] += 5.0
    fields["dq"][150] = 10.0
    sub = RecordedStates(**fields)
    got = _both(scenario, sub)
    assert {got[k].status for k in range(100, 110)} != {"ok"}
    assert got[150].status == "relaxed"


def test_the_compiled_block_takes_the_fallbacks_itself() -> None:
    """The cycles made infeasible above are solved inside the compiled block by the first
    fallback (the task in the cost), not handed to `planner.step`: the equality above holds the
    block's own fallback path (its QP, residuals and active set) to the cycle-by-cycle one."""
    from planner.planners.ke_qp_kernel import DONE_OK, DONE_TASK_RELAXED

    scenario, states = _log("bridge-i.ke-qp.mcap")
    n = 200
    fields = {f.name: getattr(states, f.name)[:n].copy() for f in dataclasses.fields(states)}
    fields["x_ref"][100:110] += 5.0
    sub = RecordedStates(**fields)
    plan = open_loop._BatchPlan.of(make_planner("ke-qp", scenario), sub)
    assert plan is not None
    arrays = [sub.q, sub.dq, sub.x_ref, sub.xdot_ref, sub.base_pose]
    codes = plan._solve_block(*(np.ascontiguousarray(a) for a in arrays), 0, n)[0]
    assert codes[100:110].tolist() == [DONE_TASK_RELAXED] * 10
    assert set(codes[:100].tolist()) == {DONE_OK}


def test_a_cycle_does_not_depend_on_the_cycles_solved_before_it() -> None:
    """A block reuses one set of scratch arrays (frames, bounds, damper distances and points)
    from cycle to cycle: a cycle's record is the same bit for bit whatever the block solved before
    it (here infeasible and crossed-bound cycles, which take the fallbacks, against none), on the
    drifting log (the obstacle velocity from the previous pose)."""
    scenario, states = _log("bridge-i.ke-alm.drift-0.2.mcap")
    fields = {f.name: getattr(states, f.name)[:400].copy() for f in dataclasses.fields(states)}
    fields["x_ref"][100:110] += 5.0
    fields["dq"][120] = 10.0
    full = RecordedStates(**fields)
    start = 137
    tail = RecordedStates(**{name: a[start:] for name, a in fields.items()})
    after = list(open_loop_records(make_planner("ke-qp", scenario), full))[start + 1 :]
    alone = list(open_loop_records(make_planner("ke-qp", scenario), tail))[
        1:
    ]  # has its pose before
    assert len(after) == len(alone) == 400 - start - 1
    for a, b in zip(after, alone, strict=True):
        for f in dataclasses.fields(CycleRecord):
            if f.name == "solve_time":
                continue
            va, vb = getattr(a, f.name), getattr(b, f.name)
            if isinstance(va, np.ndarray):
                assert va.tobytes() == vb.tobytes() and va.shape == vb.shape, (a.index, f.name)
            else:
                assert va == vb, (a.index, f.name)


def test_a_non_finite_state_fails_at_its_cycle_as_cycle_by_cycle() -> None:
    scenario, states = _log("bridge-i.ke-qp.mcap")
    fields = {f.name: getattr(states, f.name)[:50].copy() for f in dataclasses.fields(states)}
    fields["q"][20, 2] = np.nan
    sub = RecordedStates(**fields)
    planner = make_planner("ke-qp", scenario)
    seen = 0
    with pytest.raises(InvalidStateError, match="q"):
        for _ in open_loop_records(planner, sub):
            seen += 1
    assert seen == 20


def test_planners_with_memory_go_cycle_by_cycle() -> None:
    scenario, _ = _log("bridge-i.ke-qp.mcap")
    assert not batchable(make_planner("ke-alm", scenario))
    assert not batchable(make_planner("wpinv", scenario))
    assert not batchable(make_planner("ke-qp", scenario, accel_band="command"))


def test_daqp_entry_point_equals_the_wrapper() -> None:
    """Random QPs of the planner's shapes (5 variables, bounds, 0–12 rows; 3 equalities, or none
    as the relaxed QPs), feasible and not: the same exit flag and iteration count, and at an
    optimum the same point and multipliers, bit for bit. Each QP twice: by `daqp_quadprog`,
    and in one workspace kept for all of them (daqp_workspace.py), so a QP's state left in it
    would show in the next."""
    rng = np.random.default_rng(7)
    settings = {"primal_tol": 1e-9, "eq_reduction": 1}
    st = daqp_direct.settings_struct(settings)
    import ctypes

    address = ctypes.addressof(st)
    problem = np.zeros(daqp_direct.PROBLEM_WORDS, dtype=np.int64)
    result = np.zeros(daqp_direct.RESULT_WORDS, dtype=np.int64)
    none = np.zeros(daqp_workspace.WORKSPACE_WORDS, dtype=np.int64)
    kept = np.zeros(daqp_workspace.WORKSPACE_WORDS, dtype=np.int64)
    daqp_workspace.workspace_setup(kept, 5, 5 + 3 + 12, address)
    flags = set()
    try:
        for trial in range(400):
            n, p = 5, int(rng.integers(0, 13))
            e = 0 if trial % 4 == 3 else 3  # a relaxed QP: no equalities
            B = rng.normal(size=(n, n))
            H = B @ B.T + 0.1 * np.eye(n)
            A = np.ascontiguousarray(rng.normal(size=(e + p, n)))
            xdot = rng.normal(size=e) * (0.1 if trial % 3 else 3.0)
            bu = np.concatenate((np.full(n, 1.0), xdot, rng.normal(size=p)))
            bl = np.concatenate((np.full(n, -1.0), xdot, np.full(p, -1e30)))
            sense = np.zeros(n + e + p, dtype=np.intc)
            sense[n : n + e] = 5
            f = np.zeros(n) if e else rng.normal(size=n)
            x_ref, _, flag_ref, info = daqp.solve(H, f, A, bu, bl, sense, **settings)
            for workspace in (none, kept):
                x = np.empty(n)
                lam = np.empty(n + e + p)
                flag, iters = daqp_direct.quadprog(
                    H, f, A, bu, bl, sense, n, address, x, lam, problem, result, workspace
                )
                flags.add(flag)
                assert (flag, iters) == (flag_ref, info["iterations"]), trial
                if flag in (1, 2):  # otherwise daqp leaves x and lam unwritten
                    np.testing.assert_array_equal(x, x_ref)
                    np.testing.assert_array_equal(lam, info["lam"])
            # the kept workspace did solve it (quadprog falls back when it cannot)
            result[2:] = 0
            assert daqp_workspace.solve_in_workspace(
                kept, n, n, sense, problem.ctypes.data, result.ctypes.data, result
            )
            assert (np.int32(result[4] & 0xFFFFFFFF), result[4] >> 32) == (flag_ref, iters)
    finally:
        daqp_workspace.workspace_free(kept)
    assert 1 in flags and -1 in flags


def test_settings_the_wrapper_does_not_take_are_refused() -> None:
    with pytest.raises(TypeError):
        daqp_direct.settings_struct({"no_such_setting": 1})
    assert daqp_direct.settings_struct({"iter_limit": 7}).iter_limit == 7  # type: ignore[attr-defined]
