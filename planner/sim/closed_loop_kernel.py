"""Many closed-loop `ke-qp` cycles in one compiled call: the reference x_ref(t_{k+1}) of the
waypoint path, the platform pose (the seeded drift or a recorded table), M(q) of the serial chain,
the cycle itself (planner/planners/ke_qp_kernel.py `ke_qp_cycle`) and the first-order servo
(those steps of the loop: planner/planners/closed_loop_parts.py, shared with `ke-alm`'s blocks,
planner/planners/ke_alm_kernel.py `ke_alm_block`).

Why: `simulate` spent about two thirds of a ke-qp cycle in Python around the one compiled cycle
call (the path and drift in floats, `CycleInput`, `pin.crba`, unboxing ~60 arrays of the kernel's
tables per call, the servo). Here those tables are unboxed once per block of cycles.
planner/sim/closed_loop_block.py builds the tables and the records.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit
from planner.planners.closed_loop_parts import (
    chain_mass,
    cycle_inputs,
    planner_memory,
    servo_step,
)
from planner.planners.ke_qp_kernel import NOT_DONE, cycle_work, ke_qp_cycle

FloatArray = NDArray[np.float64]


@njit
def ke_qp_block(
    k0: int,
    todo: int,
    dt: float,
    q0: FloatArray,
    dq0: FloatArray,
    anchor0: FloatArray,
    command_anchor: bool,
    before0: FloatArray,
    has_prev0: bool,
    path: tuple[Any, ...],
    pose_mode: int,
    drift: tuple[Any, ...],
    pose_table: FloatArray,
    servo: tuple[Any, ...],
    bodies: tuple[Any, ...],
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    out: tuple[Any, ...],
    inputs: tuple[Any, ...],
    q_next: FloatArray,
    dq_next: FloatArray,
) -> int:
    """Cycles k0, k0 + 1, … (up to `todo`) from the measured state q0, q̇0; the cycles done (all
    of them, or up to the first `ke_qp_cycle` does not finish: that one is left to the caller).

    Slot j of `out` (`block_out`) and of inputs = (q, q̇, x_ref, ẋ_ref, pose) (j, ·) is cycle
    k0 + j; q_next, q̇_next: the state after the last cycle done (the servo's), i.e. the measured
    state of the next cycle. anchor0: the previous command (`command_anchor`, the acceleration
    band's centre) and before0 the previous pose (read when `has_prev0`), the planner's memory.
    path = (starts, w0, delta, durations, waypoints) (`path_sample`); servo = (gain, decay) (n,);
    bodies = (mass, lever, inertia, armature) of the chain's bodies (`chain_mass.chain_bodies`);
    model, cycle, collision: `ke_qp_cycle`'s."""
    chain = model[0]
    pose_in = inputs[4]
    dq_cmd = out[1]
    n = q0.shape[0]
    work = cycle_work(n, out[7].shape[1])
    H = np.empty((n, n))
    for i in range(n):
        q_next[i] = q0[i]
        dq_next[i] = dq0[i]
    for j in range(todo):
        q, dq, x_ref, xdot_ref, pose = cycle_inputs(
            j, k0 + j, dt, q_next, dq_next, path, pose_mode, drift, pose_table, inputs
        )
        anchor, before, has_prev = planner_memory(
            j, anchor0, command_anchor, before0, has_prev0, dq_cmd, pose_in, dq, pose
        )
        chain_mass(q, chain, bodies, H)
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
            j,
        )
        if code == NOT_DONE:
            return j
        servo_step(q, dq, dq_cmd[j], dt, servo, q_next, dq_next)
    return todo


@njit
def block_inputs(b: int, n: int) -> tuple[Any, ...]:
    """The per-cycle inputs of `ke_qp_block` for b cycles (their rows are the records' vectors)."""
    return (
        np.empty((b, n)),
        np.empty((b, n)),
        np.empty((b, 3)),
        np.empty((b, 3)),
        np.empty((b, 7)),
    )
