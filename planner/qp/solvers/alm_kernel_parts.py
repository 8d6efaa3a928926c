"""Compiled pieces of the ALM kernel (alm_kernel.py): the Cholesky factor and solve of the
Newton system, the exact line search of the PHR function (`alm_kkt.exact_step`) and the
active-set polish (`alm_kkt.polish`), each the same steps as the Python one, in plain loops."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit
from planner.qp.solvers.alm_kkt import _POLISH_FEAS, _POLISH_STEPS, _RANK_TOL, independent_rows

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

POLISHED = 0
KEEP = 1
"""The polish keeps the ALM's point."""
POLISH_UNCOVERED = 2
"""The polish needs numpy's lstsq or the nnls certificate of a degenerate vertex: the Python
solver's case."""


@njit
def cholesky(K: FloatArray) -> bool:
    """K = L Lᵀ in place (lower triangle); False when K is not positive definite (potrf's info)."""
    n = K.shape[0]
    for j in range(n):
        s = K[j, j]
        for c in range(j):
            s -= K[j, c] * K[j, c]
        if not s > 0.0:
            return False
        s = math.sqrt(s)
        K[j, j] = s
        for i in range(j + 1, n):
            t = K[i, j]
            for c in range(j):
                t -= K[i, c] * K[j, c]
            K[i, j] = t / s
    return True


@njit
def cho_solve(L: FloatArray, b: FloatArray, x: FloatArray) -> None:
    """x = (L Lᵀ)⁻¹ b."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for c in range(i):
            s -= L[i, c] * x[c]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for c in range(i + 1, n):
            s -= L[c, i] * x[c]
        x[i] = s / L[i, i]


@njit
def residual(C: FloatArray, x: FloatArray, d: FloatArray, r: FloatArray) -> None:
    """r = C x − d."""
    for i in range(C.shape[0]):
        s = 0.0
        for c in range(C.shape[1]):
            s += C[i, c] * x[c]
        r[i] = s - d[i]


@njit
def _phi_slope(
    s: float,
    a0: float,
    a1: float,
    alpha: FloatArray,
    beta: FloatArray,
    low: FloatArray,
    cd: FloatArray,
) -> float:
    """φ'(s) of `exact_step`."""
    v = 0.0
    for c in range(cd.shape[0]):
        v += max(alpha[c] + s * beta[c], low[c]) * cd[c]
    return a0 + a1 * s + v


@njit
def exact_step(
    H: FloatArray,
    C: FloatArray,
    f: FloatArray,
    low: FloatArray,
    x: FloatArray,
    dx: FloatArray,
    y: FloatArray,
    rho: float,
    r: FloatArray,
) -> float:
    """`alm_kkt.exact_step`: argmin_{s ≥ 0} L_ρ(x + s·dx; y), exactly."""
    n = x.shape[0]
    k = C.shape[0]
    a0 = 0.0
    a1 = 0.0
    for i in range(n):
        hx = f[i]
        hdx = 0.0
        for j in range(n):
            hx += H[i, j] * x[j]
            hdx += H[i, j] * dx[j]
        a0 += dx[i] * hx
        a1 += dx[i] * hdx
    cd = np.empty(k)
    alpha = np.empty(k)
    beta = np.empty(k)
    pts = np.empty(k + 2)
    pts[0] = 0.0
    count = 1
    for c in range(k):
        s = 0.0
        for j in range(n):
            s += C[c, j] * dx[j]
        cd[c] = s
        alpha[c] = y[c] + rho * r[c]
        beta[c] = rho * s
        if low[c] == 0.0 and beta[c] != 0.0:
            bp = -alpha[c] / beta[c]
            if bp > 0.0:
                pts[count] = bp
                count += 1
    pts[:count].sort()
    u = 1  # np.unique: drop repeats (the first point, 0, is the smallest)
    for i in range(1, count):
        if pts[i] != pts[u - 1]:
            pts[u] = pts[i]
            u += 1
    pts[u] = pts[u - 1] + 1.0
    u += 1
    v0 = _phi_slope(pts[0], a0, a1, alpha, beta, low, cd)
    if v0 >= 0.0:
        return 0.0
    j = 1
    v1 = _phi_slope(pts[1], a0, a1, alpha, beta, low, cd)
    while v1 < 0.0 and j < u - 1:
        j += 1
        v0 = v1
        v1 = _phi_slope(pts[j], a0, a1, alpha, beta, low, cd)
    s0, s1 = pts[j - 1], pts[j]
    if v1 <= v0:
        return s1
    return s0 - v0 * (s1 - s0) / (v1 - v0)


