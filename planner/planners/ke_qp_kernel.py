"""One `ke-qp` control cycle compiled as a whole: what `KineticEnergyPlanner.step` does on its
usual path, from the measured state to the command and every number of the record.

`ke_qp_cycle` runs, for one cycle, the platform frames and task velocity of
`VelocityPlannerBase.prepare`, the joint bounds (`velocity_bounds._bounds`) and the collision
rows (`collision_kernel.damper_into`'s steps, into preallocated scratch): `ke_qp_parts.cycle_setup`;
then (`solve_cycle`) QP (21) handed to DAQP's C entry point as `DaqpSolver` hands it to the
wrapper (`daqp_direct.quadprog`), its residuals and active set
(`residuals.point_residuals_into`), and the first two fallbacks of
`KineticEnergyPlanner.solve_velocity` (the task moved into the cost, then also the acceleration
limit dropped). The end-effector position and Jacobian come from the serial chain
(planner/robot/chain_frames.py); M(q) is pinocchio's, computed by the caller. Nothing is
allocated per cycle.

A cycle off that path (a pair the compiled distance cannot answer, QP data not finite, a solver
exit the fallbacks do not cover, a point that misses the constraints) returns `NOT_DONE` and is
left to the planner's general path, which handles every case.

Callers: the closed loop's per-cycle step (`ke_qp_slot`, through
planner/planners/ke_qp_compiled.py) and compiled block (planner/sim/closed_loop_kernel.py); the
block loop of a batched open-loop replay (open_loop_kernel.py) calls its two halves itself. So
all give the same records bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline
from planner.planners.ke_qp_parts import (
    _finite,
    _finite2,
    cycle_setup,
    now_ns_into,
    relaxed_cost,
    setup_work,
    write_command,
)
from planner.qp.solvers.daqp_direct import RESULT_WORDS, quadprog
from planner.qp.solvers.daqp_workspace import WORKSPACE_WORDS
from planner.qp.solvers.residuals import ACTIVE_TOL, point_residuals_into

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

NOT_DONE = 0
DONE_OK = 1
DONE_BOUNDS_RELAXED = 2
"""QP (21) solved, but a joint's limits crossed and were pinned (`VelocityBounds.relaxed`)."""
DONE_TASK_RELAXED = 3
"""QP (21) infeasible; the task in the cost (fallback 1 of `solve_velocity`)."""
DONE_SAFE_RELAXED = 4
"""Fallback 2: the task in the cost and the acceleration limit dropped; the record's bounds are
the velocity ∩ position interval."""

_ROWS_LOWER = -1e30
"""The lower side of a damper row for DAQP (`DaqpSolver` passes the same)."""


@njit
def cycle_work(n: int, max_rows: int) -> tuple[Any, ...]:
    """Scratch arrays of `ke_qp_cycle` for a robot of n joints and up to `max_rows` damper rows
    (made once per block or call: the QP's data are views of them, no allocation per QP)."""
    m = 3
    cap = n + m + max_rows
    x = np.empty(3)
    J = np.empty((m, n))
    sense_task = np.zeros(cap, dtype=np.intc)
    sense_task[n : n + m] = 5
    bl = np.empty(cap)
    bl[n + m :] = _ROWS_LOWER
    bl_relaxed = np.empty(n + max_rows)
    bl_relaxed[n:] = _ROWS_LOWER
    return (
        x,
        J,
        np.zeros(n),  # f of QP (21)
        np.zeros(10, dtype=np.int64),  # DAQP problem words
        np.zeros(RESULT_WORDS, dtype=np.int64),  # DAQP result words
        np.empty(n),  # x of the solve
        np.empty(cap),  # multipliers
        np.empty((m + max_rows, n)),  # A of QP (21)
        np.empty(cap),  # bupper of QP (21)
        bl,  # blower of QP (21)
        sense_task,
        np.empty((n, n)),  # H of the relaxed QP
        np.empty(n),  # f of the relaxed QP
        np.empty(n + max_rows),  # bupper of the relaxed QP
        bl_relaxed,
        np.zeros(n + max_rows, dtype=np.intc),  # sense of the relaxed QP (no equalities)
        np.empty((0, n)),  # no task rows (the relaxed QP's J in the residuals)
        np.empty(0),
        setup_work(x, J, max_rows),  # cycle_setup's (x and J again)
        np.empty(2 * n + max_rows, dtype=np.bool_),  # point_residuals_into's flags
        np.zeros(2, dtype=np.int64),  # the clock's timespec
        np.empty(2 * n + max_rows, dtype=np.int64),  # a relaxed QP's active set
        np.zeros(WORKSPACE_WORDS, dtype=np.int64),  # a daqp workspace, when a block sets one up
    )


