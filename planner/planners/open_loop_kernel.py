"""The compiled loop of a batched open-loop replay of `ke-qp` (planner/planners/open_loop.py):
`ke_qp_kernel.ke_qp_cycle` (its two halves, `cycle_setup` and `solve_cycle`) for every cycle of
a block, each from its recorded state, with the pose of the cycle before as the dampers' memory,
and M(q) from the chain's bodies (`chain_mass.mass_matrix_into`: pinocchio's `crba` to rounding,
without a Python call per cycle) on the joint frames `cycle_setup` then uses.

A cycle off the compiled path has code `NOT_DONE` and is left to the cycle-by-cycle path, which
handles every case.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline, unowned
from planner.planners.ke_qp_kernel import NOT_DONE, cycle_work, solve_cycle
from planner.planners.ke_qp_parts import cycle_setup
from planner.qp.solvers.daqp_workspace import workspace_free, workspace_setup
from planner.robot.chain_frames import chain_frames_into
from planner.robot.chain_mass import mass_matrix_into

FloatArray = NDArray[np.float64]

_setup_here = njit_inline(getattr(cycle_setup, "py_func", cycle_setup))
_solve_here = njit_inline(getattr(solve_cycle, "py_func", solve_cycle))
"""`cycle_setup` and `solve_cycle` compiled into `_block_cycles` itself (numba IR inlining), for
this loop only (their other callers keep the compiled calls). Why: numba passes an array as its
~7 words one by one, and the two halves take ~150 arrays (the tables, the scratch, the outputs):
~1,800 moves a cycle just to make the two calls, ~0.3 µs, and inlined, the tables' loads are
hoisted out of the loop. Measured: 9.6–9.9 → 8.1–8.4 µs a cycle (a standalone loop over the
recorded Bridge-I states, best of 10, interleaved, load 7.6–10), the records bit for bit the
same. The cost is compile time: the two bodies are compiled once more, here (a first batched
replay after the warm-up, from an empty cache: 12.0 → 20.6 s CPU)."""


@njit
def open_loop_block(
    q: FloatArray,
    dq: FloatArray,
    x_ref: FloatArray,
    xdot_ref: FloatArray,
    pose: FloatArray,
    prev_pose: FloatArray,
    bodies: tuple[Any, ...],
    first_has_prev: bool,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    out: tuple[Any, ...],
) -> int:
    """Cycles k of the block (q, dq, x_ref, xdot_ref, pose: (N, ·)), the paper's acceleration
    band (centred on the measured q̇); `prev_pose` the pose of the cycle before the block, used
    when `first_has_prev`; bodies = (mass, lever, inertia, armature) of the chain's bodies
    (`chain_mass.chain_bodies`). `out`: `ke_qp_kernel.block_out` for N cycles. Returns how many
    cycles were done."""
    n = q.shape[1]
    work = cycle_work(n, out[7].shape[1])
    H = np.empty((n, n))
    return _block_cycles(
        (q, dq, x_ref, xdot_ref, pose, prev_pose, H), bodies, first_has_prev, model, cycle,
        collision, settings_address, check_tol, relax_weight, work, out,
    )  # fmt: skip


@njit
def _block_cycles(
    states: tuple[Any, ...],
    bodies: tuple[Any, ...],
    first_has_prev: bool,
    model: tuple[Any, ...],
    cycle: tuple[Any, ...],
    collision: tuple[Any, ...],
    settings_address: int,
    check_tol: float,
    relax_weight: float,
    work: tuple[Any, ...],
    out: tuple[Any, ...],
) -> int:
    """`open_loop_block`'s loop, over its arrays and `ke_qp_kernel.cycle_work`'s.

    The loop runs `ke_qp_cycle`'s two halves itself (inlined, above), on the tables unpacked once
    per block, over `unowned` views (planner/jit.py): the compiled code updates the reference
    count of every array it handles, atomically (~150 arrays a cycle for the two halves), and on
    those views an update is a null test. The views point into this function's arguments, which
    the caller holds until it returns."""
    q, dq, x_ref, xdot_ref, pose, prev_pose, H = unowned(states)
    bodies, model, cycle, collision = unowned((bodies, model, cycle, collision))
    work, out = unowned((work, out))
    mass, lever, inertia, armature = bodies
    parent, place_R, place_p, axis, prismatic, support = model[0]
    N, n = q.shape
    scratch = work[18]
    Rj, pj, fM, fL, flp = scratch[2:7]
    code = out[0]
    count = 0
    # one daqp workspace for the block's QPs (the largest: n bounds, 3 task rows, every damper
    # row), each solved from the state daqp_quadprog gives it (daqp_workspace.py)
    workspace_setup(work[22], n, work[8].shape[0], settings_address)
    for k in range(N):
        has_prev = first_has_prev if k == 0 else True
        before = prev_pose if k == 0 else pose[k - 1]
        qk = q[k]
        code[k] = NOT_DONE
        # the joint frames once, for M(q) and for the cycle (cycle_setup's `frames_given`)
        chain_frames_into(qk, parent, place_R, place_p, axis, prismatic, Rj, pj, fM, fL, flp)
        mass_matrix_into(
            Rj, pj, parent, axis, prismatic, support, mass, lever, inertia, armature, H
        )
        ready, lo, hi, crossed, safe_lo, safe_hi, p = _setup_here(
            qk, dq[k], dq[k], x_ref[k], xdot_ref[k], pose[k], before, has_prev, H,
            np.bool_(True), model, cycle, collision, scratch, out, k,
        )  # fmt: skip
        if not ready:
            continue
        done = _solve_here(
            H, lo, hi, crossed, safe_lo, safe_hi, p, settings_address, check_tol, relax_weight,
            work, out, k,
        )  # fmt: skip
        if done != NOT_DONE:
            count += 1
    workspace_free(work[22])
    return count
