"""`ke-plan`: the path layer's plan meets its constraints, the self-motion inertia is what it
claims, and the closed loop on a short path realises the plan (checked from the simulated
states, not the planner's claims)."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from planner.planners.base import CycleInput
from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.ke_plan import self_motion_inertia
from planner.planners.path_plan import PathPlan, PathPlanner, PathPlanSettings
from planner.planners.registry import make_planner, planner_names
from planner.robot.frames import IDENTITY_POSE
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario, builtin_scenario_text, load_scenario, parse_scenario

SETTINGS = PathPlanSettings()


def _short_scenario() -> Scenario:
    """Bridge-I's first segment only (P1 → P2, 30 s), 17 plan nodes instead of 63."""
    text = builtin_scenario_text("bridge-i")
    old_wp = "  [0.0, 1.5185, -2.043],\n  [0.0, 1.5185, -1.343],\n"
    assert old_wp in text
    text = text.replace(old_wp, "")
    text = text.replace("durations = [30.0, 60.0, 30.0]", "durations = [30.0]")
    return parse_scenario(text)


@pytest.fixture(scope="module")
def short() -> Scenario:
    return _short_scenario()


@pytest.fixture(scope="module")
def plan(short: Scenario) -> PathPlan:
    return PathPlanner.from_scenario(short, SETTINGS).plan(
        0.0, short.q0, np.zeros(5), IDENTITY_POSE
    )


def test_ke_plan_is_registered() -> None:
    assert "ke-plan" in planner_names()


def test_self_motion_inertia_is_the_constrained_minimum() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        A = rng.normal(size=(5, 5))
        M = A @ A.T + 0.1 * np.eye(5)
        J = rng.normal(size=(3, 5))
        m = self_motion_inertia(M, J)
        for i in range(5):
            # KKT of min q̇ᵀMq̇ s.t. [J; e_i] q̇ = [0; 1]
            E = np.vstack([J, np.eye(5)[i]])
            K = np.block([[2 * M, E.T], [E, np.zeros((4, 4))]])
            sol = np.linalg.solve(K, np.r_[np.zeros(5), np.zeros(3), 1.0])
            v = sol[:5]
            assert m[i] == pytest.approx(float(v @ M @ v), rel=1e-8)


def test_plan_meets_its_hard_constraints(short: Scenario, plan: PathPlan) -> None:
    lim, s = short.limits, SETTINGS
    assert plan.q.shape == plan.v.shape == (18, 5)
    assert np.all(np.abs(plan.v) <= s.velocity_share * lim.dq_max + 1e-9)
    dv = np.abs(np.diff(plan.v, axis=0))
    assert np.all(dv <= s.accel_share * lim.ddq_max * plan.h * (1 + 1e-6))
    assert np.all(plan.q >= lim.q_min + s.position_margin - 1e-9)
    assert np.all(plan.q <= lim.q_max - s.position_margin + 1e-9)
    # positions are the exact integral of the piecewise-linear velocity
    np.testing.assert_allclose(
        plan.q[1:], plan.q[:-1] + 0.5 * plan.h * (plan.v[1:] + plan.v[:-1]), atol=1e-12
    )


def test_plan_follows_the_path_and_keeps_its_margin(short: Scenario, plan: PathPlan) -> None:
    assert plan.converged
    assert plan.task_error_max_m < 1e-4
    assert plan.clearance_min_m >= SETTINGS.collision_margin_m - 1e-3
    model = short.model()
    for j in range(1, plan.q.shape[0]):
        x_ref, _ = short.path.sample(j * plan.h)
        assert np.linalg.norm(model.fk(plan.q[j]) - x_ref) < 1e-4


def test_plan_samples_are_continuous_between_nodes(plan: PathPlan) -> None:
    ts = np.linspace(0.0, plan.t_end, 997)
    qs = np.array([plan.sample(float(t))[1] for t in ts])
    vs = np.array([plan.sample(float(t))[0] for t in ts])
    # q(t) integrates v(t): the chord equals the mean of the end velocities inside an interval,
    # and differs by at most |Δq̈|·δt/8 across a node (the acceleration jumps there)
    step = float(ts[1] - ts[0])
    dq_fd = np.diff(qs, axis=0) / step
    atol = 2.0 * SETTINGS.accel_share * 0.0043633231 * step / 8.0
    np.testing.assert_allclose(dq_fd, 0.5 * (vs[1:] + vs[:-1]), rtol=0, atol=atol * 1.01)


