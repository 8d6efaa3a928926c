"""The compiled loop of a batched open-loop replay of `ke-qp` (planner/planners/open_loop.py).

One call runs, for every cycle of a block, what `KineticEnergyPlanner.step` does on its usual
path: the platform frames and task velocity of `VelocityPlannerBase.prepare`, the joint bounds
(`velocity_bounds._bounds`), the collision rows (`collision_kernel.damper_cycle`), QP (21) handed
to DAQP's C entry point as `DaqpSolver` hands it to the wrapper (`daqp_direct.quadprog`), and its
residuals and active set (`residuals.point_residuals`). The same compiled functions are called, so
those parts are the cycle-by-cycle path's bit for bit; the end-effector position and Jacobian come
from the serial chain (planner/robot/chain_frames.py) instead of pinocchio, which agrees to
rounding. M(q) is pinocchio's, computed by the caller.

A cycle off the usual path (a pair the compiled distance cannot answer, QP data not finite, a
solver exit other than optimal, a point that misses the constraints) is flagged `done[k] = False`
and left to the cycle-by-cycle path, which handles every case.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit
from planner.qp.solvers.daqp_direct import RESULT_WORDS, quadprog
from planner.qp.solvers.residuals import ACTIVE_TOL, point_residuals
from planner.robot.chain_frames import chain_frames
from planner.robot.frames import quat_matrix
from planner.robot.velocity_bounds import _bounds
from planner.safety.collision_kernel import OK, damper_cycle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_ROWS_LOWER = -1e30
"""The lower side of a damper row for DAQP (`DaqpSolver` passes the same)."""


@njit
def _is_identity(pose: FloatArray) -> bool:
    """The pose is IDENTITY_POSE bit for bit (`prepare` compares the bytes: −0.0 is not 0.0)."""
    bits = pose.view(np.int64)
    for i in range(6):
        if bits[i] != 0:
            return False
    return bool(pose[6] == 1.0)


@njit
def _finite(a: FloatArray) -> bool:
    """Every entry finite (a loop: `np.isfinite(a).all()` allocates a temporary per call)."""
    ok = True
    for i in range(a.shape[0]):
        ok = ok and np.isfinite(a[i])
    return ok


@njit
def _finite2(a: FloatArray) -> bool:
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not np.isfinite(a[i, j]):
                return False
    return True


@njit
def _ee_kinematics(
    Rj: FloatArray,
    pj: FloatArray,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
    support: NDArray[np.bool_],
    ee_joint: int,
    ee_p: FloatArray,
    x: FloatArray,
    J: FloatArray,
) -> None:
    """End-effector position x (3,) and position Jacobian J (3, n) in the base frame."""
    n = axis.shape[0]
    for i in range(3):
        x[i] = pj[ee_joint, i] + (
            Rj[ee_joint, i, 0] * ee_p[0]
            + Rj[ee_joint, i, 1] * ee_p[1]
            + Rj[ee_joint, i, 2] * ee_p[2]
        )
    for k in range(n):
        if not support[ee_joint, k]:
            for i in range(3):
                J[i, k] = 0.0
            continue
        zx = Rj[k, 0, 0] * axis[k, 0] + Rj[k, 0, 1] * axis[k, 1] + Rj[k, 0, 2] * axis[k, 2]
        zy = Rj[k, 1, 0] * axis[k, 0] + Rj[k, 1, 1] * axis[k, 1] + Rj[k, 1, 2] * axis[k, 2]
        zz = Rj[k, 2, 0] * axis[k, 0] + Rj[k, 2, 1] * axis[k, 1] + Rj[k, 2, 2] * axis[k, 2]
        if prismatic[k]:
            J[0, k], J[1, k], J[2, k] = zx, zy, zz
        else:  # z × (x − o)
            rx, ry, rz = x[0] - pj[k, 0], x[1] - pj[k, 1], x[2] - pj[k, 2]
            J[0, k] = zy * rz - zz * ry
            J[1, k] = zz * rx - zx * rz
            J[2, k] = zx * ry - zy * rx


@njit
def open_loop_block(
    q: FloatArray,
    dq: FloatArray,
    x_ref: FloatArray,
    xdot_ref: FloatArray,
    pose: FloatArray,
    prev_pose: FloatArray,
    M: FloatArray,
    first_has_prev: bool,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    out: tuple[Any, ...],
) -> int:
    """Cycles k of the block (q, dq, x_ref, xdot_ref, pose: (N, ·); M (N, n, n)); `prev_pose` the
    pose of the cycle before the block, used when `first_has_prev`.

    model = (chain arrays (6), ee joint, ee point in its frame);
    cycle = (q_min, q_max, dq_max, ddq_max, dt, braking, margin_s, kp);
    collision = (use_rows, feedforward, shapes, prisms, damper, ddq_max, n_fixed);
    out = (done, dq_cmd, lower, upper, x_world, xdot_task, n_rows, row_idx, row_set, G, h, d,
    min_clr, n_active, active, iterations, residual, relaxed, kinetic_energy, solve_ns), each
    with the block's cycles first (row_set: the kept rows as a bit set, when there are at most 63
    rows); returns how many cycles were done."""
    chain, ee_joint, ee_p = model
    parent, place_R, place_p, axis, prismatic, support = chain
    q_min, q_max, dq_max, ddq_max, dt, braking, margin_s, kp = cycle
    use_rows, feedforward, shapes, prisms, damper, ddq_prof, n_fixed = collision
    (
        done,
        dq_cmd,
        lower_out,
        upper_out,
        x_world,
        xdot_task,
        n_rows,
        row_idx,
        row_set,
        G_out,
        h_out,
        d_out,
        min_clr,
        n_active,
        active_out,
        iterations,
        residual,
        relaxed,
        kinetic_energy,
        solve_ns,
    ) = out
    N, n = q.shape
    m = 3
    x = np.empty(3)
    J = np.empty((m, n))
    f = np.zeros(n)
    lam_cap = n + m + row_idx.shape[1]
    problem = np.zeros(10, dtype=np.int64)
    result = np.zeros(RESULT_WORDS, dtype=np.int64)
    xs = np.empty(n)
    lam = np.empty(lam_cap)
    # the QP's stacked data, sliced to each cycle's row count (views: no allocation per cycle)
    A_all = np.empty((m + row_idx.shape[1], n))
    bu_all = np.empty(lam_cap)
    bl_all = np.empty(lam_cap)
    sense_all = np.zeros(lam_cap, dtype=np.intc)
    sense_all[n : n + m] = 5
    bl_all[n + m :] = _ROWS_LOWER
    xb = np.empty(3)
    vb = np.empty(3)
    count = 0
    for k in range(N):
        done[k] = False
        pk = pose[k]
        Rj, pj = chain_frames(q[k], parent, place_R, place_p, axis, prismatic)
        _ee_kinematics(Rj, pj, axis, prismatic, support, ee_joint, ee_p, x, J)
        identity = _is_identity(pk)
        Rb = quat_matrix(pk[3:7])
        for i in range(3):
            if identity:
                xb[i] = x_ref[k, i]
                vb[i] = xdot_ref[k, i]
            else:
                xb[i] = (
                    Rb[0, i] * (x_ref[k, 0] - pk[0])
                    + Rb[1, i] * (x_ref[k, 1] - pk[1])
                    + Rb[2, i] * (x_ref[k, 2] - pk[2])
                )
                vb[i] = (
                    Rb[0, i] * xdot_ref[k, 0]
                    + Rb[1, i] * xdot_ref[k, 1]
                    + Rb[2, i] * xdot_ref[k, 2]
                )
        for i in range(3):
            xdot_task[k, i] = vb[i] + kp * (xb[i] - vb[i] * dt - x[i])
            if identity:
                x_world[k, i] = x[i]
            else:
                x_world[k, i] = Rb[i, 0] * x[0] + Rb[i, 1] * x[1] + Rb[i, 2] * x[2] + pk[i]
        lo, hi, crossed, _, _ = _bounds(
            q[k], dq[k], dq[k], q_min, q_max, dq_max, ddq_max, dt, braking, margin_s
        )
        has_prev = first_has_prev if k == 0 else True
        before = prev_pose if k == 0 else pose[k - 1]
        res = damper_cycle(
            q[k],
            pk,
            before if has_prev else pk,
            has_prev and feedforward,
            chain,
            shapes,
            prisms,
            damper,
            ddq_prof,
            n_fixed,
        )
        status, _, _, _, _, idx, Gs, hs, ds, mc, _ = res
        if status != OK:
            continue
        rows = idx.shape[0]
        n_rows[k] = rows
        min_clr[k] = mc
        bits = 0
        for r in range(rows):
            row_idx[k, r] = idx[r]
            if idx[r] < 63:
                bits |= 1 << idx[r]
            h_out[k, r] = hs[r]
            d_out[k, r] = ds[r]
            for c in range(n):
                G_out[k, r, c] = Gs[r, c]
        row_set[k] = bits
        p = rows if use_rows else 0
        G = G_out[k, :p]
        h = h_out[k, :p]
        H = M[k]
        xt = xdot_task[k]
        if not (
            _finite2(H)
            and _finite2(J)
            and _finite(xt)
            and _finite2(G)
            and _finite(h)
            and _finite(lo)
            and _finite(hi)
        ):
            continue
        A = A_all[: m + p]
        bu = bu_all[: n + m + p]
        bl = bl_all[: n + m + p]
        sense = sense_all[: n + m + p]
        for c in range(n):
            bu[c] = hi[c]
            bl[c] = lo[c]
        for r in range(m):
            for c in range(n):
                A[r, c] = J[r, c]
            bu[n + r] = xt[r]
            bl[n + r] = xt[r]
        for r in range(p):
            for c in range(n):
                A[m + r, c] = G[r, c]
            bu[n + m + r] = h[r]
        t0 = _now_ns()
        flag, iters = quadprog(
            H, f, A, bu, bl, sense, n, settings_address, xs, lam[: n + m + p], problem, result
        )
        if flag != 1 and flag != 2:
            continue
        if not _finite(xs):
            continue
        eq, bnd, ineq, act = point_residuals(xs, lo, hi, J, xt, G, h, ACTIVE_TOL)
        solve_ns[k] = _now_ns() - t0
        worst = max(eq, bnd, ineq)
        if not worst <= check_tol:
            continue
        for c in range(n):
            dq_cmd[k, c] = xs[c]
            lower_out[k, c] = lo[c]
            upper_out[k, c] = hi[c]
        n_active[k] = act.shape[0]
        for i in range(act.shape[0]):
            active_out[k, i] = act[i]
        iterations[k] = iters
        residual[k] = worst
        relaxed[k] = crossed.any()
        # ½ q̇ᵀ M q̇ in the order numpy evaluates `0.5 * dq @ M @ dq`
        ke = 0.0
        for j in range(n):
            s = 0.0
            for i in range(n):
                s += 0.5 * xs[i] * H[i, j]
            ke += s * xs[j]
        kinetic_energy[k] = ke
        done[k] = True
        count += 1
    return count


@njit
def _now_ns() -> int:
    """A monotonic clock for the per-cycle solve time (compiled code has no time.perf_counter)."""
    ts = np.zeros(2, dtype=np.int64)
    _clock_gettime(_CLOCK_MONOTONIC, ts.ctypes.data)
    return int(ts[0] * 1_000_000_000 + ts[1])


def _clock() -> tuple[Any, int]:
    import ctypes

    import llvmlite.binding as llvm
    from numba import types

    libc = ctypes.CDLL(None)
    llvm.add_symbol("clock_gettime", ctypes.cast(libc.clock_gettime, ctypes.c_void_p).value)
    return types.ExternalFunction("clock_gettime", types.intc(types.intc, types.intp)), 1


_clock_gettime, _CLOCK_MONOTONIC = _clock()
