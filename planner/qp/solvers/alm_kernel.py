"""`ALMSolver.solve` (inner = "newton") compiled: the same PHR-ALM on the same stacked QP, with
the same iteration logic, stopping rules, ρ schedule, warm start and polish (alm.py, alm_kkt.py,
alm_stack.py), for the compiled `ke-alm` cycle (planner/planners/ke_alm_kernel.py).

`alm_solve` works on the data of a `VelocityQP` given as arrays and on the solver's warm-start
memory given as arrays; it writes the memory the Python solver would keep after the solve into
its own outputs (the caller commits it), so a solve it does not cover leaves the solver as it
was. The cases it leaves to the Python solver (`ALM_UNCOVERED`): bounds crossed by more than
1e-12, a K that is not positive definite, a polish whose KKT matrix is singular or whose
optimality needs the non-negative least squares certificate, a point that is not finite. The
Python solver stays the reference (tests/solvers/test_alm_kernel.py holds this one to it); the
two differ by rounding (own loops here, BLAS/LAPACK there).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit
from planner.qp.solvers.alm_kernel_parts import (
    KEEP,
    POLISH_UNCOVERED,
    cho_solve,
    cholesky,
    exact_step,
    polish_point,
    residual,
)
from planner.qp.solvers.residuals import ACTIVE_TOL, point_residuals

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

ALM_OK = 0
ALM_INFEASIBLE = 1
"""`InfeasibleQPError` of the Python solver (a stall at the ρ cap above infeasible_tol)."""
ALM_FAILED = 2
"""`SolverError` with the iterate as its result (no convergence); the point is in x."""
ALM_UNCOVERED = 3
"""A case this kernel leaves to the Python solver (module docstring); nothing to commit."""


def settings_tuple(solver: object) -> tuple[float, ...]:
    """The settings `alm_solve` reads, from an `ALMSolver` (read per run: they do not change
    within one)."""
    s: object = solver
    return (
        float(s.tol),  # type: ignore[attr-defined]
        float(s.rho0),  # type: ignore[attr-defined]
        float(s.rho_growth),  # type: ignore[attr-defined]
        float(s.rho_tau),  # type: ignore[attr-defined]
        float(s.rho_max),  # type: ignore[attr-defined]
        float(s.rho_stall_max),  # type: ignore[attr-defined]
        float(s.infeasible_tol),  # type: ignore[attr-defined]
        float(s.max_outer),  # type: ignore[attr-defined]
        float(s.max_inner),  # type: ignore[attr-defined]
        float(bool(s.scale)),  # type: ignore[attr-defined]
        float(bool(s.polish)),  # type: ignore[attr-defined]
        float(bool(s.warm)),  # type: ignore[attr-defined]
    )


@njit
def _stack(
    J: FloatArray,
    xdot: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    A: FloatArray,
    b: FloatArray,
    scale: bool,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """`stack_qp` (with `scale_rows`): C = [J; −I; I; A], d = [ẋ; −lower; upper; b], low."""
    m, n = J.shape
    p = A.shape[0]
    k = m + 2 * n + p
    C = np.zeros((k, n))
    d = np.empty(k)
    low = np.zeros(k)
    for r in range(m):
        low[r] = -np.inf
        d[r] = xdot[r]
        for c in range(n):
            C[r, c] = J[r, c]
    for i in range(n):
        C[m + i, i] = -1.0
        C[m + n + i, i] = 1.0
        d[m + i] = -lower[i]
        d[m + n + i] = upper[i]
    for r in range(p):
        d[m + 2 * n + r] = b[r]
        for c in range(n):
            C[m + 2 * n + r, c] = A[r, c]
    if not scale:
        return C, d, low
    if m:
        L = np.empty((m, m))
        for i in range(m):
            for j in range(m):
                s = 0.0
                for c in range(n):
                    s += J[i, c] * J[j, c]
                L[i, j] = s
        if cholesky(L):
            sol = np.empty((m, n + 1))
            finite = True
            for col in range(n + 1):
                for i in range(m):
                    s = J[i, col] if col < n else xdot[i]
                    for c in range(i):
                        s -= L[i, c] * sol[c, col]
                    sol[i, col] = s / L[i, i]
                    finite = finite and np.isfinite(sol[i, col])
            if finite:
                for i in range(m):
                    for c in range(n):
                        C[i, c] = sol[i, c]
                    d[i] = sol[i, n]
    if p:
        nrm = np.empty(p)
        for r in range(p):
            s = 0.0
            for c in range(n):
                s += A[r, c] * A[r, c]
            nrm[r] = math.sqrt(s)
        if nrm.min() > 0.0:
            for r in range(p):
                row = m + 2 * n + r
                for c in range(n):
                    C[row, c] = C[row, c] / nrm[r]
                d[row] = d[row] / nrm[r]
    return C, d, low


@njit
def _same(a: BoolArray, b: BoolArray) -> bool:
    same = True
    for i in range(a.shape[0]):
        same = same and a[i] == b[i]
    return same


@njit
def _raise_rho(
    rho: float, stall: int, viol: float, viol_prev: float, settings: tuple[float, ...]
) -> tuple[float, int, int]:
    """`ALMSolver._raise_rho`: (ρ, stall, verdict), verdict −1 while the solve goes on."""
    growth, rho_max, rho_stall_max, infeasible_tol = (
        settings[2],
        settings[4],
        settings[5],
        settings[6],
    )
    if rho < rho_max:
        return min(rho * growth, rho_max), stall, -1
    if viol <= 0.9 * viol_prev:
        return rho, stall, -1
    if rho < rho_stall_max:
        return min(rho * growth, rho_stall_max), 0, -1
    stall += 1
    if stall >= 3:
        return rho, stall, ALM_INFEASIBLE if viol > infeasible_tol else ALM_FAILED
    return rho, stall, -1


@njit
def alm_solve(
    H: FloatArray,
    f: FloatArray,
    J: FloatArray,
    xdot: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    A: FloatArray,
    b: FloatArray,
    settings: tuple[float, ...],
    y_prev: FloatArray,
    shape_prev: tuple[int, int, int],
    rho_prev: float,
    x_prev: FloatArray,
    x_out: FloatArray,
    x_alm_out: FloatArray,
    y_out: FloatArray,
) -> tuple[int, int, int, float, float, float, float, IntArray]:
    """`ALMSolver.solve` of the QP ½ q̇ᵀHq̇ + fᵀq̇, J q̇ = ẋ, lower ≤ q̇ ≤ upper, A q̇ ≤ b (data
    finite), from the solver's memory (y_prev, shape_prev = (m, n, p) of it or n = −1 for none,
    rho_prev, x_prev: its q̇, or an empty array): (code, outer, inner, ρ, eq, bounds, rows,
    active). The point in x_out (for ALM_OK and ALM_FAILED); for ALM_OK the memory to keep is
    (m, n, p), y_out[: m + 2n + p], ρ, x_alm_out; after ALM_INFEASIBLE / ALM_FAILED the solver
    forgets its memory (`reset`)."""
    tol, rho0, tau = settings[0], settings[1], settings[3]
    max_outer, max_inner = int(settings[7]), int(settings[8])
    scale, polish, warm = settings[9] != 0.0, settings[10] != 0.0, settings[11] != 0.0
    n = H.shape[0]
    m = J.shape[0]
    p = A.shape[0]
    k = m + 2 * n + p
    no_act = np.empty(0, dtype=np.int64)
    lo = lower.copy()
    hi = upper.copy()
    for i in range(n):
        if lower[i] > upper[i]:  # `_crossed`: rounding pins the joint at the midpoint
            if lower[i] - upper[i] > 1e-12:
                return ALM_UNCOVERED, 0, 0, 0.0, 0.0, 0.0, 0.0, no_act
            lo[i] = hi[i] = 0.5 * (lower[i] + upper[i])
    C, d, low = _stack(J, xdot, lo, hi, A, b, scale)
    # `_initial_multipliers` and the warm-started q̇
    y = np.zeros(k)
    rho = rho0
    m0, n0, p0 = shape_prev[0], shape_prev[1], shape_prev[2]
    if warm and n0 == n:
        rho = rho_prev
        if m0 == m and p0 == p:
            y[:] = y_prev[:k]
        else:
            if m0 == m:
                y[:m] = y_prev[:m]
            y[m : m + 2 * n] = y_prev[m0 : m0 + 2 * n]
    x = np.zeros(n)
    if warm and x_prev.shape[0] == n:
        x[:] = x_prev
    # `_run_newton`
    r = np.empty(k)
    residual(C, x, d, r)
    act = np.empty(k, dtype=np.bool_)
    yt = np.empty(k)
    K = np.empty((n, n))
    K_key = np.zeros(k, dtype=np.bool_)
    K_rho = -1.0
    x_key = np.zeros(k, dtype=np.bool_)
    x_key_any = True  # `xkey is None`
    g = np.empty(n)
    dx = np.empty(n)
    seen = np.zeros((8, k), dtype=np.bool_)
    n_seen = 0
    fresh = damped = False
    outer = inner = stall = 0
    viol_prev = np.inf
    viol = np.inf
    status = ALM_FAILED
    while outer < max_outer:
        for c in range(k):
            t = y[c] + rho * r[c]
            act[c] = t > low[c]
            yt[c] = max(t, low[c])
        if fresh and (x_key_any or _same(act, x_key)):
            v = 0.0
            for c in range(k):
                v = max(v, abs(yt[c] - y[c]))
                y[c] = yt[c]
            viol = v / rho
            outer += 1
            fresh = damped = False
            n_seen = 0
            if tol >= viol:
                status = ALM_OK
                break
            if tau * viol_prev < viol:
                rho, stall, verdict = _raise_rho(rho, stall, viol, viol_prev, settings)
                if verdict >= 0:
                    status = verdict
                    break
            viol_prev = viol
            continue
        if K_rho != rho or not _same(act, K_key):
            for i in range(n):
                for j in range(i + 1):
                    s = 0.0
                    for c in range(k):
                        if act[c]:
                            s += C[c, i] * C[c, j]
                    K[i, j] = H[i, j] + rho * s
            if not cholesky(K):
                return ALM_UNCOVERED, outer, inner, rho, 0.0, 0.0, 0.0, no_act
            K_key[:] = act
            K_rho = rho
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += H[i, j] * x[j]
            s += f[i]
            s2 = 0.0
            for c in range(k):
                s2 += C[c, i] * yt[c]
            g[i] = s + s2
        cho_solve(K, g, dx)
        inner += 1
        if not damped:
            for e in range(n_seen):
                if _same(act, seen[e]):
                    damped = True  # undamped Newton revisits a piece: line search from now
                    break
        if n_seen == seen.shape[0]:
            bigger = np.zeros((2 * n_seen, k), dtype=np.bool_)
            bigger[:n_seen] = seen
            seen = bigger
        seen[n_seen] = act
        n_seen += 1
        x_key[:] = act
        x_key_any = False
        if damped:
            step = exact_step(H, C, f, low, x, -dx, y, rho, r)
            fresh = abs(step - 1.0) <= 1e-6
            move = dx if fresh else step * dx
            if not fresh:
                big_move = 0.0
                big_x = 0.0
                for i in range(n):
                    big_move = max(big_move, abs(move[i]))
                    big_x = max(big_x, abs(x[i]))
                if big_move <= 1e-14 * (1.0 + big_x):
                    fresh = True  # the step no longer moves x: stationary for L_ρ
                    x_key_any = True
            for i in range(n):
                x[i] = x[i] - move[i]
        else:
            for i in range(n):
                x[i] = x[i] - dx[i]
            fresh = True
        residual(C, x, d, r)
        if inner > max_inner:
            break
    # `_finish`
    for i in range(n):
        if not np.isfinite(x[i]):
            return ALM_UNCOVERED, outer, inner, rho, 0.0, 0.0, 0.0, no_act
    if status == ALM_OK:
        for i in range(n):
            x[i] = min(max(x[i], lo[i]), hi[i])
            x_alm_out[i] = x[i]
        if polish:
            done = polish_point(H, f, C, d, y, x, lo, hi, m, x_out)
            if done == POLISH_UNCOVERED:
                return ALM_UNCOVERED, outer, inner, rho, 0.0, 0.0, 0.0, no_act
            if done == KEEP:
                x_out[:] = x
        else:
            x_out[:] = x
        y_out[:k] = y
    else:
        x_out[:] = x
    eq, bnd, ineq, active = point_residuals(x_out, lower, upper, J, xdot, A, b, ACTIVE_TOL)
    return status, outer, inner, rho, eq, bnd, ineq, active
