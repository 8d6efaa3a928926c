"""planner/sim/metrics.py: the run metrics the comparison uses, on cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from planner.robot.model import JointLimits, RobotModel
from planner.sim import metrics
from planner.world.scenario import Scenario


def test_kinetic_energy_series_matches_the_model(model: RobotModel, scenario: Scenario) -> None:
    rng = np.random.default_rng(1)
    q = np.asarray(scenario.q0) + rng.normal(0, 0.1, (6, 5))
    dq = rng.normal(0, 0.05, (6, 5))
    K = metrics.kinetic_energy_series(metrics.mass_matrices(model, q), dq)
    expected = [model.kinetic_energy(a, b) for a, b in zip(q, dq, strict=True)]
    np.testing.assert_allclose(K, expected, rtol=1e-12)


def test_energy_stats_rectangle_rule() -> None:
    s = metrics.energy_stats(np.array([1.0, 3.0, 2.0]), dt=0.5)
    assert (s.mean, s.max, s.integral) == (2.0, 3.0, 3.0)
    assert metrics.energy_stats(np.zeros(0), 0.1).integral == 0.0


def test_mechanical_energy_of_a_joint_lifted_at_constant_speed(model: RobotModel) -> None:
    """Constant q̇ (q̈ = 0): ∫|τ q̇| dt equals the absolute work of τ from RNEA along the path,
    and is 0 at rest (holding against gravity does no mechanical work)."""
    dt, N = 0.01, 50
    v = np.array([0.0, 0.1, 0.0, 0.0, 0.0])
    q = np.array([0.0, 0.3, 0.0, -0.3, 0.0]) + np.outer(np.arange(N) * dt, v)
    dq = np.tile(v, (N, 1))
    energy = metrics.mechanical_energy_of_run(model, q, dq, dt)
    tau = np.array([model.inverse_dynamics(a, b, np.zeros(5)) for a, b in zip(q, dq, strict=True)])
    expected = float(np.sum(np.abs(tau[:-1, 1] * 0.1)) * dt)
    assert energy == pytest.approx(expected, rel=1e-9)
    assert energy > 0
    rest = np.tile(q[0], (N, 1))
    assert metrics.mechanical_energy_of_run(model, rest, np.zeros((N, 5)), dt) == 0.0


def test_tracking_error() -> None:
    x = np.zeros((4, 3))
    x_ref = np.array([[3.0, 4.0, 0.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    s = metrics.tracking_error(x_ref, x)
    assert s.max == 5.0 and s.rms == pytest.approx(2.5)


def test_limit_violations_per_joint() -> None:
    lim = JointLimits(
        np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([0.5, 0.5]), np.array([1.0, 1.0])
    )
    dt = 0.1
    q = np.array([[0.0, 0.0], [1.2, 0.0], [1.0, 0.0], [0.0, -1.5]])
    dq = np.array([[0.0, 0.0], [0.05, 0.0], [0.6, 0.0], [0.6, 0.0]])  # Δq̇ 0.55 → q̈ 5.5
    v = metrics.limit_violations(q, dq, lim, dt)
    assert v.position.tolist() == [1, 1] and v.position_cycles == 2
    assert v.velocity.tolist() == [2, 0] and v.velocity_cycles == 2
    assert v.acceleration.tolist() == [1, 0] and v.acceleration_cycles == 1
    np.testing.assert_allclose(v.max_acceleration_ratio, [5.5, 0.0])
    # exactly at a limit is not a violation (relative tolerance)
    at = metrics.limit_violations(np.array([[1.0, -1.0]]), np.array([[0.5, -0.5]]), lim, dt)
    assert at.position_cycles == at.velocity_cycles == 0


def test_clearance_and_percentiles() -> None:
    c = metrics.clearance_stats(np.array([0.3, -0.01, 0.2, -0.02, np.inf]))
    assert c.min_clearance == -0.02 and c.collision_cycles == 2
    assert metrics.clearance_stats(np.zeros(0)).min_clearance == float("inf")
    p50, p99 = metrics.percentiles(np.arange(101.0))
    assert p50 == 50.0 and p99 == pytest.approx(99.0)


def test_joint_motion() -> None:
    q = np.array([[0.0, 1.0], [0.5, 0.0], [0.2, 0.5]])
    dq = np.array([[1.0, -1.0], [-1.0, 0.0], [0.0, 2.0]])
    rng_, length = metrics.joint_motion(q, dq, dt=0.5)
    np.testing.assert_allclose(rng_, [0.5, 1.0])
    np.testing.assert_allclose(length, [1.0, 1.5])
