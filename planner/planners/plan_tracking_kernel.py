"""ke-plan's per-cycle arithmetic compiled (planner/jit.py): the plan-tracking weights W, the
platform's motion at the end effector, and the plan's interpolation.

As numpy on 5×5 and 3×5 arrays the weights took 11 calls (inv, solve, diag, where, …; ≈ 50 µs a
cycle), the cross product alone ≈ 30 µs (np.cross's axis handling) and the two plan samples
≈ 20 µs, against a cycle budget of 1 ms; as scalar loops each takes a microsecond or two.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_keeping_gil
from planner.robot.frames import quat_matrix

FloatArray = NDArray[np.float64]

SELF_MOTION_INERTIA_MAX = 1.0e6
"""kg·m² (kg for a prismatic joint): the weight of a joint that cannot move without moving the
end effector (its self-motion inertia is unbounded); large enough to pin it to the plan."""


@njit
def _cholesky(A: FloatArray) -> FloatArray:
    """Lower L with L Lᵀ = A (A symmetric positive definite; NaN on the diagonal otherwise)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        d = math.sqrt(s) if s > 0.0 else math.nan
        L[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return L


@njit
def _cholesky_solve(L: FloatArray, B: FloatArray) -> FloatArray:
    """X with (L Lᵀ) X = B, column by column (forward then back substitution)."""
    n, m = B.shape
    X = np.empty((n, m))
    for c in range(m):
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]
    return X


@njit
def self_motion_inertia(M: FloatArray, J: FloatArray, cap: float) -> FloatArray:
    """m_i = 1 / P_ii, P = M⁻¹ − M⁻¹Jᵀ(J M⁻¹ Jᵀ)⁻¹ J M⁻¹ (the M⁻¹-projector onto J's null
    space), `cap` where P_ii ≤ 1/cap (a joint that cannot move without moving the end effector)
    or is not finite (ke_plan.self_motion_inertia)."""
    n, m = M.shape[0], J.shape[0]
    Minv = _cholesky_solve(_cholesky(M), np.eye(n))
    JMi = np.empty((m, n))  # J M⁻¹
    for r in range(m):
        for c in range(n):
            s = 0.0
            for k in range(n):
                s += J[r, k] * Minv[k, c]
            JMi[r, c] = s
    K = np.empty((m, m))  # J M⁻¹ Jᵀ
    for r in range(m):
        for c in range(m):
            s = 0.0
            for k in range(n):
                s += JMi[r, k] * J[c, k]
            K[r, c] = s
    X = _cholesky_solve(_cholesky(K), JMi)  # K⁻¹ J M⁻¹
    out = np.empty(n)
    for i in range(n):
        p = Minv[i, i]
        for r in range(m):
            p -= JMi[r, i] * X[r, i]
        out[i] = 1.0 / p if p > 1.0 / cap else cap
    return out


@njit
def platform_motion_at(
    earlier: FloatArray, later: FloatArray, span_s: float, x_world: FloatArray
) -> FloatArray:
    """ṗ + ω × (x − p) (world frame, m/s): how fast the platform carries the point x, its rate
    [ṗ; ω] from two poses `span_s` apart (platform_motion.pose_rate's formula: the skew part of
    R_later R_earlierᵀ) and p the later pose's position."""
    out = np.empty(3)
    R0 = quat_matrix(earlier[3:7])
    R1 = quat_matrix(later[3:7])
    turn = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            turn[r, c] = R1[r, 0] * R0[c, 0] + R1[r, 1] * R0[c, 1] + R1[r, 2] * R0[c, 2]
    wx = 0.5 * (turn[2, 1] - turn[1, 2]) / span_s
    wy = 0.5 * (turn[0, 2] - turn[2, 0]) / span_s
    wz = 0.5 * (turn[1, 0] - turn[0, 1]) / span_s
    rx = x_world[0] - later[0]
    ry = x_world[1] - later[1]
    rz = x_world[2] - later[2]
    out[0] = (later[0] - earlier[0]) / span_s + (wy * rz - wz * ry)
    out[1] = (later[1] - earlier[1]) / span_s + (wz * rx - wx * rz)
    out[2] = (later[2] - earlier[2]) / span_s + (wx * ry - wy * rx)
    return out


@njit
def plan_sample(
    q_nodes: FloatArray, v_nodes: FloatArray, t0: float, h: float, t: float
) -> tuple[FloatArray, FloatArray]:
    """(v(t), q(t)) of a plan with nodes at t0 + j h: the velocity linear between nodes and the
    position its exact integral, both held at the first/last node outside (PathPlan.sample)."""
    last = q_nodes.shape[0] - 1
    s = (t - t0) / h
    if s <= 0.0:
        return v_nodes[0].copy(), q_nodes[0].copy()
    if s >= last:
        return v_nodes[last].copy(), q_nodes[last].copy()
    j = int(s)
    tau = (s - j) * h
    n = q_nodes.shape[1]
    v = np.empty(n)
    q = np.empty(n)
    for i in range(n):
        dv = v_nodes[j + 1, i] - v_nodes[j, i]
        v[i] = v_nodes[j, i] + dv * (tau / h)
        q[i] = q_nodes[j, i] + v_nodes[j, i] * tau + dv * (tau * tau / (2.0 * h))
    return v, q


@njit
def plan_tracking_velocity(
    q_nodes: FloatArray,
    v_nodes: FloatArray,
    t0: float,
    h: float,
    t: float,
    dt: float,
    gain: float,
    q: FloatArray,
) -> FloatArray:
    """u = v_plan(t + dt) + gain (q_plan(t) − q): the plan's velocity for the next cycle with
    the deviation from its positions corrected at rate `gain` (ke_plan.py's cost)."""
    v_next, _ = plan_sample(q_nodes, v_nodes, t0, h, t + dt)
    _, q_now = plan_sample(q_nodes, v_nodes, t0, h, t)
    u = np.empty(q.shape[0])
    for i in range(q.shape[0]):
        u[i] = v_next[i] + gain * (q_now[i] - q[i])
    return u


@njit_keeping_gil
def plan_deviation(
    q_nodes: FloatArray, v_nodes: FloatArray, t0: float, h: float, t: float, q: FloatArray
) -> float:
    """max_i |q_i − q_plan,i(t)|, the first of equal ones as Python's `max` takes it (the
    re-planner's joint test, asked every cycle). It keeps the interpreter lock
    (`njit_keeping_gil`): called from the cycle beside the re-plan thread."""
    _, q_plan = plan_sample(q_nodes, v_nodes, t0, h, t)
    worst = 0.0
    for i in range(q.shape[0]):
        d = abs(q[i] - q_plan[i])
        if i == 0 or d > worst:
            worst = d
    return worst
