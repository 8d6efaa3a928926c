"""Random BIRM-like velocity QPs and the comparison used by the solver tests and benchmark.

Nothing here needs the robot model: H mimics a manipulator mass matrix (SPD, eigenvalues spread
over 1e-3 … 1e2), J a 3×5 position Jacobian (optionally near-singular), and ẋ, A, b are built around
a known feasible q̇₀ inside random bounds, so every generated QP is feasible. Some joints get their
bound exactly at q̇₀ and some rows of A zero slack, so limits and dampers are active.

`compare(qp, result, reference)` takes a `VelocityQP` from anywhere (e.g. a real BIRM cycle built by
planner/robot/model.py) and returns the figures the tests bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.qp.problem import VelocityQP
from planner.qp.solvers.base import SolveResult

FloatArray = NDArray[np.float64]


def random_spd(
    rng: np.random.Generator, n: int = 5, eig_min: float = 1e-3, eig_max: float = 1e2
) -> FloatArray:
    """SPD matrix with log-uniform eigenvalues in [eig_min, eig_max] (the extremes included)."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    ev = np.exp(rng.uniform(np.log(eig_min), np.log(eig_max), n))
    ev[0], ev[-1] = eig_min, eig_max
    H = (Q * ev) @ Q.T
    return 0.5 * (H + H.T)


def random_jacobian(
    rng: np.random.Generator, m: int = 3, n: int = 5, sigma_min: float | None = None
) -> FloatArray:
    """m×n matrix; with `sigma_min` its smallest singular value is set to that (near-singular)."""
    J = rng.standard_normal((m, n))
    if sigma_min is not None:
        U, s, Vt = np.linalg.svd(J, full_matrices=False)
        s[-1] = sigma_min
        J = (U * s) @ Vt
    return J


@dataclass
class Case:
    qp: VelocityQP
    dq0: FloatArray  # a feasible point of qp
    kind: str


def random_feasible_qp(
    rng: np.random.Generator,
    n: int = 5,
    m: int = 3,
    p: int | None = None,
    *,
    near_singular: bool | None = None,
    pinned: bool | None = None,
    relaxed: bool = False,
) -> Case:
    """One random feasible QP (see module docstring). `p` rows of A (random 0…10 when None)."""
    if p is None:
        p = int(rng.integers(0, 11))
    if near_singular is None:
        near_singular = bool(rng.random() < 0.15)
    if pinned is None:
        pinned = bool(rng.random() < 0.05)
    H = random_spd(rng, n)
    J = random_jacobian(rng, m, n, sigma_min=10.0 ** rng.uniform(-6, -3) if near_singular else None)
    # Ω± around 0 typically (velocity limits), sometimes shifted (acceleration/position limits)
    shift = rng.uniform(-0.5, 0.5, n) * (rng.random(n) < 0.3)
    lower = -rng.uniform(0.05, 2.0, n) + shift
    upper = rng.uniform(0.05, 2.0, n) + shift
    lower = np.minimum(lower, upper - 1e-3)
    dq0 = rng.uniform(lower, upper)
    # random active limits: the feasible point sits on some bounds
    on_lower = rng.random(n) < 0.15
    on_upper = ~on_lower & (rng.random(n) < 0.15)
    dq0 = np.where(on_lower, lower, np.where(on_upper, upper, dq0))
    if pinned:
        j = int(rng.integers(n))
        lower[j] = upper[j] = dq0[j]
    A = rng.standard_normal((p, n)) * rng.uniform(0.1, 3.0, (p, 1))
    slack = np.where(rng.random(p) < 0.3, 0.0, rng.exponential(0.3, p))
    b = A @ dq0 + slack
    kind = "near-singular J" if near_singular else "regular"
    if relaxed:
        w = 10.0 ** rng.uniform(1, 4)
        xdot = J @ dq0 + rng.normal(0, 0.05, m)  # need not be reachable
        return Case(
            VelocityQP(
                H=H + w * J.T @ J,
                J=np.zeros((0, n)),
                xdot=np.zeros(0),
                lower=lower,
                upper=upper,
                A=A,
                b=b,
                f=-w * J.T @ xdot,
            ),
            dq0,
            "relaxed",
        )
    return Case(VelocityQP(H=H, J=J, xdot=J @ dq0, lower=lower, upper=upper, A=A, b=b), dq0, kind)


