"""The ALM's stacked form of a velocity QP (21): all constraints as one matrix,

    C = [J; −I; I; A],   d = [ẋ; −lower; upper; b],   rows 0..m−1 equalities, the rest C q̇ ≤ d,

with `low` = −∞ for equality rows and 0 otherwise (the PHR clamp), optionally rescaled to an
equivalent QP (`scale_rows`). Bad data raise SolverError / InfeasibleQPError carrying the problem
and a finite fallback result (`fallback_result`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dtrtrs as _trtrs

from planner.errors import InfeasibleQPError, SolverError
from planner.qp.problem import VelocityQP
from planner.qp.solvers.base import FloatArray, SolveResult, Status

__all__ = ["StackedQP", "check_finite", "fallback_result", "scale_rows", "stack_qp"]

_INF = math.inf
_BIG = 1e20  # stands in for an infinite bound (row then never active)


class StackedQP:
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


def stack_qp(
    qp: VelocityQP,
    *,
    scale: bool,
    eyes_cache: dict[int, tuple[FloatArray, FloatArray]],
    low_cache: dict[tuple[int, int, int], FloatArray],
) -> StackedQP:
    """C = [J; −I; I; A], d = [ẋ; −lower; upper; b] (shapes and finiteness checked); the
    caches keep ±I and `low` per shape between solves."""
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
    eyes = eyes_cache.get(n)
    if eyes is None:
        eyes = (-np.eye(n), np.eye(n))
        eyes_cache[n] = eyes
    low = low_cache.get((m, n, p))
    if low is None:
        low = np.zeros(m + 2 * n + p)
        low[:m] = -_INF
        low_cache[(m, n, p)] = low
    C = np.concatenate((J, eyes[0], eyes[1], A))
    d = np.concatenate((qp.xdot, -qp.lower, qp.upper, qp.b))
    f = np.zeros(n) if qp.f is None else qp.f
    # one reduction checks every number at once; the slow path says which one is bad
    if not math.isfinite(float(H.sum()) + float(C.sum()) + float(f.sum()) + float(d.sum())):
        d = check_finite(qp, H, C, f, d, m, n)
    P = StackedQP(qp, C, d, f, low, m, n, p)
    if scale:
        scale_rows(P)
    return P


def scale_rows(P: StackedQP) -> None:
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


def check_finite(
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
            result=fallback_result(qp, "infeasible"),
        )
    if np.all(np.isfinite(d)) and not math.isfinite(float(np.abs(d).sum())):
        return d  # finite but huge numbers overflowed the sum: nothing to fix
    return np.where(d == _INF, _BIG, d)


def fallback_result(qp: VelocityQP, status: Status) -> SolveResult:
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
