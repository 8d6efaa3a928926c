"""Reference solvers: the same QP handed directly to an established active-set / ALM code.

* ``daqp`` (MIT, a runtime dependency): the joint bounds go in as DAQP's simple bounds (the first n
  entries of bupper/blower), the task rows J q̇ = ẋ as constraints with sense 5 (equality) and
  blower = bupper = ẋ, the damper rows A q̇ ≤ b as one-sided inequalities (blower = −1e30).
  Exit flags: 1 / 2 → ok, −1 → InfeasibleQPError, anything else → SolverError.
* ``proxsuite`` (BSD, test dependency): proxqp dense, with box constraints for the bounds.
  Measured: its direct call reports ~5 % of feasible random QPs with degenerate vertices
  (zero-slack rows, pinned joints) as primal infeasible (eps_primal_inf is not reachable through
  `dense.solve`); use it as a second opinion, not as the only oracle.

DAQP's stationarity is H x + f + Aᵀ lam = 0 with lam > 0 on an active upper side and < 0 on an
active lower side; it is mapped to this package's μ ≥ 0 convention (see base.py).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from planner.errors import InfeasibleQPError, SolverError
from planner.qp.problem import VelocityQP
from planner.qp.solvers.base import FloatArray, SolveResult, result_from_point
from planner.qp.solvers.residuals import (
    ACTIVE_TOL,
    mu_from_signed,
    point_residuals,
    qp_data_finite,
)

_DAQP_OK = (1, 2)
_DAQP_INFEASIBLE = -1
_DAQP_FLAGS = {
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "non-convex (H not positive definite)",
    -6: "overdetermined initial active set",
    -7: "time limit",
    -8: "unsupported problem",
}


def _check_finite(qp: VelocityQP, linear: FloatArray | None = None) -> None:
    """NaN anywhere or inf in H, J, A, ẋ, f → SolverError; ±inf bounds and b = +inf mean "no
    constraint"; b = −inf or lower = +inf / upper = −inf → InfeasibleQPError. `linear` is
    `qp.linear` when the caller has it already."""
    f = qp.linear if linear is None else linear
    if qp_data_finite(qp.H, f, qp.J, qp.xdot, qp.A, qp.b, qp.lower, qp.upper):
        return  # the usual cycle: one compiled pass, no per-array numpy tests
    parts = [qp.H, qp.J, qp.A, qp.xdot, f]
    if not math.isfinite(sum(float(a.sum()) for a in parts)):
        for name, a in zip(("H", "J", "A", "xdot", "f"), parts, strict=True):
            if not np.all(np.isfinite(a)):
                raise SolverError(f"QP data '{name}' contain NaN or inf", problem=qp)
    for name, a in (("lower", qp.lower), ("upper", qp.upper), ("b", qp.b)):
        if np.any(np.isnan(a)):
            raise SolverError(f"QP data '{name}' contain NaN", problem=qp)
    if np.any(qp.b == -np.inf) or np.any(qp.lower == np.inf) or np.any(qp.upper == -np.inf):
        raise InfeasibleQPError(
            "a bound or row of b is infinite on its feasible side",
            problem=qp,
            result=result_from_point(
                qp, np.zeros(qp.n), status="infeasible", iterations=0, solve_time=0.0, solver=""
            ),
        )


def _mu_from_signed(lam_bounds: FloatArray, lam_rows: FloatArray) -> FloatArray:
    """Signed bound multipliers (+ upper, − lower) and row multipliers → μ in active-set order."""
    return np.concatenate(
        (np.maximum(-lam_bounds, 0.0), np.maximum(lam_bounds, 0.0), np.maximum(lam_rows, 0.0))
    )


class DaqpSolver:
    """DAQP called directly. `settings` go to `daqp.solve` (e.g. primal_tol, iter_limit).

    An "optimal" exit whose point violates the constraints by more than `check_tol` is reported
    as SolverError (seen with near-singular J), never returned as ok."""

    name = "daqp"

    def __init__(self, check_tol: float = 1e-6, **settings: Any) -> None:
        import daqp  # runtime dependency; imported here so the module loads without it

        self._solve = daqp.solve
        self.check_tol = check_tol
        # primal_tol 1e-9: daqp's default 1e-6 leaves constraints violated by up to 1e-6, 1e-10
        # gives false "infeasible". eq_reduction=1 (eliminate J q̇ = ẋ first): with the default,
        # a near-singular J (σ_min ≲ 1e-3) gives exit -6/-2/-1 or an "optimal" x with
        # ‖Jq̇ − ẋ‖ up to 1e-3 (measured on random QPs, see tests/solvers).
        self.settings: dict[str, Any] = {"primal_tol": 1e-9, "eq_reduction": 1, **settings}
        self._sense: dict[tuple[int, int, int], Any] = {}
        self._lo_rows: dict[int, FloatArray] = {}

    def solve(self, qp: VelocityQP, warm_start: FloatArray | None = None) -> SolveResult:
        t0 = time.perf_counter()
        linear = qp.linear  # a new zero vector on every access when f is None
        _check_finite(qp, linear)
        n, m, p = qp.n, qp.J.shape[0], qp.A.shape[0]
        key = (n, m, p)
        sense = self._sense.get(key)
        if sense is None:
            sense = np.zeros(n + m + p, dtype=np.intc)
            sense[n : n + m] = 5
            self._sense[key] = sense
        lo_rows = self._lo_rows.get(p)
        if lo_rows is None:
            lo_rows = np.full(p, -1e30)
            self._lo_rows[p] = lo_rows
        A = np.concatenate((qp.J, qp.A)) if p else qp.J
        bupper = np.concatenate((qp.upper, qp.xdot, qp.b))
        blower = np.concatenate((qp.lower, qp.xdot, lo_rows))
        x, _fval, flag, info = self._solve(qp.H, linear, A, bupper, blower, sense, **self.settings)
        elapsed = time.perf_counter() - t0
        lam = np.asarray(info["lam"], dtype=np.float64)
        x = np.asarray(x, dtype=np.float64)
        # NaN or inf in x makes either sum non-finite; the list's costs a fifth of ndarray.sum
        finite = math.isfinite(sum(x.tolist()))
        if flag in _DAQP_OK and finite:
            eq, bnd, ineq, active = point_residuals(
                x, qp.lower, qp.upper, qp.J, qp.xdot, qp.A, qp.b, ACTIVE_TOL
            )
            res = SolveResult(
                dq=x,
                status="ok",
                iterations=int(info["iterations"]),
                residual=max(eq, bnd, ineq),
                eq_residual=eq,
                bound_violation=bnd,
                ineq_violation=ineq,
                solve_time=time.perf_counter() - t0,
                active=active.tolist(),
                multipliers=mu_from_signed(lam, n, m),
                eq_multipliers=lam[n : n + m],
                solver=self.name,
            )
            if res.residual <= self.check_tol:
                return res
            res.status = "failed"
            raise SolverError(
                f"daqp reported optimal but the point misses the constraints by "
                f"{res.residual:.3g} (> {self.check_tol:g})",
                problem=qp,
                result=res,
            )
        partial = result_from_point(
            qp,
            np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0),
            status="infeasible" if flag == _DAQP_INFEASIBLE else "failed",
            iterations=int(info["iterations"]),
            solve_time=elapsed,
            solver=self.name,
        )
        if flag == _DAQP_INFEASIBLE:
            raise InfeasibleQPError("QP infeasible (daqp exit flag -1)", problem=qp, result=partial)
        reason = _DAQP_FLAGS.get(flag, "non-finite solution" if flag in _DAQP_OK else "unknown")
        raise SolverError(f"daqp failed: exit flag {flag} ({reason})", problem=qp, result=partial)


class ProxsuiteSolver:
    """proxqp dense called directly (a second, independent reference; test dependency)."""

    name = "proxsuite"

    def __init__(self, eps_abs: float = 1e-11, max_iter: int = 10_000, **settings: Any) -> None:
        from proxsuite import proxqp

        self._proxqp = proxqp
        self.settings: dict[str, Any] = {
            "eps_abs": eps_abs,
            "eps_rel": 0.0,
            "max_iter": max_iter,
            **settings,
        }

    def solve(self, qp: VelocityQP, warm_start: FloatArray | None = None) -> SolveResult:
        t0 = time.perf_counter()
        _check_finite(qp)
        n, m, p = qp.n, qp.J.shape[0], qp.A.shape[0]
        if np.any(qp.lower > qp.upper):
            raise InfeasibleQPError(
                "crossed bounds",
                problem=qp,
                result=result_from_point(
                    qp,
                    np.zeros(n),
                    status="infeasible",
                    iterations=0,
                    solve_time=0.0,
                    solver=self.name,
                ),
            )
        proxqp = self._proxqp
        res = proxqp.dense.solve(
            qp.H,
            qp.linear,
            qp.J if m else None,
            qp.xdot if m else None,
            qp.A if p else None,
            np.full(p, -1e30) if p else None,
            qp.b if p else None,
            l_box=qp.lower,
            u_box=qp.upper,
            **self.settings,
        )
        elapsed = time.perf_counter() - t0
        status = res.info.status
        x = np.asarray(res.x, dtype=np.float64)
        if status == proxqp.PROXQP_SOLVED and np.all(np.isfinite(x)):
            z = np.asarray(res.z, dtype=np.float64)  # rows of A first, then the box
            return result_from_point(
                qp,
                x,
                status="ok",
                iterations=int(res.info.iter),
                solve_time=elapsed,
                solver=self.name,
                multipliers=_mu_from_signed(z[p:], z[:p]),
                eq_multipliers=np.asarray(res.y, dtype=np.float64),
            )
        partial = result_from_point(
            qp,
            np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0),
            status="infeasible" if status == proxqp.PROXQP_PRIMAL_INFEASIBLE else "failed",
            iterations=int(res.info.iter),
            solve_time=elapsed,
            solver=self.name,
        )
        if status == proxqp.PROXQP_PRIMAL_INFEASIBLE:
            raise InfeasibleQPError("QP infeasible (proxsuite)", problem=qp, result=partial)
        raise SolverError(f"proxsuite failed: status {status}", problem=qp, result=partial)