@pytest.fixture(scope="module")
def bridge_i() -> tuple[Scenario, list[CycleRecord], PathPlan]:
    sc = load_scenario("bridge-i")
    planner = make_planner("ke-plan", sc)
    sink = ListSink()
    simulate(sc, planner, sink)
    return sc, sink.records, planner.source.plan  # type: ignore[attr-defined]


def test_bridge_i_tracks_the_whole_path_within_every_limit(
    bridge_i: tuple[Scenario, list[CycleRecord], PathPlan],
) -> None:
    sc, records, _ = bridge_i
    lim = sc.limits
    assert {r.status for r in records} == {"ok"}
    assert {r.plan_status for r in records} == {"ok"}
    q = np.array([r.q for r in records])
    dq = np.array([r.dq for r in records])
    ddq = np.diff(dq, axis=0) / sc.dt
    assert np.all(q >= lim.q_min) and np.all(q <= lim.q_max)
    assert np.all(np.abs(dq) <= lim.dq_max)
    assert np.max(np.abs(ddq) / lim.ddq_max) <= 1.0 + 1e-6
    err = [np.linalg.norm(b.x - a.x_ref) for a, b in itertools.pairwise(records)]
    assert max(err) < 1e-3
    assert min(r.min_clearance for r in records) > sc.safety.d_s


def test_bridge_i_spends_less_kinetic_energy_than_both_baselines(
    bridge_i: tuple[Scenario, list[CycleRecord], PathPlan],
) -> None:
    sc, records, plan = bridge_i
    model = sc.model()
    realised = sc.dt * sum(model.kinetic_energy(r.q, r.dq) for r in records)
    for baseline in ("wpinv", "pnn"):  # the same whole path, run here (sample logs are cut)
        sink = ListSink()
        simulate(sc, make_planner(baseline, sc), sink)
        spent = sc.dt * sum(model.kinetic_energy(r.q, r.dq) for r in sink.records)
        assert realised < spent, baseline
    # the plan is what the arm does: its ∫K is realised, and so is its joint motion
    assert realised == pytest.approx(plan.kinetic_energy_integral, rel=0.05)
    q_plan = np.array([plan.sample(r.t)[1] for r in records])
    assert np.max(np.abs(np.array([r.q for r in records]) - q_plan)) < 0.02


def test_the_cycle_cost_pulls_toward_the_plan_in_the_self_motion(short: Scenario) -> None:
    """The cycle QP's cost is ½q̇ᵀMq̇ + ½φ(q̇ − u)ᵀW(q̇ − u); its minimiser on J q̇ = ẋ moves
    toward a plan velocity that is a pure self-motion, and with φ = 0 it is the paper's."""
    model = short.model()
    q = short.q0 + np.array([0.0, 0.05, 0.01, -0.05, 0.3])
    kin = model.kinematics(q)
    null = np.linalg.svd(kin.J)[2][-1]  # J null = 0
    u = 0.003 * null / np.abs(null).max()
    h = 2.0
    fake = PathPlan(
        0.0,
        h,
        np.vstack([q, q + h * u]),
        np.vstack([u, u]),
        IDENTITY_POSE,
        0.0,
        0.0,
        np.zeros(2),
        1.0,
        1,
        0.0,
        True,
        1,
    )
    _, xdot_ref = short.path.sample(short.dt)
    inp = CycleInput(0.0, 0, q, u.copy(), kin.x + xdot_ref * short.dt, xdot_ref)
    minimiser = {}
    for phi in (0.0, 10.0):
        planner = make_planner("ke-plan", short, plan_weight=phi, plan_position_gain=0.0)
        planner.source.plan = fake  # type: ignore[attr-defined]
        planner._view = planner.source.view(inp)  # type: ignore[attr-defined]
        qp = planner.build_qp(planner.prepare(inp))  # type: ignore[attr-defined]
        W = phi * np.maximum(self_motion_inertia(kin.M, kin.J), planner.tracking.plan_inertia_floor)
        np.testing.assert_allclose(qp.H, kin.M + np.diag(W))
        np.testing.assert_allclose(qp.linear, -W * u)
        K = np.block([[qp.H, qp.J.T], [qp.J, np.zeros((3, 3))]])
        minimiser[phi] = np.linalg.solve(K, np.r_[-qp.linear, qp.xdot])[:5]
    off_plan = {phi: abs(float(null @ (dq - u))) for phi, dq in minimiser.items()}
    assert off_plan[10.0] < 0.2 * off_plan[0.0]


