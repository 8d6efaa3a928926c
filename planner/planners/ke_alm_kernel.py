"""One `ke-alm` control cycle compiled as a whole: `ke-qp`'s compiled cycle (ke_qp_kernel.py) with
the paper's PHR-ALM (planner/qp/solvers/alm_kernel.py) in place of DAQP.

The same steps as `KineticEnergyPlanner.step` with an `ALMSolver` (inner "newton"): the cycle's
QP data (`ke_qp_parts.cycle_setup`), QP (21) solved from the solver's warm-start memory; a solve
that does not converge keeps its point when that meets the constraints to `accept_residual`
(`solve_velocity`'s rule), else the fallbacks in `solve_velocity`'s order (the task in the cost,
then also the acceleration limit dropped), each an ALM solve from the memory the one before left
(none after a failed solve: `ALMSolver.reset`). The memory to keep after the cycle is written to
`memory_out`'s slot.

`ke_alm_block` runs many closed-loop cycles in one call (the path, the platform pose, M(q) and
the servo of planner/planners/closed_loop_parts.py, as `ke-qp`'s blocks,
planner/sim/closed_loop_kernel.py), carrying the memory from cycle to cycle exactly as the
caller's commit after each cycle would, and returns the memory to commit after the last one
done (planner/planners/ke_alm_compiled.py commits it); or the one cycle the caller gives
(`CompiledKeAlm.step`, another pose source or an open-loop replay). A cycle that returns
`NOT_DONE` (a case `alm_solve` leaves to the Python solver, the last fallback, or any of
`ke_qp_kernel`'s) ends the call; the memory committed is that of the cycles before it, so the
general path runs it from the memory the per-cycle path would give it.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline
from planner.planners.closed_loop_parts import (
    POSE_GIVEN,
    chain_mass,
    cycle_inputs,
    planner_memory,
    servo_step,
)
from planner.planners.ke_qp_kernel import (
    DONE_BOUNDS_RELAXED,
    DONE_OK,
    DONE_SAFE_RELAXED,
    DONE_TASK_RELAXED,
    NOT_DONE,
)
from planner.planners.ke_qp_parts import (
    _finite,
    _finite2,
    _now_ns,
    cycle_setup,
    relaxed_cost,
    setup_work,
    write_command,
)
from planner.qp.solvers.alm_kernel import (
    ALM_FAILED,
    ALM_OK,
    ALM_UNCOVERED,
    alm_solve,
)
from planner.qp.solvers.residuals import ACTIVE_TOL, point_residuals

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_NO_MEMORY = cast("tuple[int, int, int]", (np.int64(-1),) * 3)
"""The shape of an `ALMSolver` without warm-start memory (its `_shape` None). numpy integers, not
Python ints: numba types a global tuple of Python ints as literals, and `alm_solve` was then
compiled a second time for that one argument (16 s of a cold compile)."""


@njit
def memory_out(b: int, n: int, max_rows: int) -> tuple[FloatArray, FloatArray]:
    """The solver's memory after each of `b` cycles: multipliers (m + 2n + rows), q̇ (n)."""
    return np.empty((b, 3 + 2 * n + max_rows)), np.empty((b, n))


