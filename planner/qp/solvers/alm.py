"""PHR augmented Lagrangian (the paper's eq. 25) for the velocity QP (21).

All constraints are stacked into one matrix, in the log's active-set order after the equality rows:

    C = [J; −I; I; A],   d = [ẋ; −lower; upper; b],   rows 0..m−1 equalities, the rest g ≤ 0,

so that g(q̇) = C q̇ − d. With y = (λ, μ) and `low` = −∞ for equality rows, 0 otherwise, the PHR
function of eq. (25) is, up to a constant,

    L_ρ(q̇; y) = ½ q̇ᵀHq̇ + fᵀq̇ + (1/2ρ) Σ_c [max(y_c + ρ g_c(q̇), low_c)² − y_c²]

(for equality rows this is exactly λᵀ(Jq̇−ẋ) + ρ/2‖Jq̇−ẋ‖², for the others ρ/2‖max(g + μ/ρ, 0)‖²
minus a constant). Its gradient is ∇L = Hq̇ + f + Cᵀ max(y + ρ g(q̇), low).

Outer loop (multiplier method): minimise L_ρ(·; y), then y ← max(y + ρ g(q̇), low), i.e.
λ ← λ + ρ(Jq̇ − ẋ), μ ← max(0, μ + ρ g(q̇)). Progress measure V = ‖y⁺ − y‖∞ / ρ (zero iff q̇ is
feasible and complementary with y); ρ ← γρ when viol fails to drop by the factor τ.

Inner minimisation, two options:

* ``inner="newton"`` (default): L_ρ is piecewise quadratic; on the set S of rows with
  y + ρg > low it equals a quadratic with Hessian K_S = H + ρ C_Sᵀ C_S. The semismooth Newton step
  q̇ ← q̇ − K_S⁻¹ ∇L lands on the exact minimiser of that piece; when the new point has the same S
  it is the exact minimiser of L_ρ (finite convergence). K_S⁻¹ is cached and reused as long as S and
  ρ do not change, so a typical outer iteration costs one 5×5 mat-vec. A step that would cycle
  (more than `newton_max` steps without settling) is damped by an exact line search.
* ``inner="lbfgs"`` (as in the paper): L-BFGS with the exact line search of the piecewise
  quadratic, stopped on ‖∇L‖∞.

Warm start (the paper initialises from the previous cycle): the solver object keeps the last
multipliers and ρ and, when the caller gives no `warm_start`, the last q̇.

The returned q̇ is clipped into [lower, upper] (it is at most `tol` outside after convergence): the
bounds Ω± are the safety limits, the command must lie inside them exactly.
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
from scipy.optimize import nnls

from planner.errors import InfeasibleQPError, SolverError
from planner.jit import njit
from planner.qp.problem import VelocityQP
from planner.qp.solvers.base import FloatArray, SolveResult, Status
from planner.qp.solvers.residuals import ACTIVE_TOL, point_residuals

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_INF = math.inf
_BIG = 1e20  # stands in for an infinite bound (row then never active)


class _Problem:
    """The stacked data of one QP (built once per solve)."""

    __slots__ = ("C", "CT", "H", "L", "d", "f", "low", "m", "n", "p", "qp", "row_norm")

    def __init__(
        self,
        qp: VelocityQP,
        C: FloatArray,
        d: FloatArray,
        f: FloatArray,
        low: FloatArray,
        m: int,
        n: int,
        p: int,
    ) -> None:
        self.qp = qp
        self.H = qp.H
        self.C = C
        self.CT = C.T
        self.d = d
        self.f = f
        self.low = low
        self.m = m
        self.n = n
        self.p = p
        self.L: FloatArray | None = None  # Cholesky factor of J Jᵀ when the task rows are scaled
        self.row_norm: FloatArray | None = None  # norms of the rows of A when scaled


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

    def _stack(self, qp: VelocityQP) -> _Problem:
        H, J, A = qp.H, qp.J, qp.A
        n = H.shape[0]
        m = J.shape[0]
        p = A.shape[0]
        if (
            H.shape != (n, n)
            or J.shape[1:] != (n,)
            or A.shape[1:] != (n,)
            or qp.xdot.shape != (m,)
            or qp.b.shape != (p,)
            or qp.lower.shape != (n,)
            or qp.upper.shape != (n,)
            or (qp.f is not None and qp.f.shape != (n,))
        ):
            raise SolverError("QP data have inconsistent shapes", problem=qp)
        eyes = self._eye.get(n)
        if eyes is None:
            eyes = (-np.eye(n), np.eye(n))
            self._eye[n] = eyes
        low = self._low.get((m, n, p))
        if low is None:
            low = np.zeros(m + 2 * n + p)
            low[:m] = -_INF
            self._low[(m, n, p)] = low
        C = np.concatenate((J, eyes[0], eyes[1], A))
        d = np.concatenate((qp.xdot, -qp.lower, qp.upper, qp.b))
        f = np.zeros(n) if qp.f is None else qp.f
        # one reduction checks every number at once; the slow path says which one is bad
        if not math.isfinite(float(H.sum()) + float(C.sum()) + float(f.sum()) + float(d.sum())):
            d = self._check_finite(qp, H, C, f, d, m, n)
        P = _Problem(qp, C, d, f, low, m, n, p)
        if self.scale:
            self._scale_rows(P)
        return P

    @staticmethod
    def _scale_rows(P: _Problem) -> None:
        """Replace J q̇ = ẋ by the equivalent L⁻¹J q̇ = L⁻¹ẋ with J Jᵀ = L Lᵀ (orthonormal rows),
        and each row of A by its unit-norm multiple. Same feasible set and optimum; the ALM's
        dual is then well conditioned even for a near-singular J (without this, the PHR
        iteration contracts by 1/(1 + ρσ_min²/‖H‖) along the weak task direction and stalls)."""
        C, d, m, n = P.C, P.d, P.m, P.n
        if m:
            Jr = C[:m]
            L, info = _potrf(Jr @ Jr.T, lower=1)
            if info == 0:
                sol, info = _trtrs(L, np.concatenate((Jr, d[:m, None]), axis=1), lower=1)
                if info == 0 and math.isfinite(float(sol.sum())):
                    C[:m] = sol[:, :n]
                    d[:m] = sol[:, n]
                    P.L = L
        if P.p:
            k = m + 2 * n
            Ar = C[k:]
            nrm = np.sqrt(np.einsum("ij,ij->i", Ar, Ar))
            if float(nrm.min()) > 0.0:
                C[k:] = Ar / nrm[:, None]
                d[k:] = d[k:] / nrm
                P.row_norm = nrm

    @staticmethod
    def _check_finite(
        qp: VelocityQP, H: FloatArray, C: FloatArray, f: FloatArray, d: FloatArray, m: int, n: int
    ) -> FloatArray:
        for name, arr in (("H", H), ("J or A", C), ("f", f)):
            if not np.all(np.isfinite(arr)):
                raise SolverError(f"QP data '{name}' contain NaN or inf", problem=qp)
        if np.any(np.isnan(d)):
            raise SolverError("QP data 'xdot', 'lower', 'upper' or 'b' contain NaN", problem=qp)
        if np.any(np.isinf(d[:m])):
            raise SolverError("QP data 'xdot' contain inf", problem=qp)
        if np.any(d == -_INF):
            raise InfeasibleQPError(
                "a bound or row of b is −inf on its feasible side (lower = +inf, upper = −inf "
                "or b = −inf): no feasible point",
                problem=qp,
                result=_fallback_result(qp, "infeasible"),
            )
        if np.all(np.isfinite(d)) and not math.isfinite(float(np.abs(d).sum())):
            return d  # finite but huge numbers overflowed the sum: nothing to fix
        return np.where(d == _INF, _BIG, d)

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
                result=_fallback_result(qp, "failed"),
            ) from None
        return self._finish(P, x, y, rho, outer, inner, status, viol, lower, upper, t0)

    def _crossed(self, qp: VelocityQP, P: _Problem) -> tuple[FloatArray, FloatArray]:
        """Bounds with lower > upper: within 1e-12 they pin the joint at the midpoint (rounding);
        beyond that the QP is infeasible."""
        lower, upper = qp.lower, qp.upper
        gap = lower - upper
        if np.max(gap) > 1e-12:
            j = int(np.argmax(gap))
            raise InfeasibleQPError(
                f"crossed bounds at joint {j}: lower {lower[j]:.6g} > upper {upper[j]:.6g}",
                problem=qp,
                result=_fallback_result(qp, "infeasible"),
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
        self, P: _Problem, x: FloatArray, y: FloatArray, rho: float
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
                step = _exact_step(P, x, -dx, y, rho, r)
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
        self, P: _Problem, x: FloatArray, y: FloatArray, rho: float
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
                step = _exact_step(P, x, q, y, rho, r)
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
        P: _Problem,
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
                "ALM produced a non-finite point", problem=qp, result=_fallback_result(qp, "failed")
            )
        if status == "ok":
            x = np.minimum(np.maximum(x, lower), upper)
            x_alm = x
            if self.polish:
                x = _polish(P, x, y, lower, upper)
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


def _polish(
    P: _Problem, x: FloatArray, y: FloatArray, lower: FloatArray, upper: FloatArray
) -> FloatArray:
    """Exact KKT solves on the active set the ALM found (equalities plus the inequalities with a
    positive multiplier or no slack), refined by a few primal active-set steps (add the most
    violated row, drop the most negative multiplier). The ALM stops at a residual of `tol`,
    which on a degenerate point (more active constraints than free joints, multipliers ~1e4)
    leaves the kinetic energy a few 1e-6 off, relatively; the polished point is kept only when
    it is feasible to `_POLISH_FEAS` with right-signed multipliers, so a wrong set never makes it
    worse."""
    m, n = P.m, P.n
    C, d = P.C, P.d
    slack = d[m:] - C[m:] @ x
    take = (y[m:] > 1e-12) | (slack <= 1e-9)
    # a pinned joint (lower = upper) is one equality: keep its upper row only, sign-free
    pinned = np.flatnonzero(lower >= upper)
    take[pinned] = False
    take[n + pinned] = True
    sign_free = np.zeros(take.size, dtype=bool)
    sign_free[n + pinned] = True
    # which rows define the point when more are tight than it has freedoms (a degenerate vertex:
    # the KKT matrix of all of them is singular): equalities, then pinned joints and rows the
    # steps below add, then the others by decreasing ALM multiplier
    priority = y[m:].copy()
    priority[sign_free] = np.inf
    for _ in range(_POLISH_STEPS):
        tight = np.flatnonzero(take)
        tight = tight[np.argsort(-priority[tight], kind="stable")]
        keep = independent_rows(C, np.concatenate((np.arange(m), m + tight)), _RANK_TOL)
        if not keep[:m].all():
            return x  # the task rows themselves are dependent: leave the ALM's point
        ineq = tight[keep[m:]]
        rows = np.concatenate((np.arange(m), m + ineq))
        Ca = C[rows]
        k = rows.size
        K = np.zeros((n + k, n + k))
        K[:n, :n] = P.H
        K[:n, n:] = Ca.T
        K[n:, :n] = Ca
        rhs = np.concatenate((-P.f, d[rows]))
        try:
            sol = np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:  # dependent active rows: the minimum-norm multipliers
            try:
                sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
            except np.linalg.LinAlgError:
                return x
        xp = sol[:n]
        if not np.all(np.isfinite(xp)):
            return x
        viol = C @ xp - d
        if m and float(np.abs(viol[:m]).max()) > _POLISH_FEAS:
            return x
        worst = int(np.argmax(viol[m:])) if viol.size > m else -1
        if worst >= 0 and viol[m + worst] > _POLISH_FEAS:  # infeasible: add the most violated
            if priority[worst] == np.inf:
                return x  # it was already given first place: no vertex of this set works
            take[worst] = True
            priority[worst] = np.inf  # (a tight row the rank test left out comes first now)
            continue
        mult = np.where(sign_free[ineq], 0.0, sol[n + m :])
        if mult.size and float(mult.min()) < -1e-9:  # feasible; optimal?
            if tight.size > ineq.size and _degenerate_vertex_is_optimal(
                P, np.asarray(xp, dtype=np.float64), viol, sign_free
            ):
                # the rank test left tight rows out: their multipliers, not these, certify it
                return np.minimum(np.maximum(xp, lower), upper)
            take[ineq[int(np.argmin(mult))]] = False  # not optimal: drop one
            continue
        return np.minimum(np.maximum(xp, lower), upper)
    return x


_POLISH_STEPS = 6
"""KKT solves the polish may take (each adds or drops one constraint)."""


def _degenerate_vertex_is_optimal(
    P: _Problem, x: FloatArray, viol: FloatArray, sign_free: BoolArray
) -> bool:
    """At a point where more rows are tight than it has freedoms the KKT multipliers are not
    unique: x is optimal when some right-signed combination of *all* tight rows cancels the
    gradient, H x + f + C_eqᵀ λ + C_tightᵀ μ = 0 with μ ≥ 0 (sign-free for a pinned joint),
    found by non-negative least squares (a rare, degenerate case)."""
    m = P.m
    C = P.C
    tight = np.flatnonzero(viol[m:] >= -_POLISH_FEAS)
    free = np.concatenate((np.arange(m), m + tight[sign_free[tight]]))
    signed = m + tight[~sign_free[tight]]
    B = np.concatenate((C[free].T, -C[free].T, C[signed].T), axis=1)
    g = P.H @ x + P.f
    _, rnorm = nnls(B, -g)
    return bool(rnorm <= 1e-9 * max(1.0, float(np.abs(g).max())))


_POLISH_FEAS = 1e-10
"""Violation (rad/s, m/s) up to which a polished point counts as feasible: the KKT matrix of a
degenerate vertex has a condition number up to ~1e7, so its exact solve is this far off; the
point is clipped into the bounds afterwards, and the ALM's own tolerance is coarser."""

