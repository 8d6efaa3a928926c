"""The paper's distance QP (16), solved as written: the reference for the production distances.

    min_e  eᵀe   s.t.  (V_i − P)ᵀ e ≥ 1  for all i,      d = 1/‖e‖,  n_paper = e/‖e‖²,

whose solution is the supporting hyperplane {x : eᵀ(x − P) = 1} that separates P from O.
`eq16_distance` solves it with daqp (active set) or L-BFGS-B on its dual; the production path
(planner.geometry.polytope_distance) must agree with it where (16) is defined (P outside O).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.geometry.polytope import ConvexPolytope, GeometryError
from planner.geometry.polytope_distance import DistanceResult, point_polytope_distance

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def _polish_active_set(A: FloatArray, act: BoolArray) -> FloatArray | None:
    """Solve min ‖e‖ s.t. A_act e = 1 and check the KKT conditions of (16) (A e ≥ 1, multipliers
    ≥ 0), dropping negative multipliers a few times; None if that does not certify an optimum."""
    act = act.copy()
    for _ in range(A.shape[0]):
        if not act.any():
            return None
        Aa = A[act]
        mu = np.linalg.lstsq(Aa @ Aa.T, np.ones(Aa.shape[0]), rcond=None)[0]
        e = Aa.T @ mu
        if np.min(mu) < -1e-12 * float(np.max(np.abs(mu))):
            act[np.flatnonzero(act)[int(np.argmin(mu))]] = False
            continue
        return e if np.all(A @ e >= 1.0 - 1e-12) else None
    return None


def eq16_distance(
    p: ArrayLike,
    poly: ConvexPolytope,
    *,
    method: Literal["active-set", "lbfgs"] = "active-set",
    polish: bool = True,
) -> DistanceResult:
    """Distance by the QP (16): min eᵀe s.t. (V_i − P)ᵀe ≥ 1; d = 1/‖e‖, closest = P + e/‖e‖².

    method "active-set" solves (16) with daqp (exact active-set, tolerances tightened);
    "lbfgs" maximises its dual 1ᵀλ − ½‖(V − P)ᵀλ‖² over λ ≥ 0 with L-BFGS-B (the paper's
    solver family). The dual Hessian has rank 3, and L-BFGS-B alone stalls at relative errors up
    to ~5e-3 on some cases, so by default (`polish`) the active set it finds is solved exactly
    and certified by the KKT conditions. (16) is infeasible when P is in the polytope (no
    separating plane): then the result falls back to the H-representation (inside, depth).
    """
    X = np.asarray(p, dtype=float)
    A = poly.extreme_vertices - X
    e: FloatArray | None = None
    if method == "active-set":
        import daqp

        m = A.shape[0]
        x, _, flag, _ = daqp.solve(
            np.eye(3),
            np.zeros(3),
            np.ascontiguousarray(A),
            np.full(m, 1e30),
            np.ones(m),
            np.zeros(m, dtype=np.intc),
            primal_tol=1e-12,
            dual_tol=1e-14,
        )
        if flag == 1:
            e = np.asarray(x, dtype=float)
    elif method == "lbfgs":
        from scipy.optimize import minimize

        def negdual(lam: FloatArray) -> tuple[float, FloatArray]:
            g = A.T @ lam
            return 0.5 * float(g @ g) - float(lam.sum()), A @ g - 1.0

        lam0 = np.full(A.shape[0], 1.0 / max(float(np.max(np.einsum("ij,ij->i", A, A))), 1e-300))
        res = minimize(
            negdual,
            lam0,
            jac=True,
            method="L-BFGS-B",
            bounds=[(0.0, None)] * A.shape[0],
            options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 500},
        )
        g = A.T @ res.x
        # bounded dual ⇔ primal feasible; an unbounded dual (P inside) shows as a huge λ
        if np.all(A @ g >= 1.0 - 1e-6) and np.isfinite(res.fun) and float(g @ g) < 1e24:
            e = g
            if polish:
                e_p = _polish_active_set(A, res.x > 1e-6 * float(np.max(res.x)))
                if e_p is not None:
                    e = e_p
    else:
        raise GeometryError("eq16_distance", f"unknown method '{method}'")
    if e is None or not np.all(np.isfinite(e)) or float(e @ e) == 0.0:
        return point_polytope_distance(X, poly)
    ee = float(e @ e)
    n_paper = e / ee
    return DistanceResult(
        distance=1.0 / np.sqrt(ee),
        normal=-e / np.sqrt(ee),
        closest_point=X + n_paper,
        inside=False,
        penetration_depth=0.0,
    )