@njit
def block_out(b: int, n: int, max_rows: int) -> tuple[Any, ...]:
    """The outputs of `ke_qp_cycle` for `b` cycles (see there)."""
    return (
        np.zeros(b, dtype=np.int64),  # code
        np.empty((b, n)),  # dq_cmd
        np.empty((b, n)),  # lower
        np.empty((b, n)),  # upper
        np.empty((b, 3)),  # x in the world frame
        np.empty((b, 3)),  # xdot_task
        np.zeros(b, dtype=np.int64),  # n_rows
        np.empty((b, max_rows), dtype=np.int64),  # row_idx
        np.zeros(b, dtype=np.int64),  # row_set
        np.empty((b, max_rows, n)),  # G
        np.empty((b, max_rows)),  # h
        np.empty((b, max_rows)),  # d
        np.empty(b),  # min_clr
        np.zeros(b, dtype=np.int64),  # n_active
        np.empty((b, 2 * n + max_rows), dtype=np.int64),  # active
        np.zeros(b, dtype=np.int64),  # iterations
        np.empty(b),  # residual
        np.empty(b),  # kinetic_energy
        np.zeros(b, dtype=np.int64),  # solve_ns
    )


@njit
def _solve_relaxed(
    H: FloatArray,
    J: FloatArray,
    xt: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    G: FloatArray,
    h: FloatArray,
    w: float,
    settings_address: int,
    check_tol: float,
    work: tuple[Any, ...],
) -> tuple[bool, int, float, IntArray]:
    """`KineticEnergyPlanner._relaxed` QP solved as `DaqpSolver.solve` solves it: ½ q̇ᵀ(H + w
    JᵀJ)q̇ − w ẋᵀJ q̇ within the bounds and rows. (accepted, iterations, residual, active: a
    view of work's scratch, valid until the next solve); the point in work's x."""
    _, _, _, problem, result, xs, lam, _, _, _, _, Hr, fr, bu_all, bl_all, sense_all, J0, x0 = work[
        :18
    ]
    flags, active, workspace = work[19], work[21], work[22]
    n = H.shape[0]
    p = G.shape[0]
    relaxed_cost(H, J, xt, w, Hr, fr)
    bu = bu_all[: n + p]
    bl = bl_all[: n + p]
    for c in range(n):
        bu[c] = hi[c]
        bl[c] = lo[c]
    for r in range(p):
        bu[n + r] = h[r]
    if not (_finite2(Hr) and _finite(fr)):
        return False, 0, 0.0, active[:0]
    flag, iters = quadprog(
        Hr,
        fr,
        G,
        bu,
        bl,
        sense_all[: n + p],
        n,
        settings_address,
        xs,
        lam[: n + p],
        problem,
        result,
        workspace,
    )
    if (flag != 1 and flag != 2) or not _finite(xs):
        return False, 0, 0.0, active[:0]
    eq, bnd, ineq, count = point_residuals_into(xs, lo, hi, J0, x0, G, h, ACTIVE_TOL, flags, active)
    worst = max(eq, bnd, ineq)
    return worst <= check_tol, iters, worst, active[:count]


