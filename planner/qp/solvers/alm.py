"""PHR augmented Lagrangian (the paper's eq. 25) for the velocity QP (21): `ALMSolver`.

Input: a `VelocityQP` (H, f, task J q̇ = ẋ, bounds lower ≤ q̇ ≤ upper, rows A q̇ ≤ b), stacked as
C q̇ ≤ d (alm_stack.py). Output: a `SolveResult` whose q̇ lies inside [lower, upper] exactly (the
bounds Ω± are the safety limits), status ok / infeasible / failed; a failure raises
SolverError / InfeasibleQPError carrying the problem and a finite partial result. Inner
minimisation: exact semismooth Newton (default) or the paper's L-BFGS; warm-started from the
previous cycle. Derivation and design: docs/qp.md.
"""

from __future__ import annotations

import math
import time
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs
from scipy.linalg.lapack import dtrtrs as _trtrs

from planner.errors import InfeasibleQPError, SolverError
from planner.qp.problem import VelocityQP
from planner.qp.solvers.alm_kkt import exact_step, polish
from planner.qp.solvers.alm_stack import StackedQP, fallback_result, stack_qp
from planner.qp.solvers.base import FloatArray, SolveResult, Status
from planner.qp.solvers.residuals import ACTIVE_TOL, point_residuals

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_INF = math.inf
_BIG = 1e20  # stands in for an infinite bound (row then never active)


