"""`simulate`'s compiled blocks for `ke-qp` (planner/sim/closed_loop_block.py,
closed_loop_kernel.py) against the general path (`compiled_cycle=False`, cycle by cycle): the
same records to rounding over hundreds of closed-loop cycles with a drifting platform, with a
recorded pose table (closed-loop replay), and across a block ended early; that the blocks are
taken (their cycle count); and their parts against the Python they replace (the path, the drift,
`pin.crba`)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from test_ke_qp_compiled import _assert_close, _general

from planner.planners.closed_loop_parts import drift_pose, path_sample
from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.registry import make_planner
from planner.robot.chain_frames import chain_frames
from planner.robot.chain_mass import chain_bodies, mass_matrix_into
from planner.sim import closed_loop_block
from planner.sim.closed_loop_block import PoseTable, _path_tables, _signal_rows
from planner.sim.simulator import SimulationResult, disturbance_for, simulate
from planner.world.scenario import Scenario, load_scenario

CYCLES = 400
TOL = 1e-9
"""M(q) from the chain's bodies against pin.crba (rounding, ~1e-13 of its largest entry),
through a QP solve per cycle and the servo, fed back over hundreds of cycles (seen: 5e-15)."""


def _drifting() -> Scenario:
    """Bridge-I with its platform wandering sideways, turning and moving along the bridge."""
    sc = load_scenario("bridge-i")
    drift = dataclasses.replace(sc.drift, lateral_m=0.05, heading_rad=0.02, along_m=0.03)
    return dataclasses.replace(sc, drift=drift)


def _run(scenario: Scenario, planner: Any, **kw: Any) -> tuple[list[CycleRecord], SimulationResult]:
    sink = ListSink()
    result = simulate(scenario, planner, sink, cycles=CYCLES, **kw)
    return sink.records, result


def test_blocks_give_the_general_paths_records_under_drift() -> None:
    sc = _drifting()
    ref, ref_result = _run(sc, _general(sc))
    got, result = _run(sc, make_planner("ke-qp", sc))
    assert result.block_cycles == CYCLES  # every cycle in a block, none by `step`
    assert ref_result.block_cycles == 0
    assert len({r.base_pose.tobytes() for r in got}) > CYCLES // 2  # the platform moved
    assert any(r.base_pose[5] != 0.0 for r in got)  # and turned
    _assert_close(ref, got, TOL)
    np.testing.assert_allclose(result.q, ref_result.q, rtol=0, atol=TOL)
    assert result.status_counts == ref_result.status_counts


def test_blocks_read_a_pose_table() -> None:
    """Closed-loop replay hands `simulate` a `PoseTable`: still blocks, row k at cycle k."""
    sc = _drifting()
    drift = disturbance_for(sc, 0)
    poses = np.array([drift.pose(k * sc.dt) for k in range(CYCLES - 50)])  # shorter: last row
    ref, _ = _run(sc, _general(sc), base_poses=PoseTable(poses))
    got, result = _run(sc, make_planner("ke-qp", sc), base_poses=PoseTable(poses))
    assert result.block_cycles == CYCLES
    assert all(np.array_equal(r.base_pose, poses[min(r.index, len(poses) - 1)]) for r in got)
    _assert_close(ref, got, TOL)


def test_a_function_pose_source_runs_cycle_by_cycle() -> None:
    sc = _drifting()
    drift = disturbance_for(sc, 0)
    _, result = _run(sc, make_planner("ke-qp", sc), base_poses=lambda _k, t: drift.pose(t))
    assert result.block_cycles == 0
    _, result = _run(sc, make_planner("ke-qp", sc), compiled_blocks=False)
    assert result.block_cycles == 0


def test_a_block_ended_early_goes_on_by_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """A cycle the compiled code does not finish ends its block (here every 37th cycle, as if it
    were not finished); `planner.step` does it, and the next block starts from its state and the
    planner's memory: the records are still the general path's."""
    real = closed_loop_block.ke_qp_block
    short: list[int] = []

    def ends_early(k0: int, todo: int, *args: Any) -> int:
        stop = 37 - k0 % 37
        done = int(real(k0, min(todo, stop), *args))
        if done == stop < todo:
            short.append(k0 + done)
        return done

    monkeypatch.setattr(closed_loop_block, "ke_qp_block", ends_early)
    sc = _drifting()
    ref, _ = _run(sc, _general(sc))
    got, result = _run(sc, make_planner("ke-qp", sc, accel_band="command"))
    ref_cmd, _ = _run(sc, _general(sc, accel_band="command"))
    assert short and all(k % 37 == 0 for k in short)
    assert result.block_cycles == CYCLES - len(short)
    _assert_close(ref_cmd, got, TOL)
    got, _ = _run(sc, make_planner("ke-qp", sc))
    _assert_close(ref, got, TOL)


def test_the_chains_mass_matrix_is_pinocchios() -> None:
    sc = load_scenario("bridge-i")
    planner = make_planner("ke-qp", sc)
    model = planner.model  # type: ignore[attr-defined]
    chain = model.serial_chain()
    bodies = chain_bodies(model.model)
    H = np.empty((model.n, model.n))
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rng.uniform(sc.limits.q_min, sc.limits.q_max)
        R, p = chain_frames(q, *chain.arrays[:5])
        mass_matrix_into(R, p, chain.parent, chain.axis, chain.prismatic, chain.support, *bodies, H)
        M = pin.crba(model.model, model.data, q)
        np.testing.assert_allclose(H, M, rtol=0, atol=1e-13 * np.abs(M).max())
        assert np.array_equal(H, H.T)


def test_compiled_path_and_drift_are_the_python_ones_bit_for_bit() -> None:
    sc = _drifting()
    path = sc.path
    tables = _path_tables(path)
    drift = disturbance_for(sc, 4)
    rows = _signal_rows((drift.along, drift.lateral, drift.heading))
    assert tables is not None and rows is not None
    x, v, pose = np.empty(3), np.empty(3), np.empty(7)
    for t in np.concatenate([np.linspace(-1.0, path.duration + 2.0, 3001), np.array([0.0])]):
        path_sample(float(t), *tables, x, v)
        ref_x, ref_v = path.sample(float(t))
        assert np.array_equal(x, ref_x) and np.array_equal(v, ref_v), t
        drift_pose(float(t), rows, pose)
        assert np.array_equal(pose, drift.pose(float(t))), t
