"""Exact pieces of the ALM on the stacked QP (alm_stack.StackedQP): the exact line search of the
piecewise-quadratic PHR function (`exact_step`), and the active-set polish that finishes a
converged point with exact KKT solves (`polish`, using `independent_rows`, compiled). A polished
point is kept only when it is feasible to `_POLISH_FEAS` with right-signed multipliers.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls

from planner.jit import njit
from planner.qp.solvers.alm_stack import StackedQP
from planner.qp.solvers.base import FloatArray

__all__ = ["exact_step", "independent_rows", "polish"]

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def polish(
    P: StackedQP, x: FloatArray, y: FloatArray, lower: FloatArray, upper: FloatArray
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
    P: StackedQP, x: FloatArray, viol: FloatArray, sign_free: BoolArray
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


def exact_step(
    P: StackedQP, x: FloatArray, dx: FloatArray, y: FloatArray, rho: float, r: FloatArray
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
