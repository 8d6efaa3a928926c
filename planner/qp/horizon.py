"""The QP of one SQP step of the path layer (planner/planners/path_plan.py), and the solvers it
can be handed to.

    minimise    ½ zᵀ H z + gᵀ z
    subject to  l ≤ C z ≤ u,   lb ≤ z ≤ ub

The path layer eliminates the positions (q_j is a fixed linear map of the velocities), so the
problem is dense: ~315 velocities plus one slack per node on Bridge-I, ~700 two-sided rows.
Which solver, measured (tests/benchmarks/RESULTS.md, "ke-plan"): daqp (a runtime dependency
already) plans Bridge-I's whole path in 10–16 SQP iterations, 2.5 s on an idle core. proxsuite
(dense, a test dependency) did not solve these QPs as set up here: it reports them primal
infeasible (daqp solves the same QP), and the SQP then rejects every step. The first
formulation kept the positions as variables (sparse, ~950 variables, equality dynamics, L1 task
slacks): one QP took 15–30 s with
proxsuite sparse, 50 s with proxsuite dense and 8 s or failed with daqp, so the positions are
eliminated and the task is a stiff least-squares term. OSQP, Clarabel and HPIPM would be new
dependencies and were not tried: daqp already plans the whole path in seconds.
"""

from __future__ import annotations

from collections.abc import Callable
from ctypes import c_int
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

INFINITY = 1.0e20
"""What stands for an absent bound."""


@dataclass(frozen=True)
class HorizonQP:
    H: FloatArray
    g: FloatArray
    C: FloatArray
    lower: FloatArray
    upper: FloatArray
    lb: FloatArray
    ub: FloatArray

    @property
    def n(self) -> int:
        return int(self.g.size)

    def objective(self, z: FloatArray) -> float:
        return float(0.5 * z @ self.H @ z + self.g @ z)

    def violation(self, z: FloatArray) -> float:
        """Largest violation of any constraint at z (∞-norm)."""
        Cz = self.C @ z
        parts = [self.lower - Cz, Cz - self.upper, self.lb - z, z - self.ub]
        return float(max(0.0, *(float(p.max()) for p in parts if p.size)))


class HorizonSolveError(Exception):
    """The QP solver returned no usable point (the SQP step is rejected)."""


def _daqp(qp: HorizonQP, tol: float, max_iter: int) -> FloatArray:
    import daqp

    upper = np.minimum(np.concatenate([qp.ub, qp.upper]), 1e30)
    lower = np.maximum(np.concatenate([qp.lb, qp.lower]), -1e30)
    sense = np.zeros(upper.size, dtype=c_int)
    x, _, flag, _ = daqp.solve(
        qp.H, qp.g, qp.C, upper, lower, sense, primal_tol=tol, iter_limit=max_iter
    )
    if flag < 0:
        raise HorizonSolveError(f"daqp exit flag {flag}")
    return np.asarray(x, dtype=float)


def _proxsuite_dense(qp: HorizonQP, tol: float, max_iter: int) -> FloatArray:
    import proxsuite

    res = proxsuite.proxqp.dense.solve(
        qp.H,
        qp.g,
        None,
        None,
        qp.C,
        qp.lower,
        qp.upper,
        l_box=qp.lb,
        u_box=qp.ub,
        eps_abs=tol,
        max_iter=max_iter,
    )
    if res.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
        raise HorizonSolveError(f"proxsuite dense: {res.info.status}")
    return np.asarray(res.x, dtype=float)


HORIZON_SOLVERS: dict[str, Callable[[HorizonQP, float, int], FloatArray]] = {
    "daqp": _daqp,
    "proxsuite-dense": _proxsuite_dense,
}
DEFAULT_SOLVER = "daqp"


def solve_horizon_qp(
    qp: HorizonQP, solver: str = DEFAULT_SOLVER, tol: float = 1e-9, max_iter: int = 10_000
) -> FloatArray:
    """The minimiser; HorizonSolveError when the solver's point is not finite or leaves the
    constraints by more than 1e-6 (a stopped or failed solve)."""
    try:
        fn = HORIZON_SOLVERS[solver]
    except KeyError as exc:
        raise HorizonSolveError(
            f"unknown horizon solver {solver!r} (known: {', '.join(HORIZON_SOLVERS)})"
        ) from exc
    z = fn(qp, tol, max_iter)
    if z.shape != (qp.n,) or not np.all(np.isfinite(z)):
        raise HorizonSolveError(f"{solver} returned no finite point")
    viol = qp.violation(z)
    if viol > 1e-6:
        raise HorizonSolveError(f"{solver} point violates the constraints by {viol:.3g}")
    return z
