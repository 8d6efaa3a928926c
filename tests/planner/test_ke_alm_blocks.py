"""`ke-alm`'s closed loop in compiled blocks (planner/sim/closed_loop_block.py `KeAlmBlocks`,
planner/planners/ke_alm_kernel.py `ke_alm_block`) against its per-cycle path (the same compiled
cycle called once per cycle, `simulate(compiled_blocks=False)`), the solver's warm-start memory
carried through each block.

The two differ only in M(q): the blocks compute it from the chain's bodies, the per-cycle step
takes pinocchio's (`pin.crba`), which agree to rounding (~1e-16 of the largest entry). With
the per-cycle step given the chain's M (`_chain_crba`), the records, the memory the general
path starts from and the solver's memory at the end are equal bit for bit; with pinocchio's,
the records agree to rounding with the same statuses and iteration counts."""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from test_ke_qp_compiled import _assert_close

from planner.planners import ke_alm_kernel
from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.registry import make_planner
from planner.robot.chain_frames import chain_frames
from planner.robot.chain_mass import chain_bodies, mass_matrix_into
from planner.sim.closed_loop_block import PoseTable
from planner.sim.simulator import SimulationResult, disturbance_for, simulate
from planner.world.scenario import Scenario, load_scenario

CYCLES = 5300
"""Past Bridge-I's joint 5 limit (from cycle ~5160: QP (21) infeasible, the relaxed fallback),
20 blocks of 256 cycles."""


def _drifting() -> Scenario:
    sc = load_scenario("bridge-i")
    drift = dataclasses.replace(sc.drift, lateral_m=0.05, heading_rad=0.02, along_m=0.03)
    return dataclasses.replace(sc, drift=drift)


def _chain_crba(planner: Any) -> Any:
    """`pin.crba` as the blocks compute M(q): from the chain's bodies."""
    model = planner.model
    chain = model.serial_chain()
    bodies = chain_bodies(model.model)

    def crba(_model: Any, _data: Any, q: Any) -> np.ndarray:
        R, p = chain_frames(q, *chain.arrays[:5])
        H = np.empty((model.n, model.n))
        mass_matrix_into(R, p, chain.parent, chain.axis, chain.prismatic, chain.support, *bodies, H)
        return H

    return crba


def _memory(solver: Any) -> tuple[Any, ...]:
    """The solver's warm-start memory (shape, y, ρ, q̇), copied."""
    y, x = solver._y, solver._x
    return (
        solver._shape,
        None if y is None else y.copy(),
        float(solver._rho),
        None if x is None else x.copy(),
    )


