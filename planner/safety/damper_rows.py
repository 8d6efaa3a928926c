"""The damper rows of the compiled collision path (collision_kernel.py), written straight into
the caller's row arrays: only the rows kept for the solver and the record (the first `n_fixed`
and those within the influence distance, in row order), nothing allocated.

Row si·P + pm of shape si and prism pm: G = −normalᵀ J_p(q) (zero beyond influence),
h = δ (d − d_s), within influence with planner/safety/damper.py's braking profile and less the
obstacle's normal velocity when the platform's motion is fed forward (v_obs from the backward
difference of the platform pose, as `CollisionAvoidance._obstacle_velocity`)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit
from planner.safety.kernel_inputs import DamperParams

FloatArray = NDArray[np.float64]


@njit
def kept_rows_into(
    Rj: FloatArray,
    pj: FloatArray,
    Rb: FloatArray,
    pb: FloatArray,
    R0: FloatArray,
    p0: FloatArray,
    feed: bool,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
    support: NDArray[np.bool_],
    shape_joint: NDArray[np.int64],
    dist: FloatArray,
    normal: FloatArray,
    rpt: FloatArray,
    opt: FloatArray,
    damper: DamperParams,
    ddq_max: FloatArray,
    n_fixed: int,
    idx: NDArray[np.int64],
    G: FloatArray,
    h: FloatArray,
    d_out: FloatArray,
) -> int:
    """The kept rows' indices, G, h and distance into idx, G, h, d_out (from row 0); returns
    how many. Rj, pj: the joint frames; Rb, pb and R0, p0: the platform pose and the one before
    (base → world); dist, normal, rpt, opt (S, P, ·): `measure_pairs`' (base frame)."""
    d_s, delta, influence, dt = damper.d_s, damper.delta, damper.influence, damper.dt
    braking_share, min_accel = damper.braking_share, damper.min_accel
    n = axis.shape[0]
    S, P = dist.shape
    profile = ddq_max.shape[0] == n
    m = 0
    for si in range(S):
        j = shape_joint[si]
        for pm in range(P):
            row = si * P + pm
            d = dist[si, pm]
            near = d < influence
            if not (row < n_fixed or near):
                continue
            hr = delta * (d - d_s)
            if near:
                nx, ny, nz = normal[si, pm, 0], normal[si, pm, 1], normal[si, pm, 2]
                px, py, pz = rpt[si, pm, 0], rpt[si, pm, 1], rpt[si, pm, 2]
                for k in range(n):
                    if not support[j, k]:
                        G[m, k] = 0.0
                        continue
                    zx = (
                        Rj[k, 0, 0] * axis[k, 0]
                        + Rj[k, 0, 1] * axis[k, 1]
                        + Rj[k, 0, 2] * axis[k, 2]
                    )
                    zy = (
                        Rj[k, 1, 0] * axis[k, 0]
                        + Rj[k, 1, 1] * axis[k, 1]
                        + Rj[k, 1, 2] * axis[k, 2]
                    )
                    zz = (
                        Rj[k, 2, 0] * axis[k, 0]
                        + Rj[k, 2, 1] * axis[k, 1]
                        + Rj[k, 2, 2] * axis[k, 2]
                    )
                    if prismatic[k]:
                        g = nx * zx + ny * zy + nz * zz
                    else:  # nᵀ (z × (p − o)) = z · ((p − o) × n)
                        rx, ry, rz = px - pj[k, 0], py - pj[k, 1], pz - pj[k, 2]
                        g = (
                            zx * (ry * nz - rz * ny)
                            + zy * (rz * nx - rx * nz)
                            + zz * (rx * ny - ry * nx)
                        )
                    G[m, k] = -g
                if profile:
                    # planner/safety/damper.py: the approach never has to be braked faster than κ
                    # a_n
                    a = 0.0
                    for k in range(n):
                        a += abs(G[m, k]) * ddq_max[k]
                    a *= braking_share
                    gap = d - d_s
                    if a >= min_accel and gap * delta * delta > a:
                        hr = math.sqrt(max(2.0 * a * gap - a * a / (delta * delta), 0.0))
                if feed:
                    # velocity (base frame) of the obstacle point fixed in the world
                    ox, oy, oz = opt[si, pm, 0], opt[si, pm, 1], opt[si, pm, 2]
                    w0 = Rb[0, 0] * ox + Rb[0, 1] * oy + Rb[0, 2] * oz + pb[0] - p0[0]
                    w1 = Rb[1, 0] * ox + Rb[1, 1] * oy + Rb[1, 2] * oz + pb[1] - p0[1]
                    w2 = Rb[2, 0] * ox + Rb[2, 1] * oy + Rb[2, 2] * oz + pb[2] - p0[2]
                    vn = 0.0
                    for i in range(3):
                        before = R0[0, i] * w0 + R0[1, i] * w1 + R0[2, i] * w2
                        vn += normal[si, pm, i] * (opt[si, pm, i] - before) / dt
                    hr -= vn
            else:
                for k in range(n):
                    G[m, k] = 0.0
            idx[m] = row
            h[m] = hr
            d_out[m] = d
            m += 1
    return m