# inlined into its one caller, `ke_alm_block`: compiled on its own too, it was optimised and
# turned into machine code twice (once by itself, once inside the wrapper; ~25 % of ke-alm's
# cold compile)
@njit_inline
def ke_alm_cycle(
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
    settings: tuple[float, ...],
    memory: tuple[FloatArray, tuple[int, int, int], float, FloatArray],
    accept_residual: float,
    relax_weight: float,
    out: tuple[Any, ...],
    memory_slots: tuple[FloatArray, FloatArray],
    k: int,
) -> tuple[int, int, int, float]:
    """One cycle into slot k of `out` (`ke_qp_kernel.block_out`; the arguments as
    `ke_qp_kernel.ke_qp_cycle`'s), from the solver's memory (y, (m, n, p) or `_NO_MEMORY`, ρ,
    q̇ or an empty array); (code, memory kept (1) or forgotten (0), its m and ρ); the memory's
    y and q̇ are in slot k of `memory_slots`."""
    n = q.shape[0]
    x = np.empty(3)
    J = np.empty((3, n))
    scratch = setup_work(x, J, out[7].shape[1])
    code = out[0]
    code[k] = NOT_DONE
    ready, lo, hi, crossed, safe_lo, safe_hi, p = cycle_setup(
        q, dq, anchor, x_ref, xdot_ref, pk, before, has_prev, H, np.bool_(False), model, cycle,
        collision, scratch, out, k,
    )  # fmt: skip
    if not ready:
        return NOT_DONE, 0, 0, 0.0
    xt = out[5][k]
    G = out[9][k, :p]
    h = out[10][k, :p]
    y_slot = memory_slots[0][k]
    x_slot = memory_slots[1][k]
    xs = np.empty(n)
    no_x = np.empty(0)
    f = np.zeros(n)
    y_prev, shape_prev, rho_prev, x_prev = memory
    t0 = _now_ns()
    status, outer, _, rho, eq, bnd, ineq, act = alm_solve(
        H, f, J, xt, lo, hi, G, h, settings, y_prev, shape_prev, rho_prev, x_prev, xs, x_slot,
        y_slot,
    )  # fmt: skip
    if status == ALM_UNCOVERED:
        return NOT_DONE, 0, 0, 0.0
    done = NOT_DONE
    kept = 0
    m_kept = 3
    worst = 0.0
    if status == ALM_OK:
        done = DONE_BOUNDS_RELAXED if crossed.any() else DONE_OK
        kept = 1
        worst = max(eq, bnd, ineq)
    elif status == ALM_FAILED:
        # `solve_velocity`: the point of a solve that stops short, clipped, when it meets the
        # constraints to accept_residual (the solver has forgotten its memory)
        for c in range(n):
            xs[c] = min(max(xs[c], lo[c]), hi[c])
        eq, _, ineq, act = point_residuals(xs, lo, hi, J, xt, G, h, ACTIVE_TOL)
        worst = max(eq, ineq)
        if worst <= accept_residual:
            done = DONE_BOUNDS_RELAXED if crossed.any() else DONE_OK
    if done == NOT_DONE:  # infeasible or failed: the task in the cost
        Hr = np.empty((n, n))
        fr = np.empty(n)
        relaxed_cost(H, J, xt, relax_weight, Hr, fr)
        if not (_finite2(Hr) and _finite(fr)):
            return NOT_DONE, 0, 0, 0.0
        J0 = np.empty((0, n))
        x0 = np.empty(0)
        m_kept = 0
        for level in range(2):
            if level == 1:
                lo, hi = safe_lo, safe_hi  # also the acceleration limit dropped
            status, outer, _, rho, eq, bnd, ineq, act = alm_solve(
                Hr, fr, J0, x0, lo, hi, G, h, settings, y_prev[:0], _NO_MEMORY, 0.0, no_x, xs,
                x_slot, y_slot,
            )  # fmt: skip
            if status == ALM_UNCOVERED:
                return NOT_DONE, 0, 0, 0.0
            if status == ALM_OK:
                done = DONE_TASK_RELAXED if level == 0 else DONE_SAFE_RELAXED
                kept = 1
                worst = max(eq, bnd, ineq)
                break
        if done == NOT_DONE:
            return NOT_DONE, 0, 0, 0.0  # the last fallback (`infeasible`): the general path
    out[18][k] = _now_ns() - t0
    write_command(xs, lo, hi, act, outer, worst, H, out, k)
    code[k] = done
    return done, kept, m_kept, rho


MEMORY_KEPT = -2
"""`ke_alm_block`'s memory source when the cycles done left the solver's memory as it was (none
done, or a solver that is not warm and forgot nothing)."""
MEMORY_RESET = -1
"""… when the last of them that changed it made the solver forget it (`ALMSolver.reset`)."""


