"""Residuals and active set of a candidate point, compiled (planner/jit.py): what every solver
reports after a solve, in the conventions of planner/qp/solvers/base.py, at a cost of about a
microsecond instead of a dozen small numpy calls."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

ACTIVE_TOL = 1e-7
"""Slack (rad/s, m/s) at or below which a bound or row counts as active."""


@njit
def point_residuals(
    x: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    J: FloatArray,
    xdot: FloatArray,
    A: FloatArray,
    b: FloatArray,
    tol: float,
) -> tuple[float, float, float, IntArray]:
    """(‖J x − ẋ‖∞, bound violation, row violation, active indices) of x: i = lower bound of
    joint i, n + i = upper bound, 2n + r = row r of A, active when its slack ≤ tol."""
    m = 2 * x.shape[0] + A.shape[0]
    active = np.empty(m, dtype=np.int64)
    eq, bnd, ineq, count = point_residuals_into(
        x, lower, upper, J, xdot, A, b, tol, np.zeros(m, dtype=np.bool_), active
    )
    return eq, bnd, ineq, active[:count]


@njit_inline
def point_residuals_into(
    x: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    J: FloatArray,
    xdot: FloatArray,
    A: FloatArray,
    b: FloatArray,
    tol: float,
    flags: NDArray[np.bool_],
    active: IntArray,
) -> tuple[float, float, float, int]:
    """`point_residuals` allocating nothing: the active indices, in increasing order, into
    `active` (from 0; their count returned in place of the array), `flags` (≥ 2n + rows)
    scratch."""
    n = x.shape[0]
    m = J.shape[0]
    p = A.shape[0]
    eq = 0.0
    for r in range(m):
        s = -xdot[r]
        for k in range(n):
            s += J[r, k] * x[k]
        eq = max(eq, abs(s))
    bnd = 0.0
    ineq = 0.0
    for k in range(n):
        lo = lower[k] - x[k]
        hi = x[k] - upper[k]
        bnd = max(bnd, lo, hi)
        flags[k] = lo >= -tol
        flags[n + k] = hi >= -tol
    for r in range(p):
        s = -b[r]
        for k in range(n):
            s += A[r, k] * x[k]
        ineq = max(ineq, s)
        flags[2 * n + r] = s >= -tol
    count = 0
    for i in range(2 * n + p):
        if flags[i]:
            active[count] = i
            count += 1
    return eq, bnd, ineq, count


@njit
def mu_from_signed(lam: FloatArray, n: int, m: int) -> FloatArray:
    """DAQP's signed multipliers (bounds first, + on an active upper side; then m equality rows;
    then the inequality rows) → μ ≥ 0 in active-set order (lower bounds, upper bounds, rows)."""
    p = lam.shape[0] - n - m
    mu = np.empty(2 * n + p)
    for k in range(n):
        mu[k] = max(-lam[k], 0.0)
        mu[n + k] = max(lam[k], 0.0)
    for r in range(p):
        mu[2 * n + r] = max(lam[n + m + r], 0.0)
    return mu


@njit
def _finite(a: FloatArray) -> bool:
    return bool(np.isfinite(a).all())


@njit
def qp_data_finite(
    H: FloatArray,
    f: FloatArray,
    J: FloatArray,
    xdot: FloatArray,
    A: FloatArray,
    b: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
) -> bool:
    """Every entry of a QP's data finite (the usual cycle; the caller explains otherwise)."""
    return (
        _finite(H)
        and _finite(f)
        and _finite(J)
        and _finite(xdot)
        and _finite(A)
        and _finite(b)
        and _finite(lower)
        and _finite(upper)
    )