@njit_inline
def solve_task_qp(
    H: FloatArray,
    f: FloatArray,
    J: FloatArray,
    xt: FloatArray,
    G: FloatArray,
    h: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    settings_address: int,
    work: tuple[Any, ...],
) -> tuple[int, int]:
    """QP (21) with cost ½q̇ᵀHq̇ + fᵀq̇: J q̇ = ẋ_task, G q̇ ≤ h and lo ≤ q̇ ≤ hi, stacked into
    work's arrays and solved by daqp; (exit flag, iterations), the point in work's x."""
    problem, result, xs, lam, A_all, bu_all, bl_all, sense_all = work[3:11]
    n = H.shape[0]
    m = J.shape[0]
    p = G.shape[0]
    A = A_all[: m + p]
    bu = bu_all[: n + m + p]
    bl = bl_all[: n + m + p]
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
    return quadprog(
        H,
        f,
        A,
        bu,
        bl,
        sense_all[: n + m + p],
        n,
        settings_address,
        xs,
        lam[: n + m + p],
        problem,
        result,
        work[22],
    )


@njit
def relaxed_fallbacks(
    H: FloatArray,
    J: FloatArray,
    xt: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    safe_lo: FloatArray,
    safe_hi: FloatArray,
    G: FloatArray,
    h: FloatArray,
    w: float,
    settings_address: int,
    check_tol: float,
    work: tuple[Any, ...],
) -> tuple[int, int, float, IntArray, FloatArray, FloatArray]:
    """After an infeasible QP (21), `solve_velocity`'s fallbacks in order: the task relaxed
    within the bounds, then within the safe bounds; (code, iterations, residual, active, the
    bounds the point keeps), code NOT_DONE when neither is accepted (the general path's
    `infeasible`)."""
    ok, iters, worst, act = _solve_relaxed(
        H, J, xt, lo, hi, G, h, w, settings_address, check_tol, work
    )
    if ok:
        return DONE_TASK_RELAXED, iters, worst, act, lo, hi
    ok, iters, worst, act = _solve_relaxed(
        H, J, xt, safe_lo, safe_hi, G, h, w, settings_address, check_tol, work
    )
    return (DONE_SAFE_RELAXED if ok else NOT_DONE), iters, worst, act, safe_lo, safe_hi


@njit
def ke_qp_cycle(
    q: FloatArray,
    dq: FloatArray,
    anchor: FloatArray,
    x_ref: FloatArray,
    xdot_ref: FloatArray,
    pk: FloatArray,
    before: FloatArray,
    has_prev: bool,
    H: FloatArray,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    work: tuple[Any, ...],
    out: tuple[Any, ...],
    k: int,
) -> int:
    """One cycle from the measured q, q̇ (n,), the acceleration band's centre `anchor` (n,), x_ref,
    ẋ_ref (3,) in the world frame, the platform pose `pk` and the one before it (`before`, used
    when `has_prev`), and H = M(q); writes slot k of `out` (`block_out`) and returns its code:
    `cycle_setup`, then `solve_cycle` (a block loop calls the two itself, open_loop_kernel.py).

    model = (chain arrays (6), ee joint, ee point in its frame);
    cycle = (q_min, q_max, dq_max, ddq_max, dt, braking, margin_s, kp);
    collision = (use_rows, feedforward, shapes, prisms, damper, ddq_max, n_fixed);
    out = (code, dq_cmd, lower, upper, x_world, xdot_task, n_rows, row_idx, row_set, G, h, d,
    min_clr, n_active, active, iterations, residual, kinetic_energy, solve_ns), the cycles first
    (row_set: the kept rows as a bit set, when there are at most 63 rows)."""
    out[0][k] = NOT_DONE
    ready, lo, hi, crossed, safe_lo, safe_hi, p = cycle_setup(
        q, dq, anchor, x_ref, xdot_ref, pk, before, has_prev, H, np.bool_(False), model, cycle,
        collision, work[18], out, k,
    )  # fmt: skip
    if not ready:
        return NOT_DONE
    return solve_cycle(
        H, lo, hi, crossed, safe_lo, safe_hi, p, settings_address, check_tol, relax_weight,
        work, out, k,
    )  # fmt: skip