@njit
def ke_alm_block(
    q0: FloatArray,
    dq0: FloatArray,
    anchor0: FloatArray,
    x_ref0: FloatArray,
    xdot_ref0: FloatArray,
    pose0: FloatArray,
    before0: FloatArray,
    has_prev0: bool,
    H0: FloatArray,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings: tuple[float, ...],
    memory: tuple[FloatArray, tuple[int, int, int], float, FloatArray],
    accept_residual: float,
    relax_weight: float,
    out: tuple[Any, ...],
    memory_slots: tuple[FloatArray, FloatArray],
    slot0: int,
    loop: tuple[Any, ...],
) -> tuple[int, int, int, float, int, int, float, float, int, int, int, int, int, float]:
    """Closed-loop `ke-alm` cycles into slots slot0, slot0 + 1, … of `out` and `memory_slots`,
    the solver's memory carried from cycle to cycle as `CompiledKeAlm` commits it after each.

    loop = (k0, todo, dt, command_anchor, path, pose_mode, drift, pose_table, servo, bodies,
    inputs, q_next, q̇_next): `ke_qp_block`'s arguments of those names (cycles k0 … from the
    state q0, q̇0, anchor0 the previous command, before0 the previous pose), then x_ref0, ẋ_ref0,
    pose0 and H0 are not read. With pose_mode `POSE_GIVEN`: the one cycle (todo 1) whose q0, q̇0,
    anchor0 (the band's centre: command_anchor True), x_ref0, ẋ_ref0, pose0, before0 and H0 = M(q)
    the caller gives (`CompiledKeAlm.step`; no servo). One compiled entry for both, so the ALM
    chain, the largest compile of the planner, is compiled once.

    Returns the scalars of the last slot run (`ke_qp_slot`'s nine: its code is NOT_DONE when
    that cycle is left to the caller), the cycles done, and the memory to commit after them:
    (source, m, p, ρ), source a slot (y = memory_slots[0][source, : m + 2n + p], q̇ =
    memory_slots[1][source]), `MEMORY_RESET` or `MEMORY_KEPT`."""
    k0, todo, dt, command_anchor, path, pose_mode, drift, pose_table, servo, bodies = loop[:10]
    inputs, q_next, dq_next = loop[10:]
    chain = model[0]
    use_rows = collision[0]
    warm = settings[11] != 0.0
    pose_in = inputs[4]
    dq_cmd = out[1]
    n = q0.shape[0]
    given = pose_mode == POSE_GIVEN
    H = H0 if given else np.empty((n, n))
    if not given:
        for i in range(n):
            q_next[i] = q0[i]
            dq_next[i] = dq0[i]
    y_prev, shape_prev, rho_prev, x_prev = memory
    source = MEMORY_KEPT
    m_out = p_out = 0
    done = 0
    slot = slot0
    for j in range(todo):
        slot = slot0 + j
        if given:
            q, dq, x_ref, xdot_ref, pose = q0, dq0, x_ref0, xdot_ref0, pose0
        else:
            q, dq, x_ref, xdot_ref, pose = cycle_inputs(
                j, k0 + j, dt, q_next, dq_next, path, pose_mode, drift, pose_table, inputs
            )
            chain_mass(q, chain, bodies, H)
        anchor, before, has_prev = planner_memory(
            j, anchor0, command_anchor, before0, has_prev0, dq_cmd, pose_in, dq, pose
        )
        code, kept, m_kept, rho = ke_alm_cycle(
            q, dq, anchor, x_ref, xdot_ref, pose, before, has_prev, H, model, cycle, collision,
            settings, (y_prev, shape_prev, rho_prev, x_prev), accept_residual, relax_weight, out,
            memory_slots, slot,
        )  # fmt: skip
        if code == NOT_DONE:
            break
        done += 1
        # `CompiledKeAlm.commit` of this cycle, for the next one
        if not kept:
            source = MEMORY_RESET
            y_prev, shape_prev, rho_prev, x_prev = y_prev[:0], _NO_MEMORY, settings[1], x_prev[:0]
        elif warm:
            source, m_out, p_out = slot, m_kept, out[6][slot] if use_rows else 0
            y_prev = memory_slots[0][slot][: m_out + 2 * n + p_out]
            shape_prev = (m_out, n, p_out)
            rho_prev = rho
            x_prev = memory_slots[1][slot]
        if not given:
            servo_step(q, dq, dq_cmd[j], dt, servo, q_next, dq_next)
    return (
        out[0][slot],
        out[6][slot],
        out[8][slot],
        out[12][slot],
        out[13][slot],
        out[15][slot],
        out[16][slot],
        out[17][slot],
        out[18][slot],
        done,
        source,
        m_out,
        p_out,
        rho_prev,
    )
