"""Method (2) of the paper (its ref. [19]): a primal-dual projection neural
network solving the velocity-level kinetic-energy QP with the joint position,
velocity and acceleration limits merged into bounds Ω± — but no obstacles:

    min ½ q̇ᵀ M(q) q̇   s.t.   J q̇ = ẋ,   Ω⁻ ≤ q̇ ≤ Ω⁺

The network is the LVI-based primal-dual neural network (LVI-PDNN) of
Y. Zhang, S. S. Ge and T. H. Lee, "A unified quadratic-programming-based
dynamical system approach to joint torque optimization of physically
constrained redundant manipulators", IEEE Trans. SMC-B 34(5):2126–2132, 2004,
and Y. Zhang, "On the LVI-based primal-dual neural network for solving online
linear and quadratic programming problems", Proc. ACC 2005, pp. 1351–1356.
For the QP min ½xᵀWx + cᵀx s.t. Jx = d, ξ⁻ ≤ x ≤ ξ⁺, with the primal-dual
state y = [x; u] (u the equality multiplier):

    H = [[W, −Jᵀ], [J, 0]],   p = [c; −d],   Ω = [ξ⁻, ξ⁺] × [−ϖ, ϖ]^m
    ẏ = γ (I + Hᵀ) (P_Ω(y − (H y + p)) − y)

whose equilibria are exactly the QP's KKT points (the linear variational
inequality LVI(Ω, H, p)), reached globally and exponentially for W ≻ 0.

Discrete time, cost and accuracy visible: each control cycle integrates the
network ODE by explicit Euler, y ← y + γ h (I + Hᵀ)(P_Ω(y − (Hy + p)) − y),
for a FIXED number of steps (`network_steps`), warm-started from the previous
cycle's network state. The record's `iterations` is that number of steps,
`residual` the equality residual ‖J q̇ − ẋ‖∞ of the command, `status` `ok` (or
`relaxed` when Ω± itself had to be relaxed, see planner/robot/velocity_bounds.py). No
convergence test is made: what the network reaches in those steps is the
command, as on a controller with a fixed time budget.

Choices where the papers are silent (documented here, tested in tests/baselines/):
* Problem scaling before the network (`precondition`, default on): the
  network runs on the equivalent QP in z = D⁻¹q̇ with task rows T J D z = T ẋ.
  D (and a row scaling R) come from Ruiz's symmetric equilibration of the KKT
  matrix (10 sweeps, `ruiz_iterations`); T = Σ⁻¹Uᵀ R from the SVD
  R J D = U Σ Vᵀ of the 3×5 task matrix makes the scaled task rows
  orthonormal. M's eigenvalues span ~10⁻³…10³ kg·m² on the BIRM and, once the
  turret (joint 1) leaves 0, the heavy joint 1 alone carries one task
  direction: unscaled, or with diagonal scaling alone, the network's slowest
  mode is 10³–10⁶ times slower than its fastest and it needs 10⁴–10⁵ steps
  from a cold start. Neither scaling inverts M; the optimum in q̇ is
  unchanged, only the network's time scales change.
* ϖ (`dual_bound`, in the scaled units) bounds the equality multiplier as in
  the LVI-PDNN's "sufficiently large" constant; it keeps the state finite on
  cycles where Ω± leaves the task infeasible (then the network settles at a
  compromise instead of diverging).
* The command is the primal part of the state projected onto Ω± (`clip_output`,
  default on), so a not-yet-converged network still never commands outside the
  bounds; with `clip_output=False` the raw state is commanded.
* γ h (`gamma` × `step`) = 0.25 by default (γ = 2.5·10⁴ s⁻¹, h = 10 µs of
  network time per step): explicit Euler of the linear pieces is stable for
  |1 − γhλ| < 1 for the eigenvalues λ of (I + Hᵀ)H, i.e. γh ≲ 0.35 on the scaled
  BIRM problems (tests/baselines/ check the margin); the per-cycle lag of
  the warm-started network falls as 1/(γh · network_steps).
* `network_steps` = 100 by default (~0.5 ms per cycle in numpy, ~10× the
  active-set QP): warm-started on Bridge-I it tracks as well as the exact QP
  (end-effector error ~10⁻⁴ m) at ~1 % more kinetic energy; from a cold start
  it needs ~10³ steps to reach 10⁻⁸ of the optimum (tests/baselines/).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.planners.base import (
    CycleConstraint,
    CycleContext,
    CycleSettings,
    VelocityPlannerBase,
    VelocitySolution,
)
from planner.planners.cycle_record import Status
from planner.qp.problem import VelocityQP
from planner.robot.model import JointLimits, RobotModel

FloatArray = NDArray[np.float64]


def ruiz_equilibration(
    M: FloatArray, J: FloatArray, iterations: int = 10
) -> tuple[FloatArray, FloatArray]:
    """Diagonal scalings (d, r) with which the KKT matrix [[DMD, (RJD)ᵀ], [RJD, 0]] has
    rows of ∞-norm ≈ 1 (Ruiz's symmetric equilibration, as used by OSQP). The QP in
    z = D⁻¹q̇ with the task rows scaled by R has the same optimum q̇ = D z*."""
    d = np.ones(M.shape[0])
    r = np.ones(J.shape[0])
    for _ in range(int(iterations)):
        Ws = d[:, None] * M * d[None, :]
        Js = r[:, None] * J * d[None, :]
        col = np.maximum(np.abs(Ws).max(axis=0), np.abs(Js).max(axis=0))
        row = np.abs(Js).max(axis=1)
        d /= np.sqrt(np.maximum(col, 1e-12))
        r /= np.sqrt(np.maximum(row, 1e-12))
    return d, r


def scale_problem(
    M: FloatArray, J: FloatArray, ruiz_iterations: int = 10
) -> tuple[FloatArray, FloatArray]:
    """(d, T): the network solves the equivalent QP in z = D⁻¹q̇ with task rows T J D z = T ẋ.
    D, R from Ruiz; then T = Σ⁻¹Uᵀ R with R J D = U Σ Vᵀ, so the task rows T J D = Vᵀ are
    orthonormal. Multipliers map as u = Tᵀ u'."""
    d, r = ruiz_equilibration(M, J, ruiz_iterations)
    U, S, _ = np.linalg.svd(r[:, None] * J * d[None, :], full_matrices=False)
    S = np.maximum(S, 1e-9 * max(float(S[0]), 1e-300))
    return d, (U.T / S[:, None]) * r[None, :]


class PDNNState:
    """The network state in physical units (q̇, equality multiplier), kept between cycles."""

    def __init__(self, n: int, m: int) -> None:
        self.x = np.zeros(n)
        self.u = np.zeros(m)


def lvi_pdnn(
    W: FloatArray,
    J: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    steps: int,
    gain_step: float,
    x0: FloatArray,
    u0: FloatArray,
    dual_bound: float = np.inf,
) -> tuple[FloatArray, FloatArray]:
    """`steps` explicit-Euler steps (γh = `gain_step`) of the LVI-PDNN for
    min ½xᵀWx s.t. Jx = d, lower ≤ x ≤ upper, from (x0, u0). Returns the state (x, u)."""
    n, m = W.shape[0], J.shape[0]
    H = np.zeros((n + m, n + m))
    H[:n, :n] = W
    H[:n, n:] = -J.T
    H[n:, :n] = J
    p = np.concatenate([np.zeros(n), -d])
    lo = np.concatenate([lower, np.full(m, -dual_bound)])
    hi = np.concatenate([upper, np.full(m, dual_bound)])
    eye = np.eye(n + m)
    A = eye - H  # y − (H y + p) = A y − p
    G = gain_step * (eye + H.T)
    y = np.concatenate([x0, np.clip(u0, -dual_bound, dual_bound)])
    for _ in range(int(steps)):
        v = A @ y - p
        np.clip(v, lo, hi, out=v)
        v -= y
        y += G @ v
    return y[:n].copy(), y[n:].copy()


class PDNNPlanner(VelocityPlannerBase):
    """Method (2): LVI-PDNN, fixed network steps per cycle, warm-started."""

    solver_name = "lvi-pdnn"

    def __init__(
        self,
        model: RobotModel,
        limits: JointLimits,
        dt: float,
        name: str = "pnn",
        cycle: CycleSettings | None = None,
        network_steps: int = 100,
        gamma: float = 2.5e4,
        step: float = 1.0e-5,
        dual_bound: float = 1.0e3,
        precondition: bool = True,
        ruiz_iterations: int = 10,
        clip_output: bool = True,
        warm_start: bool = True,
        constraints: list[CycleConstraint] | None = None,
    ) -> None:
        super().__init__(model, limits, dt, cycle, constraints, use_constraint_rows=False)
        if int(network_steps) < 0:
            raise ValueError("network_steps must be ≥ 0")
        self.name = name
        self.network_steps = int(network_steps)
        self.gamma = float(gamma)
        self.step_s = float(step)
        self.dual_bound = float(dual_bound)
        self.precondition = bool(precondition)
        self.ruiz_iterations = int(ruiz_iterations)
        self.clip_output = bool(clip_output)
        self.warm_start = bool(warm_start)
        self.state = PDNNState(model.n, 3)

    def reset(self) -> None:
        super().reset()
        self.state = PDNNState(self.model.n, 3)

    def settings(self) -> dict[str, Any]:
        out = super().settings()
        out.update(
            network="LVI-PDNN (Zhang, Ge & Lee 2004), explicit Euler",
            network_steps=self.network_steps,
            gamma=self.gamma,
            step=self.step_s,
            dual_bound=self.dual_bound,
            precondition=self.precondition,
            ruiz_iterations=self.ruiz_iterations,
            clip_output=self.clip_output,
            warm_start=self.warm_start,
        )
        return out

    def solve_velocity(self, ctx: CycleContext) -> VelocitySolution:
        M, J, xdot = ctx.kin.M, ctx.kin.J, ctx.xdot_task
        lower, upper = ctx.bounds.lower, ctx.bounds.upper
        n = self.model.n
        m = J.shape[0]
        if self.precondition:
            dscale, T = scale_problem(M, J, self.ruiz_iterations)
        else:
            dscale, T = np.ones(n), np.eye(m)
        Ws = dscale[:, None] * M * dscale[None, :]
        Js = T @ (J * dscale[None, :])
        if self.warm_start:
            x0, u0 = self.state.x, self.state.u
        else:
            x0, u0 = np.zeros(n), np.zeros(m)
        z, us = lvi_pdnn(
            Ws,
            Js,
            T @ xdot,
            lower / dscale,
            upper / dscale,
            self.network_steps,
            self.gamma * self.step_s,
            x0 / dscale,
            np.asarray(np.linalg.solve(T.T, u0), dtype=np.float64),  # u' = T⁻ᵀ u
            self.dual_bound,
        )
        x = dscale * z
        self.state.x = x
        self.state.u = T.T @ us
        dq = np.clip(x, lower, upper) if self.clip_output else x
        qp = VelocityQP(H=M, J=J, xdot=xdot, lower=lower, upper=upper)
        status: Status = "relaxed" if ctx.bounds.relaxed else "ok"
        return VelocitySolution(
            dq, status, self.network_steps, qp.equality_residual(dq), qp.active_set(dq)
        )
