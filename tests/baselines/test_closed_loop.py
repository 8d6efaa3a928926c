"""The baselines in the closed-loop simulator beside the paper's planner (shortened runs)."""

from __future__ import annotations

import numpy as np
import pytest

import planner.planners.builtin as builtin
from planner.planners.cycle_record import ListSink
from planner.planners.registry import make_planner
from planner.sim import metrics
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario

PLANNERS = ("ke-alm", "ke-qp", "wpinv", "pnn")


def test_same_record_from_all_four_planners_with_real_collision_measurement(
    scenario: Scenario,
) -> None:
    out = {}
    for name in PLANNERS:
        sink = ListSink()
        simulate(scenario, make_planner(name, scenario), sink, cycles=60, seed=3)
        out[name] = sink.records
    for name, recs in out.items():
        assert len(recs) == 60
        assert all(np.isfinite(r.min_clearance) and r.distances.size > 0 for r in recs), name
        assert all(r.solve_time > 0 for r in recs)
        rows = {r.a_rows.shape[0] for r in recs}
        if name in ("wpinv", "pnn"):
            assert rows == {0}  # distances measured, no rows given to the solver
        else:
            assert rows != {0}
    assert {r.iterations for r in out["pnn"]} == {100}
    assert {r.iterations for r in out["wpinv"]} == {1}
    # the same seed and path: every planner starts from the same measured state
    for name in PLANNERS:
        np.testing.assert_array_equal(out[name][0].q, out["ke-alm"][0].q)


@pytest.fixture(scope="module")
def no_collision_runs(scenario: Scenario) -> dict[str, list]:
    """Bridge-I's first 1800 cycles (36 s: the first segment and the start of the second)
    without computing distances (collision is irrelevant to the acceleration claim on the
    nominal run: nothing comes within the damper's influence distance there)."""
    saved = builtin.scenario_constraints
    builtin.scenario_constraints = lambda s, m: []
    try:
        runs = {}
        for label, name, kw in (
            ("ke-qp", "ke-qp", {}),
            ("wpinv", "wpinv", {}),
            ("pnn", "pnn", {}),
            ("wpinv-plain", "wpinv", {"joint_limit_weighting": False}),
        ):
            sink = ListSink()
            simulate(scenario, make_planner(name, scenario, **kw), sink, cycles=1800)
            runs[label] = sink.records
    finally:
        builtin.scenario_constraints = saved
    return runs


def test_wpinv_exceeds_the_acceleration_limit_and_the_qp_planners_do_not(
    scenario: Scenario, no_collision_runs: dict[str, list]
) -> None:
    viol = {}
    for name, recs in no_collision_runs.items():
        if name not in ("ke-qp", "wpinv", "pnn"):
            continue
        q = np.array([r.q for r in recs])
        dq = np.array([r.dq for r in recs])
        viol[name] = metrics.limit_violations(q, dq, scenario.limits, scenario.dt)
    assert viol["wpinv"].acceleration_cycles > 0
    assert viol["wpinv"].max_acceleration_ratio[4] > 1.0  # the light joint 5
    for name in ("ke-qp", "pnn"):
        assert viol[name].acceleration_cycles == 0, name
        assert viol[name].position_cycles == viol[name].velocity_cycles == 0


def test_pnn_commands_stay_inside_the_bounds_and_track_like_the_qp(
    no_collision_runs: dict[str, list],
) -> None:
    for r in no_collision_runs["pnn"]:
        assert np.all(r.dq_cmd >= r.lower) and np.all(r.dq_cmd <= r.upper)
    err = {
        n: metrics.tracking_error(
            np.array([r.x_ref for r in recs]), np.array([r.x for r in recs])
        ).max
        for n, recs in no_collision_runs.items()
        if n in ("ke-qp", "pnn")
    }
    assert err["pnn"] < 2.0 * err["ke-qp"] + 1e-5


def test_wpinv_equals_the_min_ke_solution_while_no_limit_binds(
    no_collision_runs: dict[str, list],
) -> None:
    """Until a bound of Ω± first binds for the QP, the KE-optimal QP and the M-weighted
    pseudoinverse (WLN off) are the same planner, cycle by cycle."""
    qp, wp = no_collision_runs["ke-qp"], no_collision_runs["wpinv-plain"]
    k = next(i for i, r in enumerate(qp) if r.active)
    assert k > 50
    for a, b in zip(qp[:k], wp[:k], strict=True):
        np.testing.assert_allclose(b.dq_cmd, a.dq_cmd, rtol=1e-6, atol=1e-12)
