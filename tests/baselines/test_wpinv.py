"""Method (1) `wpinv`: M × WLN weighted pseudoinverse with velocity scaling."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.planners.base import CycleInput
from planner.planners.registry import make_planner, planner_names
from planner.planners.wpinv import (
    WeightedPinvPlanner,
    velocity_scale,
    weighted_pinv_velocity,
    wln_gradient,
    wln_weights,
)
from planner.qp.problem import VelocityQP
from planner.qp.solvers.registry import make_solver
from planner.robot.model import RobotModel
from planner.world.scenario import Scenario


def _step(planner: WeightedPinvPlanner, model: RobotModel, q: np.ndarray, xdot: np.ndarray):
    """One cycle at rest with the reference at the arm, so the task is J q̇ ≈ xdot (the
    record's `xdot_task` is the exact right-hand side that was solved)."""
    x_ref = model.fk(q) + xdot * planner.dt  # x_ref(t_{k+1}) one cycle ahead of x_k
    return planner.step(CycleInput(0.0, 0, q, np.zeros(model.n), x_ref, xdot))


def test_registered_beside_the_paper_planner() -> None:
    names = planner_names()
    assert {"ke-alm", "ke-qp", "wpinv", "pnn"} <= set(names)


def test_equals_m_weighted_pseudoinverse_at_mid_range(
    scenario: Scenario, model: RobotModel, q_mid: np.ndarray
) -> None:
    planner = make_planner("wpinv", scenario, model=model)
    xdot = np.array([0.0, 0.004, -0.003])
    rec = _step(planner, model, q_mid, xdot)
    xdot = rec.xdot_task
    kin = model.kinematics(q_mid)
    Minv = np.linalg.inv(kin.M)
    expected = Minv @ kin.J.T @ np.linalg.solve(kin.J @ Minv @ kin.J.T, xdot)
    assert np.allclose(planner.last_weights, 1.0)
    np.testing.assert_allclose(rec.dq_cmd, expected, rtol=1e-10, atol=1e-14)
    # ... which is the minimum-kinetic-energy solution of J q̇ = ẋ (the QP without bounds)
    qp = VelocityQP(kin.M, kin.J, xdot, np.full(5, -10.0), np.full(5, 10.0))
    ref = make_solver("daqp").solve(qp)
    np.testing.assert_allclose(rec.dq_cmd, ref.dq, rtol=1e-6, atol=1e-10)
    assert rec.status == "ok" and rec.iterations == 1 and rec.residual < 1e-12


def test_close_to_m_weighted_pseudoinverse_when_no_limit_is_near(
    scenario: Scenario, model: RobotModel, q_mid: np.ndarray
) -> None:
    planner = make_planner("wpinv", scenario, model=model)
    lim = scenario.limits
    q = q_mid + 0.002 * (lim.q_max - lim.q_min) * np.array([1, -1, 1, 1, -1])
    xdot = np.array([0.001, 0.004, -0.003])
    rec = _step(planner, model, q, xdot)
    kin = model.kinematics(q)
    plain = weighted_pinv_velocity(kin.M, kin.J, rec.xdot_task)
    assert np.max(planner.last_weights) < 1.01
    np.testing.assert_allclose(rec.dq_cmd, plain, rtol=0.03, atol=1e-6)
    unweighted = make_planner("wpinv", scenario, model=model, joint_limit_weighting=False)
    np.testing.assert_allclose(_step(unweighted, model, q, xdot).dq_cmd, plain, rtol=1e-12)


def test_wln_weight_grows_toward_a_position_limit(scenario: Scenario) -> None:
    lim = scenario.limits
    i = 4
    span = lim.q_max[i] - lim.q_min[i]
    weights = []
    for frac in (0.5, 0.7, 0.9, 0.99, 0.999):
        q = 0.5 * (lim.q_min + lim.q_max)
        q[i] = lim.q_min[i] + frac * span
        w, _ = wln_weights(q, lim.q_min, lim.q_max)
        weights.append(w[i])
    assert weights[0] == pytest.approx(1.0)
    assert all(b > a for a, b in itertools.pairwise(weights))
    assert weights[-1] > 1e4
    # symmetric criterion: the same growth toward the lower limit
    q = 0.5 * (lim.q_min + lim.q_max)
    q[i] = lim.q_min[i] + 0.01 * span
    assert wln_weights(q, lim.q_min, lim.q_max)[0][i] == pytest.approx(weights[3], rel=1e-9)


def test_wln_gradient_matches_finite_difference_of_criterion(scenario: Scenario) -> None:
    lim = scenario.limits

    def H(q: np.ndarray) -> float:
        span = lim.q_max - lim.q_min
        return float(np.sum(span**2 / (4.0 * (lim.q_max - q) * (q - lim.q_min))))

    q = lim.q_min + np.array([0.2, 0.6, 0.85, 0.1, 0.95]) * (lim.q_max - lim.q_min)
    g = wln_gradient(q, lim.q_min, lim.q_max)
    h = 1e-6
    fd = np.array([(H(q + h * e) - H(q - h * e)) / (2 * h) for e in np.eye(5)])
    np.testing.assert_allclose(g, fd, rtol=1e-6)


def test_wln_weight_is_one_when_moving_away_from_the_limit(scenario: Scenario) -> None:
    lim = scenario.limits
    q_near = 0.5 * (lim.q_min + lim.q_max)
    q_near[4] = lim.q_max[4] - 0.1
    _, g_near = wln_weights(q_near, lim.q_min, lim.q_max)
    q_back = q_near.copy()
    q_back[4] -= 0.01  # moved back toward mid-range: |∂H/∂q| decreased
    w, _ = wln_weights(q_back, lim.q_min, lim.q_max, previous_gradient=g_near)
    assert w[4] == 1.0
    q_fwd = q_near.copy()
    q_fwd[4] += 0.01
    w, g = wln_weights(q_fwd, lim.q_min, lim.q_max, previous_gradient=g_near)
    assert w[4] == pytest.approx(1.0 + abs(g[4])) and w[4] > 10.0


def test_wln_weight_finite_at_and_past_a_limit(scenario: Scenario) -> None:
    lim = scenario.limits
    for q in (lim.q_max.copy(), lim.q_min - 0.1):
        w, _ = wln_weights(q, lim.q_min, lim.q_max)
        assert np.all(np.isfinite(w)) and np.all(w > 1e6)


def test_weight_slows_the_joint_near_its_limit(
    scenario: Scenario, model: RobotModel, q_mid: np.ndarray
) -> None:
    """The light joint 5's share of the motion falls toward 0 as it nears its limit; with
    W = D M D its penalty w·M_55 must first outgrow the heavy joints' inertia (M_55 is
    ~10⁻³ kg·m²), so the slow-down starts only a few hundredths of a radian away."""
    xdot = np.array([0.0, 0.01, 0.0])
    free = make_planner("wpinv", scenario, model=model, joint_limit_weighting=False)
    shares = []
    for gap in (0.1, 0.02, 0.005, 1e-3, 1e-4):
        q = q_mid.copy()
        q[4] = scenario.limits.q_max[4] - gap
        wln = make_planner("wpinv", scenario, model=model)
        rec = _step(wln, model, q, xdot)
        shares.append(abs(rec.dq_cmd[4]) / abs(_step(free, model, q, xdot).dq_cmd[4]))
        assert rec.residual < 1e-12  # the other joints take the task over
    assert all(b < a for a, b in itertools.pairwise(shares))
    assert shares[0] > 0.9 and shares[-1] < 0.01


def test_joint_never_crosses_its_limit_in_discrete_time(
    scenario: Scenario, model: RobotModel, q_mid: np.ndarray
) -> None:
    """Ideal servo (q += q̇ Δt), a task that drags joint 5 toward its upper limit."""
    planner = make_planner("wpinv", scenario, model=model, kp=0.0)
    q = q_mid.copy()
    q[4] = scenario.limits.q_max[4] - 0.05
    kin = model.kinematics(q)
    xdot = kin.J[:, 4] * 0.5  # the direction joint 5 moves the end effector
    gaps = []
    for k in range(400):
        rec = planner.step(CycleInput(k * scenario.dt, k, q, np.zeros(5), model.fk(q), xdot))
        q = q + rec.dq_cmd * scenario.dt
        gaps.append(scenario.limits.q_max[4] - q[4])
    assert min(gaps) > 0.0
    assert gaps[-1] < 0.01  # it did approach


def test_velocity_scaling_keeps_every_joint_within_its_limit(
    scenario: Scenario, model: RobotModel, q_mid: np.ndarray
) -> None:
    planner = make_planner("wpinv", scenario, model=model)
    xdot = np.array([0.3, 1.5, -2.0])  # far faster than the joints allow
    rec = _step(planner, model, q_mid, xdot)
    xdot = rec.xdot_task
    dq_max = scenario.limits.dq_max
    assert np.all(np.abs(rec.dq_cmd) <= dq_max * (1 + 1e-12))
    assert np.max(np.abs(rec.dq_cmd) / dq_max) == pytest.approx(1.0)  # as fast as allowed
    kin = model.kinematics(q_mid)
    unscaled = weighted_pinv_velocity(kin.M, kin.J, xdot)
    s = planner.last_scale
    assert 0 < s < 1
    np.testing.assert_allclose(rec.dq_cmd, s * unscaled, rtol=1e-10)  # direction kept
    v = kin.J @ rec.dq_cmd
    np.testing.assert_allclose(v / np.linalg.norm(v), xdot / np.linalg.norm(xdot), atol=1e-9)
    assert rec.status == "relaxed"


def test_velocity_scale_function() -> None:
    dq_max = np.array([1.0, 2.0])
    assert velocity_scale(np.zeros(2), dq_max) == 1.0
    assert velocity_scale(np.array([0.5, 1.0]), dq_max) == 1.0
    assert velocity_scale(np.array([4.0, -1.0]), dq_max) == pytest.approx(0.25)
    assert velocity_scale(np.array([1.0, -8.0]), dq_max) == pytest.approx(0.25)


def test_ignores_the_acceleration_limit(
    scenario: Scenario, model: RobotModel, q_mid: np.ndarray
) -> None:
    """From rest, a task velocity the acceleration band cannot deliver in one cycle is
    commanded anyway (Method 1 has no acceleration limit)."""
    planner = make_planner("wpinv", scenario, model=model)
    rec = _step(planner, model, q_mid, np.array([0.0, 0.01, -0.01]))
    assert np.any(rec.dq_cmd > rec.upper + 1e-9) or np.any(rec.dq_cmd < rec.lower - 1e-9)
    assert rec.active  # the crossed Ω± bounds are reported


def test_measures_distances_but_adds_no_rows(scenario: Scenario, model: RobotModel) -> None:
    planner = make_planner("wpinv", scenario, model=model)
    q = np.asarray(scenario.q0, dtype=float)
    rec = _step(planner, model, q, np.zeros(3))
    assert rec.a_rows.shape == (0, 5) and rec.b.shape == (0,)
    assert rec.distances.size > 0 and np.isfinite(rec.min_clearance)
    assert planner.settings()["collision_rows"] is False


def test_reset_forgets_the_previous_gradient(
    scenario: Scenario, model: RobotModel, q_mid: np.ndarray
) -> None:
    planner = make_planner("wpinv", scenario, model=model)
    q = q_mid.copy()
    q[4] = scenario.limits.q_max[4] - 0.1
    _step(planner, model, q, np.zeros(3))
    q_back = q.copy()
    q_back[4] -= 0.01
    _step(planner, model, q_back, np.zeros(3))
    assert planner.last_weights[4] == 1.0  # moving away
    planner.reset()
    _step(planner, model, q_back, np.zeros(3))
    assert planner.last_weights[4] > 1.0  # first cycle: weight applied