def test_a_plan_with_a_different_setting_differs(short: Scenario, plan: PathPlan) -> None:
    slow = PathPlanner.from_scenario(short, replace(SETTINGS, accel_share=0.3)).plan(
        0.0, short.q0, np.zeros(5), IDENTITY_POSE
    )
    dv = np.abs(np.diff(slow.v, axis=0))
    assert np.all(dv <= 0.3 * short.limits.ddq_max * slow.h * (1 + 1e-6))
    assert not np.allclose(slow.v, plan.v)


def _offset_run(
    short: Scenario, keep_open: bool = False, **settings: object
) -> tuple[list[CycleRecord], object]:
    """The short path with the platform 3 cm off its nominal pose from the start."""
    pose = IDENTITY_POSE.copy()
    pose[1] = 0.03
    planner = make_planner("ke-plan", short, **settings)
    sink = ListSink()
    simulate(short, planner, sink, base_poses=lambda _k, _t: pose)
    if not keep_open:
        planner.close()  # type: ignore[attr-defined]
    return sink.records, planner


def test_replan_from_the_measured_pose_is_synchronous_and_reproducible(short: Scenario) -> None:
    a, planner = _offset_run(short, replan="sync")
    b, _ = _offset_run(short, replan="sync")
    events = planner.source.events  # type: ignore[attr-defined]
    assert events and events[0].accepted and events[0].reason == "pose"
    assert events[0].t_request == events[0].t_done == 0.0
    assert max(r.plan_version for r in a) >= 2
    assert [r.dq_cmd.tolist() for r in a] == [r.dq_cmd.tolist() for r in b]
    # the arm starts 3 cm off the path and takes it up within its acceleration limit
    settled = [(x, y) for x, y in itertools.pairwise(a) if x.t > 10.0]
    assert {y.status for _, y in settled} == {"ok"}
    assert max(np.linalg.norm(y.x - x.x_ref) for x, y in settled) < 1e-3


def test_a_plan_that_keeps_failing_degrades_to_the_cycle_layer_flagged(short: Scenario) -> None:
    records, planner = _offset_run(
        short, replan="sync", replan_accept_clearance_m=10.0, replan_max_age_s=4.0
    )
    events = planner.source.events  # type: ignore[attr-defined]
    assert events and not any(e.accepted for e in events)
    late = [r for r in records if r.t > 4.0 + short.dt]
    assert late and {r.plan_status for r in late} == {"failed"}
    assert all(np.all(np.isnan(r.plan_velocity)) for r in late)
    assert {r.plan_version for r in late} == {0}
    # the paper's QP alone: every bound still holds, and the path once the offset is taken up
    assert {r.status for r in late if r.t > 10.0} == {"ok"}
    assert all(
        np.all(r.dq_cmd >= r.lower - 1e-9) and np.all(r.dq_cmd <= r.upper + 1e-9) for r in records
    )


def test_a_background_thread_replans_without_being_waited_for(short: Scenario) -> None:
    records, planner = _offset_run(short, replan="thread", keep_open=True)
    assert planner.source.wait_for_pending(60.0)  # type: ignore[attr-defined]
    planner.close()  # type: ignore[attr-defined]
    events = planner.source.events  # type: ignore[attr-defined]
    # the cycle that asked did not wait: the plan arrived in a later cycle
    assert events and events[0].t_done > events[0].t_request
    assert {r.status for r in records if r.t > 10.0} == {"ok"}
    assert events[0].accepted


def test_the_path_layer_plans_a_path_nobody_tuned_it_on() -> None:
    root = Path(__file__).resolve().parents[1] / "scenarios"
    sc = load_scenario(root / "soffit_sweep_slow.toml")
    coarse = replace(SETTINGS, node_spacing_s=4.0)  # 34 nodes: a quarter of the QP's cost
    plan = PathPlanner.from_scenario(sc, coarse).plan(0.0, sc.q0, np.zeros(5), IDENTITY_POSE)
    assert plan.converged
    assert plan.task_error_max_m < 1e-4
    assert plan.clearance_min_m >= SETTINGS.collision_margin_m - 1e-3
    assert np.all(
        np.abs(np.diff(plan.v, axis=0))
        <= SETTINGS.accel_share * sc.limits.ddq_max * plan.h * (1 + 1e-6)
    )
