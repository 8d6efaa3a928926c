"""The compiled loop of a batched open-loop replay of `ke-qp` (planner/planners/open_loop.py):
`ke_qp_kernel.ke_qp_cycle` (its two halves, `cycle_setup` and `solve_cycle`) for every cycle of
a block, each from its recorded state, with the pose of the cycle before as the dampers' memory;
and M(q) of the block's states (`mass_matrices`: pinocchio's `crba` to rounding, without a
Python call per cycle).

A cycle off the compiled path has code `NOT_DONE` and is left to the cycle-by-cycle path, which
handles every case.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, unowned
from planner.planners.ke_qp_kernel import NOT_DONE, cycle_work, solve_cycle
from planner.planners.ke_qp_parts import cycle_setup
from planner.qp.solvers.daqp_workspace import workspace_free, workspace_setup
from planner.robot.chain_frames import chain_frames_into
from planner.robot.chain_mass import mass_matrix_into

FloatArray = NDArray[np.float64]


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
    relax_weight: float,
    out: tuple[Any, ...],
) -> int:
    """Cycles k of the block (q, dq, x_ref, xdot_ref, pose: (N, ·); M (N, n, n)), the paper's
    acceleration band (centred on the measured q̇); `prev_pose` the pose of the cycle before the
    block, used when `first_has_prev`. `out`: `ke_qp_kernel.block_out` for N cycles. Returns how
    many cycles were done."""
    work = cycle_work(q.shape[1], out[7].shape[1])
    return _block_cycles(
        (q, dq, x_ref, xdot_ref, pose, prev_pose, M), first_has_prev, model, cycle, collision,
        settings_address, check_tol, relax_weight, work, out,
    )  # fmt: skip


@njit
def _block_cycles(
    states: tuple[Any, ...],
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

    The loop calls `ke_qp_cycle`'s two halves itself, on the tables unpacked once per block, and
    hands them `unowned` views (planner/jit.py): a compiled call updates the reference count of
    every array it is given, atomically, on entry and on exit (~150 arrays a cycle for the two
    halves), and on those views an update is a null test. The views point into this function's
    arguments, which the caller holds until it returns."""
    q, dq, x_ref, xdot_ref, pose, prev_pose, M = unowned(states)
    model, cycle, collision = unowned((model, cycle, collision))
    work, out = unowned((work, out))
    N, n = q.shape
    scratch = work[18]
    code = out[0]
    count = 0
    # one daqp workspace for the block's QPs (the largest: n bounds, 3 task rows, every damper
    # row), each solved from the state daqp_quadprog gives it (daqp_workspace.py)
    workspace_setup(work[22], n, work[8].shape[0], settings_address)
    for k in range(N):
        has_prev = first_has_prev if k == 0 else True
        before = prev_pose if k == 0 else pose[k - 1]
        H = M[k]
        code[k] = NOT_DONE
        ready, lo, hi, crossed, safe_lo, safe_hi, p = cycle_setup(
            q[k], dq[k], dq[k], x_ref[k], xdot_ref[k], pose[k], before, has_prev, H, model,
            cycle, collision, scratch, out, k,
        )  # fmt: skip
        if not ready:
            continue
        done = solve_cycle(
            H, lo, hi, crossed, safe_lo, safe_hi, p, settings_address, check_tol, relax_weight,
            work, out, k,
        )  # fmt: skip
        if done != NOT_DONE:
            count += 1
    workspace_free(work[22])
    return count


@njit
def mass_matrices(
    q: FloatArray,
    chain: tuple[Any, ...],
    mass: FloatArray,
    lever: FloatArray,
    inertia: FloatArray,
    armature: FloatArray,
    M: FloatArray,
) -> None:
    """M(q) of every state q (N, n) into M (N, n, n) (`chain_mass.mass_matrix_into`); chain =
    `SerialChain.arrays`, the bodies `chain_mass.chain_bodies`'."""
    parent, place_R, place_p, axis, prismatic, support = chain
    N, n = q.shape
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    scratch_M = np.empty((3, 3))
    scratch_L = np.empty((3, 3))
    scratch_p = np.empty(3)
    for k in range(N):
        chain_frames_into(
            q[k], parent, place_R, place_p, axis, prismatic, R, p, scratch_M, scratch_L, scratch_p
        )
        mass_matrix_into(
            R, p, parent, axis, prismatic, support, mass, lever, inertia, armature, M[k]
        )