class ALMSolver:
    """PHR-ALM, eq. (25). Settings (all keyword):

    inner        "newton" (exact semismooth Newton / active set) or "lbfgs" (the paper's)
    tol          termination on V = ‖y⁺ − y‖∞/ρ (primal feasibility and complementarity)
    dual_tol     termination on ‖∇L‖∞ for the L-BFGS inner loop
    rho0         initial penalty (the paper: 1)
    rho_growth   γ, factor applied to ρ when progress stalls
    rho_tau      τ, stall = viol > τ·viol_previous
    rho_max      normal cap on ρ
    rho_stall_max  when viol stalls at rho_max, ρ keeps growing up to this; stalling there ends
                 the solve: infeasible (viol > infeasible_tol) or failed
    warm         keep multipliers, ρ and q̇ between calls
    max_outer    outer iterations before giving up (SolverError)
    newton_max   pieces visited in one inner loop before damped steps may stop on ‖∇L‖∞
    max_inner    total inner iterations before giving up (SolverError)
    lbfgs_memory, lbfgs_max_iter
    infeasible_tol  viol at the ρ cap above which the QP is declared infeasible (else SolverError)
    scale        orthonormalise the task rows and normalise the rows of A (equivalent QP)
    polish       finish with exact KKT solves on the active set found (kept only when the point
                 is feasible to `_POLISH_FEAS` and certified optimal by its multipliers)
    """

    def __init__(
        self,
        *,
        inner: Literal["newton", "lbfgs"] = "newton",
        tol: float = 1e-10,
        dual_tol: float = 1e-9,
        rho0: float = 1.0,
        rho_growth: float = 100.0,
        rho_tau: float = 1e-3,
        rho_max: float = 1e8,
        warm: bool = True,
        max_outer: int = 100,
        newton_max: int = 10,
        max_inner: int = 500,
        lbfgs_memory: int = 8,
        lbfgs_max_iter: int = 200,
        infeasible_tol: float = 1e-7,
        scale: bool = True,
        rho_stall_max: float = 1e12,
        polish: bool = True,
    ) -> None:
        if inner not in ("newton", "lbfgs"):
            raise ValueError(f"inner must be 'newton' or 'lbfgs', not {inner!r}")
        self.inner = inner
        self.name = "alm" if inner == "newton" else "alm-lbfgs"
        self.tol = tol
        self.dual_tol = dual_tol
        self.rho0 = rho0
        self.rho_growth = rho_growth
        self.rho_tau = rho_tau
        self.rho_max = rho_max
        self.warm = warm
        self.max_outer = max_outer
        self.newton_max = newton_max
        self.max_inner = max_inner
        self.lbfgs_memory = lbfgs_memory
        self.lbfgs_max_iter = lbfgs_max_iter
        self.infeasible_tol = infeasible_tol
        self.scale = scale
        self.rho_stall_max = max(rho_stall_max, rho_max)
        self.polish = polish
        self._eye: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._low: dict[tuple[int, int, int], FloatArray] = {}
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the warm-start state (next solve starts cold: y = 0, ρ = rho0)."""
        self._shape: tuple[int, int, int] | None = None
        self._y: FloatArray | None = None
        self._x: FloatArray | None = None
        self._rho = self.rho0

    def _initial_multipliers(self, m: int, n: int, p: int) -> tuple[FloatArray, float]:
        k = m + 2 * n + p
        if not self.warm or self._shape is None or self._y is None:
            return np.zeros(k), self.rho0
        m0, n0, p0 = self._shape
        if (m0, n0, p0) == (m, n, p):
            return self._y, self._rho
        if n0 != n:
            return np.zeros(k), self.rho0
        # rows of A (collision dampers) or the task come and go: keep what still matches
        y = np.zeros(k)
        if m0 == m:
            y[:m] = self._y[:m]
        y[m : m + 2 * n] = self._y[m0 : m0 + 2 * n]
        return y, self._rho

    # ------------------------------------------------------------------ set-up

    def _stack(self, qp: VelocityQP) -> StackedQP:
        return stack_qp(qp, scale=self.scale, eyes_cache=self._eye, low_cache=self._low)

    # ------------------------------------------------------------------ solve

    def solve(self, qp: VelocityQP, warm_start: FloatArray | None = None) -> SolveResult:
        t0 = time.perf_counter()
        P = self._stack(qp)
        n, m, p = P.n, P.m, P.p
        lower, upper = qp.lower, qp.upper
        if (lower > upper).any():
            lower, upper = self._crossed(qp, P)
        y, rho = self._initial_multipliers(m, n, p)
        if warm_start is not None:
            x = np.asarray(warm_start, dtype=np.float64)
            if x.shape != (n,) or not math.isfinite(float(x.sum())):
                x = np.zeros(n)
        elif self.warm and self._x is not None and self._x.shape == (n,):
            x = self._x
        else:
            x = np.zeros(n)
        try:
            if self.inner == "newton":
                x, y, rho, outer, inner, status, viol = self._run_newton(P, x, y, rho)
            else:
                x, y, rho, outer, inner, status, viol = self._run_lbfgs(P, x, y, rho)
        except np.linalg.LinAlgError as exc:
            self.reset()
            raise SolverError(
                f"ALM inner system singular ({exc}); is H positive definite?",
                problem=qp,
                result=fallback_result(qp, "failed"),
            ) from None
        return self._finish(P, x, y, rho, outer, inner, status, viol, lower, upper, t0)

    def _crossed(self, qp: VelocityQP, P: StackedQP) -> tuple[FloatArray, FloatArray]:
        """Bounds with lower > upper: within 1e-12 they pin the joint at the midpoint (rounding);
        beyond that the QP is infeasible."""
        lower, upper = qp.lower, qp.upper
        gap = lower - upper
        if np.max(gap) > 1e-12:
            j = int(np.argmax(gap))
            raise InfeasibleQPError(
                f"crossed bounds at joint {j}: lower {lower[j]:.6g} > upper {upper[j]:.6g}",
                problem=qp,
                result=fallback_result(qp, "infeasible"),
            )
        mid = 0.5 * (lower + upper)
        crossed = gap > 0
        lower = np.where(crossed, mid, lower)
        upper = np.where(crossed, mid, upper)
        n, m = P.n, P.m
        P.d = P.d.copy()
        P.d[m : m + n] = -lower
        P.d[m + n : m + 2 * n] = upper
        return lower, upper

    def _raise_rho(
        self, rho: float, stall: int, viol: float, viol_prev: float
    ) -> tuple[float, int, Status | None]:
        """Progress stalled (viol > τ·viol_prev): grow ρ. At rho_max a real stall
        (viol > 0.9·viol_prev) pushes ρ on up to rho_stall_max (degenerate vertices with many
        active rows need it); three real stalls there end the solve: infeasible if
        viol > infeasible_tol, else failed."""
        if rho < self.rho_max:
            return min(rho * self.rho_growth, self.rho_max), stall, None
        if viol <= 0.9 * viol_prev:
            return rho, stall, None
        if rho < self.rho_stall_max:
            return min(rho * self.rho_growth, self.rho_stall_max), 0, None
        stall += 1
        if stall >= 3:
            return rho, stall, "infeasible" if viol > self.infeasible_tol else "failed"
        return rho, stall, None

    # -- exact inner: semismooth Newton on the piecewise quadratic L_ρ

    def _run_newton(
        self, P: StackedQP, x: FloatArray, y: FloatArray, rho: float
    ) -> tuple[FloatArray, FloatArray, float, int, int, Status, float]:
        H, C, CT, d, f, low = P.H, P.C, P.CT, P.d, P.f, P.low
        tol, tau = self.tol, self.rho_tau
        maximum = np.maximum
        r = C @ x - d
        Kkey: bytes | None = None
        Krho = -1.0
        L = H  # Cholesky factor of K_S (upper, LAPACK layout); set on first build
        xkey: bytes | None = None  # active set of the step that produced x
        fresh = False  # x is the exact minimiser of piece xkey for the current (y, ρ)
        seen: set[bytes] = set()  # pieces visited in this inner loop (cycle detection)
        damped = False
        outer = inner = stall = 0
        viol_prev = _INF
        viol = _INF
        status: Status = "failed"
        while outer < self.max_outer:
            t = y + rho * r
            act = t > low
            akey = act.tobytes()
            yt = maximum(t, low)
            if fresh and (akey == xkey or xkey is None):
                # x minimises L_ρ(·; y): multiplier update λ += ρ(Jq̇−ẋ), μ = max(0, μ + ρg)
                viol = float(np.abs(yt - y).max()) / rho
                y = yt
                outer += 1
                fresh = damped = False
                seen.clear()
                if tol >= viol:
                    status = "ok"
                    break
                if tau * viol_prev < viol:
                    rho, stall, verdict = self._raise_rho(rho, stall, viol, viol_prev)
                    if verdict is not None:
                        status = verdict
                        break
                viol_prev = viol
                continue
            if akey != Kkey or rho != Krho:
                Ca = C[act]
                L, info = _potrf(H + rho * (Ca.T @ Ca))
                if info:
                    raise np.linalg.LinAlgError(f"K not positive definite (potrf info {info})")
                Kkey = akey
                Krho = rho
            dx = _potrs(L, H @ x + f + CT @ yt)[0]
            inner += 1
            if not damped and akey in seen:
                damped = True  # undamped Newton revisits a piece: globalise by line search
            seen.add(akey)
            xkey = akey
            if damped:
                step = exact_step(P, x, -dx, y, rho, r)
                fresh = abs(step - 1.0) <= 1e-6
                move = dx if fresh else step * dx
                x_new = x - move
                if not fresh and float(np.abs(move).max()) <= 1e-14 * (
                    1.0 + float(np.abs(x).max())
                ):
                    # the step no longer moves x (rounding level): x is stationary for L_ρ
                    fresh = True
                    xkey = None  # the next pass accepts whatever piece x is on
                x = x_new
                r = C @ x - d
            else:
                x = x - dx
                fresh = True
                r = C @ x - d
            if inner > self.max_inner:
                break
        return x, y, rho, outer, inner, status, viol

    # -- the paper's inner: L-BFGS

    def _run_lbfgs(
        self, P: StackedQP, x: FloatArray, y: FloatArray, rho: float
    ) -> tuple[FloatArray, FloatArray, float, int, int, Status, float]:
        H, C, CT, d, f, low = P.H, P.C, P.CT, P.d, P.f, P.low
        tol, tau = self.tol, self.rho_tau
        mem = self.lbfgs_memory
        outer = inner = stall = 0
        viol_prev = _INF
        viol = _INF
        status: Status = "failed"
        r = C @ x - d
        while outer < self.max_outer:
            g = H @ x + f + CT @ np.maximum(y + rho * r, low)
            # tolerance of the inner minimisation: loose early, dual_tol at the end
            gtol = max(self.dual_tol, min(1e-3, 0.1 * viol_prev))
            S: list[FloatArray] = []
            Y: list[FloatArray] = []
            R: list[float] = []
            for _ in range(self.lbfgs_max_iter):
                if float(np.abs(g).max()) <= gtol:
                    break
                q = -g
                alphas = []
                for s_i, y_i, r_i in zip(reversed(S), reversed(Y), reversed(R), strict=True):
                    a_i = r_i * float(s_i @ q)
                    alphas.append(a_i)
                    q = q - a_i * y_i
                if S:
                    q = q * (float(S[-1] @ Y[-1]) / float(Y[-1] @ Y[-1]))
                for s_i, y_i, r_i, a_i in zip(S, Y, R, reversed(alphas), strict=True):
                    q = q + (a_i - r_i * float(y_i @ q)) * s_i
                if float(q @ g) >= 0.0:  # not a descent direction: restart on −g
                    S.clear()
                    Y.clear()
                    R.clear()
                    q = -g
                step = exact_step(P, x, q, y, rho, r)
                inner += 1
                if step <= 0.0:
                    break
                s_new = step * q
                x = x + s_new
                r = C @ x - d
                g_new = H @ x + f + CT @ np.maximum(y + rho * r, low)
                y_new = g_new - g
                sy = float(s_new @ y_new)
                if sy > 1e-300:
                    S.append(s_new)
                    Y.append(y_new)
                    R.append(1.0 / sy)
                    if len(S) > mem:
                        del S[0], Y[0], R[0]
                g = g_new
            t = y + rho * r
            yt = np.maximum(t, low)
            viol = float(np.abs(yt - y).max()) / rho
            y = yt
            outer += 1
            if tol >= viol and gtol <= self.dual_tol:
                status = "ok"
                break
            if tau * viol_prev < viol:
                rho, stall, verdict = self._raise_rho(rho, stall, viol, viol_prev)
                if verdict is not None:
                    status = verdict
                    break
            viol_prev = viol
        return x, y, rho, outer, inner, status, viol

    # ------------------------------------------------------------------ result

    def _finish(
        self,
        P: StackedQP,
        x: FloatArray,
        y: FloatArray,
        rho: float,
        outer: int,
        inner: int,
        status: Status,
        viol: float,
        lower: FloatArray,
        upper: FloatArray,
        t0: float,
    ) -> SolveResult:
        qp, m, n, p = P.qp, P.m, P.n, P.p
        if not math.isfinite(float(x.sum())):
            self.reset()
            raise SolverError(
                "ALM produced a non-finite point", problem=qp, result=fallback_result(qp, "failed")
            )
        if status == "ok":
            x = np.minimum(np.maximum(x, lower), upper)
            x_alm = x
            if self.polish:
                x = polish(P, x, y, lower, upper)
        eq, bnd, ineq, active_idx = point_residuals(
            x, qp.lower, qp.upper, qp.J, qp.xdot, qp.A, qp.b, ACTIVE_TOL
        )
        active = active_idx.tolist()
        mu = y[m:]
        lam = y[:m]
        if P.row_norm is not None:
            mu = mu.copy()
            mu[2 * n :] /= P.row_norm
        if P.L is not None:
            lam = _trtrs(P.L, lam, lower=1, trans=1)[0]
        dual = float(np.abs(P.H @ x + P.f + P.CT @ y).max())
        res = SolveResult(
            dq=x,
            status=status,
            iterations=outer,
            residual=max(eq, bnd, ineq),
            eq_residual=eq,
            bound_violation=bnd,
            ineq_violation=ineq,
            solve_time=time.perf_counter() - t0,
            active=active,
            multipliers=mu,
            eq_multipliers=lam,
            inner_iterations=inner,
            solver=self.name,
            dual_residual=dual,
        )
        if status == "ok":
            if self.warm:
                self._shape = (m, n, p)
                self._y = y
                self._rho = rho
                self._x = x_alm  # the ALM's own iterate warm-starts the next cycle
            return res
        self.reset()  # diverged multipliers must not seed the next cycle
        if status == "infeasible":
            raise InfeasibleQPError(
                f"QP infeasible: ALM residual stalls at {viol:.3g} with ρ at its cap {rho:.3g} "
                f"(eq {eq:.3g}, bounds {bnd:.3g}, rows {ineq:.3g})",
                problem=qp,
                result=res,
            )
        raise SolverError(
            f"ALM did not converge in {outer} outer / {inner} inner iterations "
            f"(viol = {viol:.3g}, tol {self.tol:.3g})",
            problem=qp,
            result=res,
        )


def alm_lbfgs(**settings: Any) -> ALMSolver:
    settings.setdefault("inner", "lbfgs")
    return ALMSolver(**settings)
