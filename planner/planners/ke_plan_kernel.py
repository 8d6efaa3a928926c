"""One `ke-plan` cycle-layer cycle compiled as a whole: what `PlanTrackingPlanner.step` does on
its usual path (planner/planners/ke_plan.py), from the measured state and the plan to the
command and every number of the record.

It is `ke_qp_kernel.ke_qp_cycle` (the same bounds, damper rows, DAQP call, residuals and first
two fallbacks, built from the same compiled parts) with ke-plan's three differences:
- the platform feedforward: ẋ_task −= Rᵀ(ṗ + ω × (x_ref − p)) from the last two poses
  (`PlanTrackingPlanner.prepare`);
- with a usable plan the cost ½q̇ᵀ(M + diag w)q̇ − (w∘u)ᵀq̇, u = v_plan(t + Δt) + k_q(q_plan(t) − q)
  and w = φ max(self-motion inertia, floor) (`PlanTrackingPlanner.build_qp`);
- the fallbacks relax the task on the paper's cost alone (`PlanTrackingPlanner._relaxed`).

The kinetic energy of the record is ½q̇ᵀMq̇ (M, not the plan's cost). A cycle off that path
returns `NOT_DONE` and goes through the planner's general path (ke_plan_compiled.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline, njit_keeping_gil
from planner.planners.ke_qp_kernel import (
    DONE_BOUNDS_RELAXED,
    DONE_OK,
    DONE_SAFE_RELAXED,
    DONE_TASK_RELAXED,
    NOT_DONE,
    cycle_work,
    relaxed_fallbacks,
    solve_task_qp,
)
from planner.planners.ke_qp_parts import (
    _finite,
    _finite2,
    _is_identity,
    _now_ns,
    cycle_setup,
    write_command,
)
from planner.planners.plan_tracking_kernel import (
    plan_tracking_velocity,
    platform_motion_at,
    self_motion_inertia,
)
from planner.qp.solvers.residuals import ACTIVE_TOL, point_residuals
from planner.robot.frames import quat_matrix

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit
def _same_bits(a: FloatArray, b: FloatArray) -> bool:
    """a and b bit for bit (`prepare` compares the poses' bytes)."""
    ia = a.view(np.int64)
    ib = b.view(np.int64)
    same = True
    for i in range(ia.shape[0]):
        same = same and ia[i] == ib[i]
    return same


@njit
def _near_miss(
    xs: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    J: FloatArray,
    xt: FloatArray,
    G: FloatArray,
    h: FloatArray,
    accept: float,
) -> tuple[bool, float, IntArray]:
    """`KineticEnergyPlanner.solve_velocity`'s test of a solver error's point: xs (NaN, ±inf as
    0, as the error's result holds it) clipped to [lo, hi] in place; (accepted: task and rows
    met to `accept`, that residual, its active set)."""
    for i in range(xs.shape[0]):
        v = xs[i] if np.isfinite(xs[i]) else 0.0
        xs[i] = min(max(v, lo[i]), hi[i])  # np.clip's order: the lower bound, then the upper
    eq, _, ineq, act = point_residuals(xs, lo, hi, J, xt, G, h, ACTIVE_TOL)
    worst = max(eq, ineq)
    return worst <= accept, worst, act


@njit_inline
def ke_plan_cycle(
    q: FloatArray,
    dq: FloatArray,
    anchor: FloatArray,
    x_ref: FloatArray,
    xdot_ref: FloatArray,
    pk: FloatArray,
    before: FloatArray,
    has_prev: bool,
    M: FloatArray,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    accept_residual: float,
    plan: tuple[Any, ...],
    feedforward: tuple[Any, ...],
    work: tuple[Any, ...],
    out: tuple[Any, ...],
    u_out: FloatArray,
    k: int,
) -> int:
    """One cycle into slot k of `out` (ke_qp_kernel.block_out) and of `u_out` (the record's
    plan_velocity: u, or NaN without a plan); returns the code (ke_qp_kernel's codes).

    The arguments up to `relax_weight` are `ke_qp_cycle`'s (M = M(q)), `accept_residual` the
    planner's (a solver error's point clipped to the bounds is the command within it), and
    plan = (use, q_nodes, v_nodes, t0, h, t, dt, gain, phi, floor, cap): use the plan term;
    feedforward = (on, earlier pose, span_s): `on` when the setting is on and an earlier pose
    of a positive span exists (the term is skipped, as `prepare` skips it, when the two poses
    are the same bits)."""
    use_plan, q_nodes, v_nodes, t0_plan, h_plan, t_now, dt_plan, gain, phi, floor, cap = plan
    ff_on, ff_earlier, ff_span = feedforward
    code, xdot_task, G_out, h_out, solve_ns = out[0], out[5], out[9], out[10], out[18]
    J, f, xs = work[1], work[2], work[5]
    H = work[11]  # the relaxed QP's H scratch, free until a fallback: the plan's cost here
    code[k] = NOT_DONE
    if not _finite(ff_earlier):
        return NOT_DONE  # the general path names the field
    # ke-qp's QP data (M is its H: the finiteness of the plan's H is checked below)
    ready, lo, hi, crossed, safe_lo, safe_hi, p = cycle_setup(
        q,
        dq,
        anchor,
        x_ref,
        xdot_ref,
        pk,
        before,
        has_prev,
        M,
        np.bool_(False),  # not a literal: cycle_setup compiles once (ke_qp_parts)
        model,
        cycle,
        collision,
        work[18],  # its x and J are work's
        out,
        k,
    )
    if not ready:
        return NOT_DONE
    n = q.shape[0]
    xt = xdot_task[k]
    if ff_on and not _same_bits(ff_earlier, pk):
        moving = platform_motion_at(ff_earlier, pk, ff_span, x_ref)
        if _is_identity(pk):
            for i in range(3):
                xt[i] = xt[i] - moving[i]
        else:
            Rb = quat_matrix(pk[3:7])
            for i in range(3):
                xt[i] = xt[i] - (Rb[0, i] * moving[0] + Rb[1, i] * moving[1] + Rb[2, i] * moving[2])
    G = G_out[k, :p]
    h = h_out[k, :p]
    # the cost: the paper's (H = M, f = 0), plus the plan's term when there is a plan
    u = u_out[k]
    if use_plan:
        uk = plan_tracking_velocity(q_nodes, v_nodes, t0_plan, h_plan, t_now, dt_plan, gain, q)
        smi = self_motion_inertia(M, J, cap)
        for i in range(n):
            u[i] = uk[i]
            w = phi * max(smi[i], floor)
            f[i] = 0.0 - w * uk[i]
            for j in range(n):
                H[i, j] = M[i, j]
            H[i, i] = M[i, i] + w
    else:
        for i in range(n):
            u[i] = np.nan
            f[i] = 0.0
            for j in range(n):
                H[i, j] = M[i, j]
    if not (_finite2(H) and _finite(f) and _finite(xt)):
        return NOT_DONE
    t0 = _now_ns()
    flag, iters = solve_task_qp(H, f, J, xt, G, h, lo, hi, settings_address, work)
    done = NOT_DONE
    accepted = False
    if (flag == 1 or flag == 2) and _finite(xs):
        eq, bnd, ineq, act = point_residuals(xs, lo, hi, J, xt, G, h, ACTIVE_TOL)
        worst = max(eq, bnd, ineq)
        accepted = worst <= check_tol
    if not accepted and flag != -1:
        # the solver's error (no convergence, a point that misses, another exit): its point,
        # clipped to the bounds, is the command if it meets the constraints to accept_residual
        accepted, worst, act = _near_miss(xs, lo, hi, J, xt, G, h, accept_residual)
    if accepted:
        done = DONE_BOUNDS_RELAXED if crossed.any() else DONE_OK
    else:  # infeasible: the fallbacks on the paper's cost, in solve_velocity's order
        done, iters, worst, act, lo, hi = relaxed_fallbacks(
            M, J, xt, lo, hi, safe_lo, safe_hi, G, h, relax_weight, settings_address, check_tol,
            work,
        )  # fmt: skip
        if done == NOT_DONE:
            return NOT_DONE  # the last fallback (`infeasible`) stays on the general path
    solve_ns[k] = _now_ns() - t0
    write_command(xs, lo, hi, act, iters, worst, M, out, k)  # its kinetic energy: ½q̇ᵀMq̇
    code[k] = done
    return done


@njit_keeping_gil
def ke_plan_slot(
    q: FloatArray,
    dq: FloatArray,
    anchor: FloatArray,
    x_ref: FloatArray,
    xdot_ref: FloatArray,
    pose: FloatArray,
    before: FloatArray,
    has_prev: bool,
    M: FloatArray,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    accept_residual: float,
    plan: tuple[Any, ...],
    feedforward: tuple[Any, ...],
    out: tuple[Any, ...],
    u_out: FloatArray,
    k: int,
) -> tuple[int, int, int, float, int, int, float, float, int]:
    """`ke_plan_cycle` for one closed-loop cycle into slot k, and the slot's scalars (code,
    n_rows, row_set, min_clr, n_active, iterations, residual, kinetic_energy, solve_ns), as
    `ke_qp_kernel.ke_qp_slot` (arrays stay in the caller's outputs: no boxing per cycle).

    It keeps the interpreter lock (`njit_keeping_gil`): in `thread` mode a release of ~30 µs
    would give the re-plan worker the interpreter, and the cycle would wait up to the switch
    interval (0.25 ms) to get it back after the call."""
    work = cycle_work(q.shape[0], out[7].shape[1])
    code = ke_plan_cycle(
        q,
        dq,
        anchor,
        x_ref,
        xdot_ref,
        pose,
        before,
        has_prev,
        M,
        model,
        cycle,
        collision,
        settings_address,
        check_tol,
        relax_weight,
        accept_residual,
        plan,
        feedforward,
        work,
        out,
        u_out,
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


assert (DONE_OK, DONE_BOUNDS_RELAXED, DONE_TASK_RELAXED, DONE_SAFE_RELAXED) == (1, 2, 3, 4)