def _same_memory(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    return bool(
        a[0] == b[0]
        and a[2] == b[2]
        and all(
            (u is None and v is None) or (u is not None and v is not None and np.array_equal(u, v))
            for u, v in ((a[1], b[1]), (a[3], b[3]))
        )
    )


def _run(
    scenario: Scenario, blocks: bool, cycles: int = CYCLES, **kw: Any
) -> tuple[list[CycleRecord], SimulationResult, Any, list[tuple[int, tuple[Any, ...]]]]:
    """The records, the result, the planner and, for each cycle the general path ran (its
    `solve_velocity`), the cycle and the solver memory it started from."""
    planner = make_planner("ke-alm", scenario, collision=True)
    general: list[tuple[int, tuple[Any, ...]]] = []
    solve = planner.solve_velocity

    def counted(ctx: Any) -> Any:
        general.append((int(ctx.inp.index), _memory(planner.solver)))
        return solve(ctx)

    planner.solve_velocity = counted
    sink = ListSink()
    result = simulate(scenario, planner, sink, cycles=cycles, compiled_blocks=blocks, **kw)
    return sink.records, result, planner, general


def _assert_equal(ref: list[CycleRecord], got: list[CycleRecord]) -> None:
    """Every record field but the wall-clock solve_time equal, bit for bit."""
    assert len(ref) == len(got)
    for a, b in zip(ref, got, strict=True):
        for f in dataclasses.fields(CycleRecord):
            if f.name == "solve_time":
                continue
            va, vb = getattr(a, f.name), getattr(b, f.name)
            where = f"cycle {a.index} field {f.name}"
            if isinstance(va, np.ndarray):
                assert va.shape == vb.shape and va.tobytes() == vb.tobytes(), where
            else:
                assert va == vb, where


def test_blocks_give_the_per_cycle_records_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """Over 20 blocks with the platform drifting, both fallbacks' region included, and the
    solver's memory after the run."""
    sc = _drifting()
    monkeypatch.setattr(pin, "crba", _chain_crba(make_planner("ke-alm", sc)))
    ref, ref_result, ref_planner, _ = _run(sc, blocks=False)
    got, result, planner, _ = _run(sc, blocks=True)
    assert ref_result.block_cycles == 0 and result.block_cycles == CYCLES
    assert len({r.base_pose.tobytes() for r in got}) > CYCLES // 2  # the platform moved
    statuses = Counter(r.status for r in got)
    assert statuses["relaxed"] >= 100 and statuses["ok"] >= 1000
    assert len({r.iterations for r in got}) > 1  # the warm start matters
    _assert_equal(ref, got)
    assert np.array_equal(result.q, ref_result.q) and np.array_equal(result.dq, ref_result.dq)
    assert result.status_counts == ref_result.status_counts
    assert ref_planner.solver._shape is not None
    assert _same_memory(_memory(planner.solver), _memory(ref_planner.solver))
    # the per-cycle step and the blocks ran the same compiled code, compiled once
    assert len(ke_alm_kernel.ke_alm_block.signatures) == 1  # type: ignore[attr-defined]


def test_blocks_give_the_per_cycle_records_with_pinocchios_mass_matrix() -> None:
    """As `simulate` runs: M(q) to rounding, the statuses and iterations the same."""
    sc = load_scenario("bridge-i")
    ref, ref_result, _, _ = _run(sc, blocks=False)
    got, result, _, _ = _run(sc, blocks=True)
    assert result.block_cycles == CYCLES
    _assert_close(ref, got, tol=1e-9)
    assert [r.iterations for r in ref] == [r.iterations for r in got]
    assert result.status_counts == ref_result.status_counts


def _jumping_table(sc: Scenario, cycles: int, at: int) -> PoseTable:
    """The drift, with the platform thrown 20 m along the bridge for three cycles from `at`: the
    arm's segments then reach past the bridge prisms' x-range, pairs the compiled distance leaves
    to the general path (collision_kernel's FALLBACK), so the compiled cycle does not finish."""
    drift = disturbance_for(sc, 0)
    poses = np.array([drift.pose(k * sc.dt) for k in range(cycles)])
    poses[at : at + 3, 0] += 20.0
    return PoseTable(poses)


def test_a_cycle_left_to_the_general_path_resumes_from_the_per_cycle_memory(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A cycle the compiled code does not finish, in the middle of a block: the block ends
    before it, the solver holds the memory of the block's last cycle done, the general path runs
    it from there (the same memory as cycle by cycle, bit for bit), and the next block goes on
    from the general path's."""
    sc = _drifting()
    cycles, at = 700, 300  # the jump in the second block
    monkeypatch.setattr(pin, "crba", _chain_crba(make_planner("ke-alm", sc)))
    table = _jumping_table(sc, cycles, at)
    ref, ref_result, ref_planner, ref_general = _run(sc, False, cycles, base_poses=table)
    got, result, planner, general = _run(sc, True, cycles, base_poses=table)
    left = [k for k, _ in general]
    assert left == [k for k, _ in ref_general] == [at, at + 1, at + 2]
    assert result.block_cycles == cycles - len(left)
    assert any(m[0] is not None for _, m in general)  # a warm memory handed over
    for (k, m), (_, m_ref) in zip(general, ref_general, strict=True):
        assert _same_memory(m, m_ref), k
    _assert_equal(ref, got)
    assert result.status_counts == ref_result.status_counts
    assert _same_memory(_memory(planner.solver), _memory(ref_planner.solver))
