"""Method (2) `pnn`: LVI-based primal-dual neural network, fixed Euler steps per cycle."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.planners.base import ConstraintRows, CycleContext, CycleInput
from planner.planners.pdnn import PDNNPlanner, lvi_pdnn, ruiz_equilibration, scale_problem
from planner.planners.registry import make_planner
from planner.qp.problem import VelocityQP
from planner.qp.solvers.registry import make_solver
from planner.robot.model import RobotModel
from planner.robot.velocity_bounds import VelocityBounds
from planner.world.scenario import Scenario

CONFIGS = [
    [0.0, 0.399863636853, 0.000371011163, -0.303445430860, 0.000573269992],  # bridge-i q0
    [0.0, 0.6, 0.5, -0.8, -2.0],
    [0.0, 0.7, 0.9, -1.0, -3.1],
    [0.3, 0.5, 0.2, -0.5, 1.0],  # turret turned: x and y rows mix
    [-0.5, 0.9, 0.3, 0.5, 2.5],
]


def _context(
    model: RobotModel, q: np.ndarray, xdot: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> CycleContext:
    kin = model.kinematics(q)
    inp = CycleInput(0.0, 0, q, np.zeros(model.n), kin.x, xdot)
    bounds = VelocityBounds(lower, upper, np.zeros(model.n, dtype=bool), lower, upper)
    rows = ConstraintRows(np.zeros((0, model.n)), np.zeros(0))
    return CycleContext(inp, kin, bounds, xdot, rows, np.eye(3), np.zeros(3))


def _problem(model: RobotModel, q: list[float]) -> tuple[CycleContext, np.ndarray]:
    """A QP whose optimum has the fastest joint pinned at half its free speed, and its
    daqp solution."""
    qa = np.asarray(q, dtype=float)
    xdot = np.array([0.001, 0.01, 0.005])
    kin = model.kinematics(qa)
    free = np.linalg.solve(
        kin.M, kin.J.T @ np.linalg.solve(kin.J @ np.linalg.solve(kin.M, kin.J.T), xdot)
    )
    lower, upper = np.full(5, -0.2), np.full(5, 0.2)
    j = int(np.argmax(np.abs(free)))
    if free[j] > 0:
        upper[j] = 0.5 * free[j]
    else:
        lower[j] = 0.5 * free[j]
    ref = make_solver("daqp").solve(VelocityQP(kin.M, kin.J, xdot, lower, upper))
    assert ref.active  # the bound is active at the optimum
    return _context(model, qa, xdot, lower, upper), ref.dq


@pytest.mark.parametrize("q", CONFIGS)
def test_converges_to_the_qp_optimum_as_network_steps_grow(
    scenario: Scenario, model: RobotModel, q: list[float]
) -> None:
    ctx, optimum = _problem(model, q)
    errors = []
    for steps in (10, 100, 1000, 3000):
        planner = make_planner("pnn", scenario, model=model, network_steps=steps, warm_start=False)
        sol = planner.solve_velocity(ctx)
        assert sol.iterations == steps
        errors.append(float(np.max(np.abs(sol.dq - optimum))))
    assert errors[0] > errors[-1]
    assert all(b <= a * 1.01 for a, b in itertools.pairwise(errors))
    assert errors[-1] < 1e-8


def test_warm_start_continues_the_same_network_trajectory(
    scenario: Scenario, model: RobotModel
) -> None:
    ctx, _ = _problem(model, CONFIGS[1])
    one = make_planner("pnn", scenario, model=model, network_steps=400)
    split = make_planner("pnn", scenario, model=model, network_steps=200)
    a = one.solve_velocity(ctx).dq
    split.solve_velocity(ctx)
    b = split.solve_velocity(ctx).dq  # 200 + 200 steps on the same problem
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-14)
    split.reset()
    cold = split.solve_velocity(ctx).dq
    fresh = make_planner("pnn", scenario, model=model, network_steps=200).solve_velocity(ctx).dq
    np.testing.assert_allclose(cold, fresh, rtol=1e-12, atol=1e-15)


def test_the_qp_optimum_is_a_fixed_point_of_the_network(model: RobotModel) -> None:
    ctx, optimum = _problem(model, CONFIGS[2])
    kin = ctx.kin  # unscaled problem: γh = 1e-7 keeps explicit Euler stable (ρ(H + HᵀH) ~ 10⁶)
    # KKT multiplier of the equality from the free joints: M q̇ − Jᵀu = 0 on the free rows
    free = (optimum > ctx.bounds.lower + 1e-9) & (optimum < ctx.bounds.upper - 1e-9)
    u = np.linalg.lstsq(kin.J[:, free].T, (kin.M @ optimum)[free], rcond=None)[0]
    x, u_out = lvi_pdnn(
        kin.M, kin.J, ctx.xdot_task, ctx.bounds.lower, ctx.bounds.upper, 50, 1e-7, optimum, u
    )
    np.testing.assert_allclose(x, optimum, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(u_out, u, rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("steps", [0, 1, 3, 20])
def test_commands_respect_the_bounds_at_any_step_count(
    scenario: Scenario, model: RobotModel, steps: int
) -> None:
    rng = np.random.default_rng(steps)
    planner = make_planner("pnn", scenario, model=model, network_steps=steps)
    for _ in range(20):
        q = np.asarray(CONFIGS[rng.integers(len(CONFIGS))]) + rng.normal(0, 0.05, 5)
        centre = rng.normal(0, 0.02, 5)
        half = rng.uniform(1e-5, 0.01, 5)
        ctx = _context(model, q, rng.normal(0, 0.02, 3), centre - half, centre + half)
        sol = planner.solve_velocity(ctx)
        assert np.all(sol.dq >= ctx.bounds.lower) and np.all(sol.dq <= ctx.bounds.upper)
        assert sol.residual == pytest.approx(
            float(np.max(np.abs(ctx.kin.J @ sol.dq - ctx.xdot_task))), abs=1e-15
        )


def test_unclipped_output_is_the_raw_network_state(scenario: Scenario, model: RobotModel) -> None:
    ctx, _ = _problem(model, CONFIGS[0])
    raw = make_planner("pnn", scenario, model=model, network_steps=5, clip_output=False)
    sol = raw.solve_velocity(ctx)
    assert isinstance(raw, PDNNPlanner)
    np.testing.assert_array_equal(sol.dq, raw.state.x)


def test_infeasible_bounds_keep_the_state_finite(scenario: Scenario, model: RobotModel) -> None:
    """Bounds that forbid the task (all joints pinned near 0, a fast ẋ): the dual bound ϖ
    keeps the network finite and the command inside the bounds."""
    q = np.asarray(CONFIGS[1])
    ctx = _context(model, q, np.array([0.0, 0.05, 0.05]), np.full(5, -1e-4), np.full(5, 1e-4))
    planner = make_planner("pnn", scenario, model=model, network_steps=2000)
    for _ in range(5):
        sol = planner.solve_velocity(ctx)
    assert isinstance(planner, PDNNPlanner)
    assert np.all(np.isfinite(planner.state.u)) and np.all(np.isfinite(sol.dq))
    assert np.all(np.abs(sol.dq) <= 1e-4)
    assert sol.residual > 1e-3


def test_euler_step_is_stable_for_the_default_gain(scenario: Scenario, model: RobotModel) -> None:
    """|1 − γhλ| < 1 for every eigenvalue of (I + Hᵀ)H of the scaled problem, with all
    joints free and with any one joint held at a bound, at configurations along the path."""
    planner = make_planner("pnn", scenario, model=model)
    assert isinstance(planner, PDNNPlanner)
    alpha = planner.gamma * planner.step_s
    qs = [np.asarray(c) for c in CONFIGS]
    rec_q = np.asarray(scenario.q0, dtype=float)
    worst = 0.0
    for q in [*qs, rec_q]:
        kin = model.kinematics(q)
        d, T = scale_problem(kin.M, kin.J)
        W = d[:, None] * kin.M * d[None, :]
        Jn = T @ (kin.J * d[None, :])
        for keep in [list(range(5))] + [[i for i in range(5) if i != j] for j in range(5)]:
            n = len(keep)
            H = np.zeros((n + 3, n + 3))
            H[:n, :n] = W[np.ix_(keep, keep)]
            H[:n, n:] = -Jn[:, keep].T
            H[n:, :n] = Jn[:, keep]
            lam = np.linalg.eigvals((np.eye(n + 3) + H.T) @ H)
            worst = max(worst, float(np.max(np.abs(1.0 - alpha * lam))))
    assert worst <= 1.0 + 1e-9


def test_ruiz_scaling_keeps_the_optimum(model: RobotModel) -> None:
    ctx, optimum = _problem(model, CONFIGS[3])
    kin = ctx.kin
    d, r = ruiz_equilibration(kin.M, kin.J)
    scaled = VelocityQP(
        d[:, None] * kin.M * d[None, :],
        r[:, None] * kin.J * d[None, :],
        r * ctx.xdot_task,
        ctx.bounds.lower / d,
        ctx.bounds.upper / d,
    )
    z = make_solver("daqp").solve(scaled).dq
    np.testing.assert_allclose(d * z, optimum, rtol=1e-6, atol=1e-10)
    K = np.block([[scaled.H, scaled.J.T], [scaled.J, np.zeros((3, 3))]])
    np.testing.assert_allclose(np.abs(K).max(axis=1), 1.0, rtol=0.1)


def test_status_relaxed_when_the_bounds_were_relaxed(scenario: Scenario, model: RobotModel) -> None:
    q = np.asarray(CONFIGS[0])
    ctx = _context(model, q, np.zeros(3), np.full(5, -0.01), np.full(5, 0.01))
    relaxed = VelocityBounds(
        ctx.bounds.lower,
        ctx.bounds.upper,
        np.array([0, 0, 0, 0, 1], dtype=bool),
        ctx.bounds.lower,
        ctx.bounds.upper,
    )
    planner = make_planner("pnn", scenario, model=model)
    assert planner.solve_velocity(ctx).status == "ok"
    ctx.bounds = relaxed
    assert planner.solve_velocity(ctx).status == "relaxed"


def test_record_measures_distances_but_adds_no_rows(scenario: Scenario, model: RobotModel) -> None:
    planner = make_planner("pnn", scenario, model=model)
    q = np.asarray(scenario.q0, dtype=float)
    rec = planner.step(CycleInput(0.0, 0, q, np.zeros(5), model.fk(q), np.zeros(3)))
    assert rec.a_rows.shape == (0, 5) and rec.distances.size > 0
    assert rec.iterations == planner.settings()["network_steps"] == 100
    assert rec.solver_name if hasattr(rec, "solver_name") else planner.solver_name == "lvi-pdnn"
    assert planner.settings()["collision_rows"] is False


@pytest.mark.parametrize("q", CONFIGS)
def test_scaled_task_rows_are_orthonormal_and_the_optimum_is_kept(
    model: RobotModel, q: list[float]
) -> None:
    ctx, optimum = _problem(model, q)
    kin = ctx.kin
    d, T = scale_problem(kin.M, kin.J)
    Jn = T @ (kin.J * d[None, :])
    np.testing.assert_allclose(Jn @ Jn.T, np.eye(3), atol=1e-10)
    scaled = VelocityQP(
        d[:, None] * kin.M * d[None, :],
        Jn,
        T @ ctx.xdot_task,
        ctx.bounds.lower / d,
        ctx.bounds.upper / d,
    )
    np.testing.assert_allclose(d * make_solver("daqp").solve(scaled).dq, optimum, atol=1e-9)


def test_scaling_is_what_makes_a_few_hundred_steps_enough(
    scenario: Scenario, model: RobotModel
) -> None:
    """The documented reason for `precondition`: at 1000 cold-start steps the scaled network
    is at the optimum, the plain one (with a γh small enough to be stable) is nowhere near."""
    ctx, optimum = _problem(model, CONFIGS[1])
    scaled = make_planner("pnn", scenario, model=model, network_steps=1000, warm_start=False)
    plain = make_planner(
        "pnn",
        scenario,
        model=model,
        network_steps=1000,
        warm_start=False,
        precondition=False,
        step=1e-10,
    )
    assert np.max(np.abs(scaled.solve_velocity(ctx).dq - optimum)) < 1e-8
    assert np.max(np.abs(plain.solve_velocity(ctx).dq - optimum)) > 1e-3 * np.max(np.abs(optimum))
