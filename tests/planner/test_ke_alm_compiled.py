"""`ke-alm`'s compiled cycle (planner/planners/ke_alm_compiled.py, ke_alm_kernel.py, the PHR-ALM of
planner/qp/solvers/alm_kernel.py) against the general path of `KineticEnergyPlanner` with the
Python `ALMSolver` (`compiled_cycle=False`): the same records, closed loop and open loop, for the
usual cycle, the fallbacks the compiled cycle takes and the cycles it leaves to the general path
(which then continues from the solver memory the compiled cycles left, and back).

They differ by rounding only (the chain's frames against pinocchio's, own loops against
BLAS/LAPACK); statuses, iteration counts (the ALM's outer iterations), active sets and row names
are equal."""

from __future__ import annotations

from collections import Counter
from typing import Any

import pytest
from test_ke_qp_compiled import _assert_close, _log, _perturbed

from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.ke_alm_compiled import CompiledKeAlm
from planner.planners.open_loop import open_loop_records
from planner.planners.registry import make_planner
from planner.sim.simulator import simulate
from planner.world.scenario import load_scenario


def _planners(scenario: Any, **settings: Any) -> tuple[Any, Any, list[int]]:
    """The general path, the compiled one, and the cycles the compiled one left to the general
    path (its `solve_velocity` calls, by cycle index)."""
    general = make_planner("ke-alm", scenario, **settings)
    general.compiled_cycle = False
    compiled = make_planner("ke-alm", scenario, **settings)
    left: list[int] = []
    solve = compiled.solve_velocity

    def counted(ctx: Any) -> Any:
        left.append(int(ctx.inp.index))
        return solve(ctx)

    compiled.solve_velocity = counted
    return general, compiled, left


def _closed(scenario: Any, planner: Any, cycles: int, **run: Any) -> list[CycleRecord]:
    """`simulate` cycle by cycle: the compiled cycle `step` calls (the closed-loop blocks, which
    run the same compiled code, are held to it in test_ke_alm_blocks.py)."""
    sink = ListSink()
    simulate(scenario, planner, sink, cycles=cycles, compiled_blocks=False, **run)
    return sink.records


@pytest.mark.parametrize(
    ("scenario_name", "cycles", "drift_m"), [("bridge-i", 5300, 0.0), ("bridge-ii", 600, 0.1)]
)
def test_closed_loop_compiled_equals_the_general_path(
    scenario_name: str, cycles: int, drift_m: float
) -> None:
    """`simulate`, the state fed back. Bridge-I's run ends on its joint 5 limit (from cycle
    ~5160: QP (21) infeasible, the task-in-the-cost fallback, compiled too); the Bridge-II run
    has the platform drifting."""
    scenario = load_scenario(scenario_name)
    general, compiled, left = _planners(scenario)
    ref = _closed(scenario, general, cycles, platform_drift_m=drift_m)
    got = _closed(scenario, compiled, cycles, platform_drift_m=drift_m)
    assert type(compiled._compiled) is CompiledKeAlm and general._compiled is None
    _assert_close(ref, got, tol=1e-9)
    assert not left  # every cycle compiled
    statuses = Counter(r.status for r in got)
    if scenario_name == "bridge-i":
        assert statuses["relaxed"] >= 100 and statuses["ok"] >= 5000
    assert any(r.base_pose[1] != 0.0 for r in got) == (drift_m > 0)


def test_closed_loop_with_the_band_on_the_previous_command() -> None:
    scenario = load_scenario("bridge-i")
    general, compiled, left = _planners(scenario, accel_band="command")
    _assert_close(_closed(scenario, general, 400), _closed(scenario, compiled, 400), tol=1e-9)
    assert not left


@pytest.mark.parametrize(
    "solver_settings", [{"warm": False}, {"polish": False, "scale": False}, {"tol": 1e-8}]
)
def test_closed_loop_with_other_solver_settings(solver_settings: dict[str, Any]) -> None:
    """The settings the kernel reads (`alm_kernel.settings_tuple`) are the solver's."""
    scenario = load_scenario("bridge-i")
    general, compiled, left = _planners(scenario, solver_settings=solver_settings)
    ref = _closed(scenario, general, 300)
    _assert_close(ref, _closed(scenario, compiled, 300), tol=1e-9)
    assert not left
    if not solver_settings.get("warm", True):
        assert compiled.solver._shape is None


def test_open_loop_fallbacks_and_general_cycles_hand_the_memory_over() -> None:
    """Recorded states with random velocities and offsets, cycle by cycle: QPs infeasible, then
    also without the acceleration limit, then without a solution (the general path's cycles,
    after which the compiled cycle goes on from the memory the Python solver left)."""
    scenario, states = _log("bridge-i.ke-qp.mcap")
    sub = _perturbed(states, 300)
    general, compiled, left = _planners(scenario)
    ref = list(open_loop_records(general, sub, batched=True))
    got = list(open_loop_records(compiled, sub, batched=True))
    _assert_close(ref, got)
    statuses = Counter(r.status for r in ref)
    assert statuses["relaxed"] >= 20 and statuses["infeasible"] >= 1
    assert 0 < len(left) < len(sub) // 2
    by_index = {r.index: r for r in got}
    after = {i + 1 for i in left} - set(left)  # compiled cycles right after a general one
    assert after and all(by_index[i].status in ("ok", "relaxed") for i in after if i in by_index)
    # the recorded run itself: every cycle compiled, the same records
    general, compiled, left = _planners(scenario)
    _assert_close(
        list(open_loop_records(general, states, batched=True)),
        list(open_loop_records(compiled, states, batched=True)),
    )
    assert not left
