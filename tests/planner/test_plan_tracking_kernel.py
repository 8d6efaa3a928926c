"""ke-plan's compiled cycle arithmetic (planner/planners/plan_tracking_kernel.py) against the
numpy formulas it replaced, and the cycle layer's solver choice: the same QP whichever solver."""

from __future__ import annotations

import itertools
import sys

import numpy as np
import pytest

from planner.planners import plan_tracking_kernel as kernel
from planner.planners.base import CycleInput
from planner.planners.cycle_record import ListSink
from planner.planners.ke_plan import SELF_MOTION_INERTIA_MAX, self_motion_inertia
from planner.planners.registry import make_planner
from planner.robot.frames import IDENTITY_POSE
from planner.robot.platform_motion import pose_rate, predicted_pose
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario, builtin_scenario_text, parse_scenario


def _numpy_self_motion_inertia(M: np.ndarray, J: np.ndarray) -> np.ndarray:
    Minv = np.linalg.inv(M)
    JMi = J @ Minv
    P = Minv - JMi.T @ np.linalg.solve(JMi @ J.T, JMi)
    d = np.diag(P)
    with np.errstate(divide="ignore"):
        m = np.where(d > 1.0 / SELF_MOTION_INERTIA_MAX, 1.0 / np.maximum(d, 1e-300), np.inf)
    return np.minimum(m, SELF_MOTION_INERTIA_MAX)


def test_self_motion_inertia_equals_the_numpy_formula() -> None:
    rng = np.random.default_rng(11)
    for _ in range(20):
        A = rng.normal(size=(5, 5))
        M = A @ A.T + 0.01 * np.eye(5)
        J = rng.normal(size=(3, 5))
        np.testing.assert_allclose(self_motion_inertia(M, J), _numpy_self_motion_inertia(M, J))


def test_a_joint_the_task_pins_gets_the_cap() -> None:
    # joint 0 alone moves the first task coordinate: no self-motion can move it
    M = np.diag([2.0, 1.0, 1.0, 3.0, 0.5])
    J = np.array([[1.0, 0, 0, 0, 0], [0, 1.0, 1.0, 0, 0], [0, 0, 0, 1.0, 1.0]])
    m = self_motion_inertia(M, J)
    assert m[0] == SELF_MOTION_INERTIA_MAX
    np.testing.assert_allclose(m[1:], _numpy_self_motion_inertia(M, J)[1:])
    assert m[1] == pytest.approx(2.0)  # q̇₁ = 1 needs q̇₂ = −1: M₁₁ + M₂₂


def test_platform_motion_is_rate_plus_rotation_about_the_base() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        earlier = IDENTITY_POSE.copy()
        earlier[:3] = rng.normal(scale=0.2, size=3)
        rate = np.r_[rng.normal(scale=0.05, size=3), rng.normal(scale=0.02, size=3)]
        later = predicted_pose(earlier, rate, 0.02)
        x = rng.normal(size=3)
        measured = pose_rate(earlier, later, 0.02)
        expected = measured[:3] + np.cross(measured[3:], x - later[:3])
        got = kernel.platform_motion_at(earlier, later, 0.02, x)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)


def test_plan_sample_is_linear_velocity_and_its_integral() -> None:
    rng = np.random.default_rng(2)
    q0, v = rng.normal(size=5), rng.normal(size=(4, 5))
    h, t0 = 2.0, 1.0
    q = np.vstack([q0, *(q0 + np.cumsum(0.5 * h * (v[1:] + v[:-1]), axis=0))])
    for t in (0.0, 1.0, 1.5, 3.0, 4.2, 7.0, 9.0):
        vt, qt = kernel.plan_sample(q, v, t0, h, t)
        s = min(max((t - t0) / h, 0.0), 3.0)
        j = min(int(s), 2)
        tau = (s - j) * h
        a = (v[j + 1] - v[j]) / h
        np.testing.assert_allclose(vt, v[j] + a * tau, atol=1e-14)
        np.testing.assert_allclose(qt, q[j] + v[j] * tau + 0.5 * a * tau * tau, atol=1e-14)


def test_plan_deviation_is_the_largest_joint_offset_from_the_plan() -> None:
    """The re-planner's joint test (replan.Replanner._reason), compiled, against the Python
    `max` over the joints it replaced."""
    rng = np.random.default_rng(3)
    q_nodes, v_nodes = rng.normal(size=(4, 5)), rng.normal(size=(4, 5))
    for t in (0.0, 1.3, 2.0, 5.9, 8.0):
        q = rng.normal(size=5)
        _, q_plan = kernel.plan_sample(q_nodes, v_nodes, 1.0, 2.0, t)
        expected = max(abs(a - b) for a, b in zip(q.tolist(), q_plan.tolist(), strict=True))
        assert kernel.plan_deviation(q_nodes, v_nodes, 1.0, 2.0, t, q) == expected
    assert kernel.plan_deviation(q_nodes, v_nodes, 1.0, 2.0, 0.0, q_nodes[0].copy()) == 0.0


def _short_scenario() -> Scenario:
    """Bridge-I's first segment only (P1 → P2, 30 s), as tests/planner/test_ke_plan.py."""
    text = builtin_scenario_text("bridge-i")
    old_wp = "  [0.0, 1.5185, -2.043],\n  [0.0, 1.5185, -1.343],\n"
    text = text.replace(old_wp, "")
    return parse_scenario(text.replace("durations = [30.0, 60.0, 30.0]", "durations = [30.0]"))


def test_the_cycle_solver_is_a_setting_and_the_qp_does_not_depend_on_it() -> None:
    short = _short_scenario()
    runs = {}
    for name in ("daqp", "alm"):
        planner = make_planner("ke-plan", short, cycle_solver=name)
        assert planner.solver_name == name  # type: ignore[attr-defined]
        assert planner.settings()["cycle_solver"] == name
        sink = ListSink()
        simulate(short, planner, sink, cycles=500)
        runs[name] = sink.records
    assert make_planner("ke-plan", short).solver_name == "daqp"  # type: ignore[attr-defined]
    for a, b in zip(runs["daqp"], runs["alm"], strict=True):
        # the same QP (bounds, rows, cost) solved by two solvers: the same command
        np.testing.assert_allclose(a.lower, b.lower, atol=1e-7)
        np.testing.assert_allclose(a.upper, b.upper, atol=1e-7)
        np.testing.assert_allclose(a.dq_cmd, b.dq_cmd, atol=1e-7)
        assert a.status == b.status == "ok"
    err = [np.linalg.norm(y.x - x.x_ref) for x, y in itertools.pairwise(runs["daqp"])]
    assert max(err) < 1e-3


def test_a_thread_worker_sets_the_switch_interval_and_close_restores_it() -> None:
    short = _short_scenario()
    before = sys.getswitchinterval()
    planner = make_planner("ke-plan", short, replan="thread", replan_period_s=0.0)
    pose = IDENTITY_POSE.copy()
    pose[1] = 0.03  # away from the plan's pose: the first cycle asks the worker for a plan
    x_ref, xdot_ref = short.path.sample(short.dt)
    planner.step(CycleInput(0.0, 0, short.q0, np.zeros(5), x_ref, xdot_ref, pose))
    interval = planner.source.config.thread_switch_interval_s  # type: ignore[attr-defined]
    assert sys.getswitchinterval() == pytest.approx(min(before, interval))
    planner.close()  # type: ignore[attr-defined]
    assert sys.getswitchinterval() == before