_RANK_TOL = 1e-9
"""A tight row whose part outside the span of the rows kept before it is shorter than this
(relative to its length) adds nothing to the vertex and is left out of the KKT solve."""


@njit
def independent_rows(C: FloatArray, rows: IntArray, tol: float) -> BoolArray:
    """Which of C[rows] (in order) to keep so the kept rows are linearly independent: a row is
    kept when its component orthogonal to the kept ones exceeds tol × its norm (Gram–Schmidt,
    orthogonalised twice)."""
    n = C.shape[1]
    Q = np.zeros((n, n))
    kept = 0
    keep = np.zeros(rows.shape[0], dtype=np.bool_)
    v = np.empty(n)
    for i in range(rows.shape[0]):
        if kept == n:
            break
        norm0 = 0.0
        for c in range(n):
            v[c] = C[rows[i], c]
            norm0 += v[c] * v[c]
        norm0 = math.sqrt(norm0)
        if norm0 == 0.0:
            continue
        for _ in range(2):
            for j in range(kept):
                dot = 0.0
                for c in range(n):
                    dot += Q[j, c] * v[c]
                for c in range(n):
                    v[c] -= dot * Q[j, c]
        norm1 = 0.0
        for c in range(n):
            norm1 += v[c] * v[c]
        norm1 = math.sqrt(norm1)
        if norm1 > tol * norm0:
            for c in range(n):
                Q[kept, c] = v[c] / norm1
            kept += 1
            keep[i] = True
    return keep