@njit
def solve_cycle(
    H: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    crossed: NDArray[np.bool_],
    safe_lo: FloatArray,
    safe_hi: FloatArray,
    p: int,
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    work: tuple[Any, ...],
    out: tuple[Any, ...],
    k: int,
) -> int:
    """The second half of `ke_qp_cycle`, after `cycle_setup` made slot k's QP data (the bounds
    and rows it returned, the end effector's J in `work`): QP (21) solved, checked, the
    fallbacks after an infeasible one, slot k written; returns its code.

    What it calls on the usual path is inlined (`njit_inline`; the fallbacks, rare, are a call)
    and nothing is allocated (the active set goes straight into `out`, a relaxed QP's into
    work's scratch): a compiled call copies every array it is given (~7 words each) and
    updates its reference count on entry and exit."""
    J, f, xs, flags, clock = work[1], work[2], work[5], work[19], work[20]
    code, xdot_task, G_out, h_out, active_out, solve_ns = (
        out[0], out[5], out[9], out[10], out[14], out[18],
    )  # fmt: skip
    xt = xdot_task[k]
    G = G_out[k, :p]
    h = h_out[k, :p]
    t0 = now_ns_into(clock)
    flag, iters = solve_task_qp(H, f, J, xt, G, h, lo, hi, settings_address, work)
    if flag == 1 or flag == 2:
        if not _finite(xs):
            return NOT_DONE
        act_k = active_out[k]
        eq, bnd, ineq, n_act = point_residuals_into(
            xs, lo, hi, J, xt, G, h, ACTIVE_TOL, flags, act_k
        )
        worst = max(eq, bnd, ineq)
        if not worst <= check_tol:
            return NOT_DONE  # the general path's acceptance test of a near miss
        pinned = False  # crossed.any(), without the call
        for c in range(crossed.shape[0]):
            pinned = pinned or crossed[c]
        done = DONE_BOUNDS_RELAXED if pinned else DONE_OK
        act = act_k[:n_act]
    elif flag == -1:  # infeasible: the fallbacks, in solve_velocity's order
        done, iters, worst, act, lo, hi = relaxed_fallbacks(
            H, J, xt, lo, hi, safe_lo, safe_hi, G, h, relax_weight, settings_address, check_tol,
            work,
        )  # fmt: skip
        if done == NOT_DONE:
            return NOT_DONE  # the last fallback (`infeasible`) stays on the general path
    else:
        return NOT_DONE
    solve_ns[k] = now_ns_into(clock) - t0
    write_command(xs, lo, hi, act, iters, worst, H, out, k)
    code[k] = done
    return done


@njit
def ke_qp_slot(
    q: FloatArray,
    dq: FloatArray,
    anchor: FloatArray,
    x_ref: FloatArray,
    xdot_ref: FloatArray,
    pose: FloatArray,
    before: FloatArray,
    has_prev: bool,
    H: FloatArray,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    out: tuple[Any, ...],
    k: int,
) -> tuple[int, int, int, float, int, int, float, float, int]:
    """`ke_qp_cycle` for one closed-loop cycle into slot k of `out`, and the slot's scalars
    (code, n_rows, row_set, min_clr, n_active, iterations, residual, kinetic_energy, solve_ns).

    The arrays stay in `out`, made by the caller for many cycles: a compiled function that
    returns an array pays about a microsecond to box each one, scalars cost nothing; its scratch
    arrays are made here (cheaper than unboxing them from the caller)."""
    work = cycle_work(q.shape[0], out[7].shape[1])
    code = ke_qp_cycle(
        q,
        dq,
        anchor,
        x_ref,
        xdot_ref,
        pose,
        before,
        has_prev,
        H,
        model,
        cycle,
        collision,
        settings_address,
        check_tol,
        relax_weight,
        work,
        out,
        k,
    )
    return (
        code,
        out[6][k],
        out[8][k],
        out[12][k],
        out[13][k],
        out[15][k],
        out[16][k],
        out[17][k],
        out[18][k],
    )