@njit
def _lu_solve(K: FloatArray, rhs: FloatArray) -> bool:
    """rhs ← K⁻¹ rhs by LU with partial pivoting (gesv's), K overwritten; False on an exactly
    zero pivot (where numpy.linalg.solve raises)."""
    n = K.shape[0]
    for j in range(n):
        piv = j
        big = abs(K[j, j])
        for i in range(j + 1, n):
            if abs(K[i, j]) > big:
                big = abs(K[i, j])
                piv = i
        if big == 0.0:
            return False
        if piv != j:
            for c in range(n):
                K[j, c], K[piv, c] = K[piv, c], K[j, c]
            rhs[j], rhs[piv] = rhs[piv], rhs[j]
        for i in range(j + 1, n):
            t = K[i, j] / K[j, j]
            if t != 0.0:
                for c in range(j + 1, n):
                    K[i, c] -= t * K[j, c]
                rhs[i] -= t * rhs[j]
    for i in range(n - 1, -1, -1):
        s = rhs[i]
        for c in range(i + 1, n):
            s -= K[i, c] * rhs[c]
        rhs[i] = s / K[i, i]
    return True


@njit
def polish_point(
    H: FloatArray,
    f: FloatArray,
    C: FloatArray,
    d: FloatArray,
    y: FloatArray,
    x: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    m: int,
    out: FloatArray,
) -> int:
    """`alm_kkt.polish`; the polished point into `out` when it returns POLISHED."""
    n = x.shape[0]
    kk = C.shape[0] - m
    take = np.empty(kk, dtype=np.bool_)
    priority = np.empty(kk)
    sign_free = np.zeros(kk, dtype=np.bool_)
    for i in range(kk):
        s = 0.0
        for c in range(n):
            s += C[m + i, c] * x[c]
        take[i] = y[m + i] > 1e-12 or d[m + i] - s <= 1e-9
        priority[i] = y[m + i]
    for j in range(n):
        if lower[j] >= upper[j]:  # pinned: its upper row only, sign-free, first
            take[j] = False
            take[n + j] = True
            sign_free[n + j] = True
            priority[n + j] = np.inf
    viol = np.empty(C.shape[0])
    for _ in range(_POLISH_STEPS):
        tight = np.flatnonzero(take)
        tight = tight[np.argsort(-priority[tight], kind="mergesort")]
        rows_in = np.empty(m + tight.shape[0], dtype=np.int64)
        for i in range(m):
            rows_in[i] = i
        for i in range(tight.shape[0]):
            rows_in[m + i] = m + tight[i]
        keep = independent_rows(C, rows_in, _RANK_TOL)
        for i in range(m):
            if not keep[i]:
                return KEEP
        ineq = tight[keep[m:]]
        kr = m + ineq.shape[0]
        K = np.zeros((n + kr, n + kr))
        sol = np.empty(n + kr)
        for i in range(n):
            sol[i] = -f[i]
            for j in range(n):
                K[i, j] = H[i, j]
        for a in range(kr):
            row = a if a < m else m + ineq[a - m]
            sol[n + a] = d[row]
            for c in range(n):
                K[c, n + a] = C[row, c]
                K[n + a, c] = C[row, c]
        if not _lu_solve(K, sol):
            return POLISH_UNCOVERED  # numpy's lstsq case
        xp = sol[:n]
        for c in range(n):
            if not np.isfinite(xp[c]):
                return KEEP
        residual(C, xp, d, viol)
        for i in range(m):
            if abs(viol[i]) > _POLISH_FEAS:
                return KEEP
        worst = m
        for i in range(m + 1, viol.shape[0]):
            if viol[i] > viol[worst]:
                worst = i
        worst -= m
        if viol[m + worst] > _POLISH_FEAS:  # infeasible: add the most violated
            if priority[worst] == np.inf:
                return KEEP
            take[worst] = True
            priority[worst] = np.inf
            continue
        low_i = -1
        low_v = 0.0
        for i in range(ineq.shape[0]):
            v = 0.0 if sign_free[ineq[i]] else sol[n + m + i]
            if low_i < 0 or v < low_v:
                low_i, low_v = i, v
        if low_i >= 0 and low_v < -1e-9:  # feasible, not optimal by these multipliers
            if tight.shape[0] > ineq.shape[0]:
                return POLISH_UNCOVERED  # the degenerate vertex's certificate (nnls)
            take[ineq[low_i]] = False
            continue
        for c in range(n):
            out[c] = min(max(xp[c], lower[c]), upper[c])
        return POLISHED
    return KEEP
