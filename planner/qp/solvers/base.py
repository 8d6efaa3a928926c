"""What every QP solver of the planner returns and the Protocol it follows (registry.py names them).

A solver takes a `VelocityQP` (planner/qp/problem.py) and returns a `SolveResult`, or raises

* `InfeasibleQPError(message, problem=qp, result=partial)` when the QP has no feasible point
  (`partial.status == "infeasible"`, `partial.dq` is the solver's best point: finite, never NaN);
* `SolverError(message, problem=qp, result=partial_or_None)` on bad input (NaN/inf in the data,
  wrong shapes) or non-convergence (`partial.status == "failed"`).

Sign convention of the multipliers (shared by every solver here): at the optimum

    H q̇ + f + Jᵀ λ + Σ_c μ_c ∇g_c(q̇) = 0,   μ ≥ 0,

with the inequality list in the log's `VelocityQP.active_set` order: index i = lower bound of
joint i (g = lower_i − q̇_i), n + i = upper bound of joint i (g = q̇_i − upper_i), 2n + r = row r of
A (g = A_r q̇ − b_r).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from planner.qp.problem import VelocityQP

FloatArray = NDArray[np.float64]
Status = Literal["ok", "infeasible", "failed"]


@dataclass
class SolveResult:
    """One solve. `residual` = max(eq_residual, bound_violation, ineq_violation).

    `status` is "ok" for every returned result; "infeasible" / "failed" only appear on the
    partial results carried by `InfeasibleQPError` / `SolverError`.
    `iterations` counts outer iterations for ALM (active-set iterations for daqp);
    `inner_iterations` the total inner ones (0 when the solver has no inner loop).
    `active` follows `VelocityQP.active_set` (by slack ≤ 1e-7).
    `multipliers` are the inequality multipliers μ (length 2n + rows of A, same order as
    `active`), `eq_multipliers` the equality multipliers λ; None when not available.
    """

    dq: FloatArray
    status: Status
    iterations: int
    residual: float
    eq_residual: float
    bound_violation: float
    ineq_violation: float
    solve_time: float
    active: list[int] = field(default_factory=list)
    multipliers: FloatArray | None = None
    eq_multipliers: FloatArray | None = None
    inner_iterations: int = 0
    solver: str = ""
    dual_residual: float = float("nan")


@runtime_checkable
class QPSolver(Protocol):
    """A QP solver. It may keep state between calls (warm start of the next cycle)."""

    name: str

    def solve(self, qp: VelocityQP, warm_start: FloatArray | None = None) -> SolveResult: ...


def measure(
    qp: VelocityQP, dq: FloatArray, tol: float = 1e-7
) -> tuple[float, float, float, list[int]]:
    """(eq_residual, bound_violation, ineq_violation, active) of `dq`, by the QP's own methods.

    A non-finite dq gives inf residuals (so it can never pass a tolerance)."""
    if not np.all(np.isfinite(dq)):
        inf = float("inf")
        return inf, inf, inf, []
    return (
        qp.equality_residual(dq),
        qp.bound_violation(dq),
        qp.inequality_violation(dq),
        qp.active_set(dq, tol),
    )


def result_from_point(
    qp: VelocityQP,
    dq: FloatArray,
    *,
    status: Status,
    iterations: int,
    solve_time: float,
    solver: str,
    multipliers: FloatArray | None = None,
    eq_multipliers: FloatArray | None = None,
    inner_iterations: int = 0,
) -> SolveResult:
    """Build a SolveResult measuring the residuals of `dq` against `qp` (slow path helper)."""
    eq, bnd, ineq, active = measure(qp, dq)
    return SolveResult(
        dq=dq,
        status=status,
        iterations=iterations,
        residual=max(eq, bnd, ineq),
        eq_residual=eq,
        bound_violation=bnd,
        ineq_violation=ineq,
        solve_time=solve_time,
        active=active,
        multipliers=multipliers,
        eq_multipliers=eq_multipliers,
        inner_iterations=inner_iterations,
        solver=solver,
    )