def drifting_sequence(
    rng: np.random.Generator, steps: int, drift: float = 1e-3, p: int = 4
) -> list[VelocityQP]:
    """Slowly varying QPs, as consecutive control cycles: every datum moves by ~drift per step."""
    base = random_feasible_qp(rng, p=p, near_singular=False, pinned=False)
    qp, dq0 = base.qp, base.dq0
    out = []
    H, J, A = qp.H, qp.J, qp.A
    lower, upper, slack = qp.lower, qp.upper, qp.b - qp.A @ dq0
    for _ in range(steps):
        out.append(
            VelocityQP(H=H, J=J, xdot=J @ dq0, lower=lower, upper=upper, A=A, b=A @ dq0 + slack)
        )
        E = rng.standard_normal(H.shape) * drift
        H = H + 0.5 * (E + E.T) * np.abs(np.diag(H)).mean()
        w = np.linalg.eigvalsh(H)[0]
        if w < 1e-3:
            H = H + (1e-3 - w) * np.eye(H.shape[0])
        J = J + rng.standard_normal(J.shape) * drift
        A = A + rng.standard_normal(A.shape) * drift
        dq0 = np.clip(dq0 + rng.standard_normal(dq0.shape) * drift, lower, upper)
    return out


@dataclass
class Comparison:
    objective: float
    reference_objective: float
    gap: float  # |K − K_ref| / max(|K_ref|, floor)
    eq_residual: float
    bound_violation: float
    ineq_violation: float


def compare(
    qp: VelocityQP, result: SolveResult, reference: SolveResult, floor: float = 1e-9
) -> Comparison:
    """Objective gap and residuals of `result` against `reference`, measured by the QP itself.

    `floor` guards the relative gap when the optimum is ~0 (q̇ = 0 feasible); it is an absolute
    tolerance on the kinetic energy in J."""
    K = qp.objective(result.dq)
    K_ref = qp.objective(reference.dq)
    return Comparison(
        objective=K,
        reference_objective=K_ref,
        gap=abs(K - K_ref) / max(abs(K_ref), floor),
        eq_residual=qp.equality_residual(result.dq),
        bound_violation=qp.bound_violation(result.dq),
        ineq_violation=qp.inequality_violation(result.dq),
    )


def infeasible_qp(rng: np.random.Generator, kind: str, n: int = 5, m: int = 3) -> VelocityQP:
    """An infeasible QP: 'task' (ẋ out of reach of the bounds), 'rows' (A q̇ ≤ b contradicts the
    bounds), or 'crossed' (lower > upper for a joint)."""
    H = random_spd(rng, n)
    J = random_jacobian(rng, m, n)
    lower = -np.full(n, 0.1)
    upper = np.full(n, 0.1)
    xdot = np.zeros(m)
    A = np.zeros((0, n))
    b = np.zeros(0)
    if kind == "task":
        xdot = J @ np.full(n, 0.1) + 10.0 * rng.standard_normal(m)
        xdot *= 10.0 * np.abs(J).sum() * 0.1 / np.abs(xdot).max()
    elif kind == "rows":
        A = np.eye(n)[:1]
        b = np.array([-0.5])  # q̇_0 ≤ −0.5 but q̇_0 ≥ −0.1
        xdot = J @ np.zeros(n)
    elif kind == "crossed":
        lower = lower.copy()
        lower[2] = 0.3  # > upper 0.1
    else:
        raise ValueError(kind)
    return VelocityQP(H=H, J=J, xdot=xdot, lower=lower, upper=upper, A=A, b=b)