def _exact_step(
    P: _Problem, x: FloatArray, dx: FloatArray, y: FloatArray, rho: float, r: FloatArray
) -> float:
    """argmin_{s ≥ 0} L_ρ(x + s·dx; y), exactly: φ'(s) is piecewise linear and nondecreasing,
    φ'(s) = a0 + a1 s + Σ_c cd_c max(α_c + β_c s, low_c)."""
    H, C, low = P.H, P.C, P.low
    Hdx = H @ dx
    a0 = float(dx @ (H @ x + P.f))
    a1 = float(dx @ Hdx)
    cd = C @ dx
    alpha = y + rho * r
    beta = rho * cd
    ineq = (low == 0.0) & (beta != 0.0)
    bps = -alpha[ineq] / beta[ineq]
    pts = np.unique(np.concatenate(([0.0], bps[bps > 0.0])))
    pts = np.append(pts, pts[-1] + 1.0)
    vals = a0 + a1 * pts + np.maximum(alpha + np.outer(pts, beta), low) @ cd
    if vals[0] >= 0.0:
        return 0.0
    pos = np.flatnonzero(vals >= 0.0)
    j = int(pos[0]) if pos.size else len(pts) - 1
    s0, s1, v0, v1 = float(pts[j - 1]), float(pts[j]), float(vals[j - 1]), float(vals[j])
    if v1 <= v0:  # flat (only if H is singular along dx and no row changes): take the end
        return s1
    return s0 - v0 * (s1 - s0) / (v1 - v0)


def _fallback_result(qp: VelocityQP, status: Status) -> SolveResult:
    """A finite partial result when no iterate exists: 0 clipped into the bounds."""
    lo = np.minimum(qp.lower, qp.upper)
    hi = np.maximum(qp.lower, qp.upper)
    dq = np.nan_to_num(np.clip(np.zeros(qp.n), lo, hi), nan=0.0, posinf=0.0, neginf=0.0)
    inf = float("inf")
    return SolveResult(
        dq=dq,
        status=status,
        iterations=0,
        residual=inf,
        eq_residual=inf,
        bound_violation=inf,
        ineq_violation=inf,
        solve_time=0.0,
    )


def alm_lbfgs(**settings: Any) -> ALMSolver:
    settings.setdefault("inner", "lbfgs")
    return ALMSolver(**settings)
