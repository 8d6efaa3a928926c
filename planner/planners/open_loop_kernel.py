"""The compiled loop of a batched open-loop replay of `ke-qp` (planner/planners/open_loop.py):
`ke_qp_kernel.ke_qp_cycle` for every cycle of a block, each from its recorded state, with the
pose of the cycle before as the dampers' memory; and M(q) of the block's states (`mass_matrices`:
pinocchio's `crba` to rounding, without a Python call per cycle).

A cycle off the compiled path has code `NOT_DONE` and is left to the cycle-by-cycle path, which
handles every case.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit
from planner.planners.ke_qp_kernel import NOT_DONE, cycle_work, ke_qp_cycle
from planner.robot.chain_frames import chain_frames_into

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
    N, n = q.shape
    max_rows = out[7].shape[1]
    work = cycle_work(n, max_rows)
    count = 0
    for k in range(N):
        has_prev = first_has_prev if k == 0 else True
        before = prev_pose if k == 0 else pose[k - 1]
        code = ke_qp_cycle(
            q[k],
            dq[k],
            dq[k],
            x_ref[k],
            xdot_ref[k],
            pose[k],
            before,
            has_prev,
            M[k],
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
        if code != NOT_DONE:
            count += 1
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
    """M(q) of every state q (N, n) into M (N, n, n): the joint-space inertia matrix pinocchio's
    `crba` gives (its python binding's symmetric one), by composite rigid bodies over the chain.

    chain = `SerialChain.arrays`; body k (moved by joint k): `mass[k]`, centre of mass `lever[k]`
    and rotational inertia about it `inertia[k]` (3, 3) in joint k's frame (pinocchio's
    `model.inertias[k + 1]`); `armature` (n,) added to the diagonal as crba adds it.

    Everything is expressed in the base frame about its origin: body k's centre c, first moment
    h = m c, inertia about the origin I_O = R I Rᵀ + m (|c|² E − c cᵀ); the composites summed
    from the tip; joint j's motion (v_O, ω) = (o_j × z_j, z_j) (revolute) or (z_j, 0)
    (prismatic), and M[i, j] = v_i · p_j + ω_i · L_j for i on j's path to the base, with (p_j, L_j)
    the momentum of j's composite moving with joint j's unit motion. The same matrix as
    pinocchio's to rounding (its sums run in local frames)."""
    parent, place_R, place_p, axis, prismatic, support = chain
    N, n = q.shape
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    scratch_M = np.empty((3, 3))
    scratch_L = np.empty((3, 3))
    scratch_p = np.empty(3)
    cm = np.empty(n)
    ch = np.empty((n, 3))
    cI = np.empty((n, 3, 3))
    v = np.empty((n, 3))
    w = np.empty((n, 3))
    c = np.empty(3)
    RI = np.empty((3, 3))
    for k in range(N):
        chain_frames_into(
            q[k], parent, place_R, place_p, axis, prismatic, R, p, scratch_M, scratch_L, scratch_p
        )
        for b in range(n):
            m = mass[b]
            for i in range(3):
                c[i] = p[b, i] + R[b, i, 0] * lever[b, 0] + R[b, i, 1] * lever[b, 1]
                c[i] += R[b, i, 2] * lever[b, 2]
            for i in range(3):
                for j in range(3):
                    RI[i, j] = (
                        R[b, i, 0] * inertia[b, 0, j]
                        + R[b, i, 1] * inertia[b, 1, j]
                        + R[b, i, 2] * inertia[b, 2, j]
                    )
            cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
            for i in range(3):
                for j in range(3):
                    s = RI[i, 0] * R[b, j, 0] + RI[i, 1] * R[b, j, 1] + RI[i, 2] * R[b, j, 2]
                    s -= m * c[i] * c[j]
                    if i == j:
                        s += m * cc
                    cI[b, i, j] = s
                ch[b, i] = m * c[i]
            cm[b] = m
        for b in range(n - 1, -1, -1):
            a = parent[b]
            if a >= 0:
                cm[a] += cm[b]
                for i in range(3):
                    ch[a, i] += ch[b, i]
                    for j in range(3):
                        cI[a, i, j] += cI[b, i, j]
        for j in range(n):
            z0 = R[j, 0, 0] * axis[j, 0] + R[j, 0, 1] * axis[j, 1] + R[j, 0, 2] * axis[j, 2]
            z1 = R[j, 1, 0] * axis[j, 0] + R[j, 1, 1] * axis[j, 1] + R[j, 1, 2] * axis[j, 2]
            z2 = R[j, 2, 0] * axis[j, 0] + R[j, 2, 1] * axis[j, 1] + R[j, 2, 2] * axis[j, 2]
            if prismatic[j]:
                v[j, 0], v[j, 1], v[j, 2] = z0, z1, z2
                w[j, 0], w[j, 1], w[j, 2] = 0.0, 0.0, 0.0
            else:
                o0, o1, o2 = p[j, 0], p[j, 1], p[j, 2]
                v[j, 0] = o1 * z2 - o2 * z1
                v[j, 1] = o2 * z0 - o0 * z2
                v[j, 2] = o0 * z1 - o1 * z0
                w[j, 0], w[j, 1], w[j, 2] = z0, z1, z2
        Mk = M[k]
        for j in range(n):
            m = cm[j]
            v0, v1, v2 = v[j, 0], v[j, 1], v[j, 2]
            w0, w1, w2 = w[j, 0], w[j, 1], w[j, 2]
            h0, h1, h2 = ch[j, 0], ch[j, 1], ch[j, 2]
            # p = m v + ω × h;  L = h × v + I_O ω
            p0 = m * v0 + (w1 * h2 - w2 * h1)
            p1 = m * v1 + (w2 * h0 - w0 * h2)
            p2 = m * v2 + (w0 * h1 - w1 * h0)
            L0 = (h1 * v2 - h2 * v1) + (cI[j, 0, 0] * w0 + cI[j, 0, 1] * w1 + cI[j, 0, 2] * w2)
            L1 = (h2 * v0 - h0 * v2) + (cI[j, 1, 0] * w0 + cI[j, 1, 1] * w1 + cI[j, 1, 2] * w2)
            L2 = (h0 * v1 - h1 * v0) + (cI[j, 2, 0] * w0 + cI[j, 2, 1] * w1 + cI[j, 2, 2] * w2)
            for i in range(n):
                if i == j or (i < j and support[j, i]):
                    e = v[i, 0] * p0 + v[i, 1] * p1 + v[i, 2] * p2
                    e += w[i, 0] * L0 + w[i, 1] * L1 + w[i, 2] * L2
                    Mk[i, j] = e
                    Mk[j, i] = e
                elif i < j:
                    Mk[i, j] = 0.0
                    Mk[j, i] = 0.0
            Mk[j, j] += armature[j]
