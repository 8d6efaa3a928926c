"""A full P1→P4 run of the paper's planner on Bridge-I, checked from the
simulated states (not from the planner's own claims)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.registry import make_planner
from planner.sim.simulator import simulate
from planner.world.scenario import load_scenario


@pytest.fixture(scope="module")
def bridge_i_run() -> tuple[list[CycleRecord], object]:
    sc = load_scenario("bridge-i")
    sink = ListSink()
    simulate(sc, make_planner("ke-alm", sc), sink)
    return sink.records, sc


def test_every_command_within_its_bounds(bridge_i_run: tuple[list[CycleRecord], object]) -> None:
    records, _ = bridge_i_run
    cmd = np.array([r.dq_cmd for r in records])
    lo = np.array([r.lower for r in records])
    hi = np.array([r.upper for r in records])
    assert np.all(np.isfinite(cmd))
    assert np.max(lo - cmd) <= 1e-9 and np.max(cmd - hi) <= 1e-9


def test_joints_stay_within_position_velocity_acceleration_limits(
    bridge_i_run: tuple[list[CycleRecord], object],
) -> None:
    records, sc = bridge_i_run
    lim = sc.limits  # type: ignore[attr-defined]
    q = np.array([r.q for r in records])
    dq = np.array([r.dq for r in records])
    ddq = np.diff(dq, axis=0) / sc.dt  # type: ignore[attr-defined]
    assert np.all(q >= lim.q_min - 1e-9) and np.all(q <= lim.q_max + 1e-9)
    assert np.all(np.abs(dq) <= lim.dq_max * (1 + 1e-9))
    ratio = np.abs(ddq) / lim.ddq_max
    assert ratio.max() <= 1.0 + 1e-6, f"worst |q̈|/q̈_max = {ratio.max():.4f}"


def test_tracking_error_is_small_until_safety_takes_over(
    bridge_i_run: tuple[list[CycleRecord], object],
) -> None:
    records, _ = bridge_i_run
    # record k holds x(t_k) and the target x_ref(t_{k+1}): compare x(t_k) with the previous target
    err = np.array([np.linalg.norm(b.x - a.x_ref) for a, b in itertools.pairwise(records)])
    status = np.array([r.status for r in records[1:]])
    rms, worst = float(np.sqrt(np.mean(err**2))), float(err.max())
    counts = {s: int((status == s).sum()) for s in ("ok", "relaxed", "infeasible", "error")}
    print(f"tracking error RMS {rms:.3e} m, max {worst:.3e} m; cycles {counts}")
    first_relaxed = int(np.flatnonzero(status != "ok")[0]) if counts["ok"] < len(status) else None
    tracked = err if first_relaxed is None else err[:first_relaxed]
    assert tracked.max() < 1e-3  # while the QP (21) is feasible the arm follows the path
    # Measured: on Bridge-I the edge beam and joint 5's limit make (21) infeasible for the last
    # ~20 s (P3→P4); the planner keeps the damper rows and the limits and gives up up to ~9 cm
    # of tracking, flagging every such cycle `relaxed`.
    assert counts["infeasible"] == 0 and counts["error"] == 0
    assert worst < 0.15


def test_low_inertia_joint_five_moves_most(bridge_i_run: tuple[list[CycleRecord], object]) -> None:
    records, _ = bridge_i_run
    q = np.array([r.q for r in records])
    travel = np.abs(np.diff(q, axis=0)).sum(axis=0)
    assert travel[4] == travel[[0, 1, 3, 4]].max()  # revolute joints: the lightest moves most
