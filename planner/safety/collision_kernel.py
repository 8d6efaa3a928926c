"""The compiled per-cycle path of the collision dampers on prism bridges (planner/jit.py says why).

One call does what `CollisionAvoidance.measure` + `rows` do with numpy for the common case:

1. the joint frames of the serial chain at q (the same composition as pinocchio's
   forwardKinematics: oMi_k = oMi_parent · placement_k · exp(axis_k q_k));
2. every capsule axis segment moved into the world by the platform pose, measured against every
   prism in its cross-section (the 2-D reduction of `PrismSet._fast_2d`, same candidates in the same
   order, so the same minimiser on ties), normals and witness points moved back to the base frame;
3. the damper rows G = −normalᵀ J_p(q), h = δ (d − d_s) − normalᵀ v_obs for the pairs within the
   influence distance (v_obs from the backward difference of the platform pose, as
   `CollisionAvoidance._obstacle_velocity`), zero rows with h = δ (d − d_s) for the others.

It reports `FALLBACK` instead of a result when a pair needs the general code: a segment reaching
past a prism's x-range (the 3-D prism path) or a segment that may meet a prism (penetration depth).
The caller then runs the numpy path, which handles every case; the tests
(tests/planner/test_collision_kernel.py) hold the two to rounding on random configurations, poses
and drifts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline
from planner.robot.frames import quat_matrix

FloatArray = NDArray[np.float64]

OK = 0
FALLBACK = 1


@njit
def chain_frames(
    q: FloatArray,
    parent: NDArray[np.int64],
    place_R: FloatArray,
    place_p: FloatArray,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray]:
    """Joint frames (R (n, 3, 3), p (n, 3)) in the base frame; parent[k] < k, −1 for the base."""
    n = q.shape[0]
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    M = np.empty((3, 3))
    for k in range(n):
        w0, w1, w2 = axis[k, 0], axis[k, 1], axis[k, 2]
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        if prismatic[k]:
            for i in range(3):
                for j in range(3):
                    M[i, j] = 0.0
                M[i, i] = 1.0
            t0 = w0 * q[k]
            t1 = w1 * q[k]
            t2 = w2 * q[k]
        else:
            c = math.cos(q[k])
            s = math.sin(q[k])
            v = 1.0 - c
            M[0, 0] = c + v * w0 * w0
            M[0, 1] = v * w0 * w1 - s * w2
            M[0, 2] = v * w0 * w2 + s * w1
            M[1, 0] = v * w1 * w0 + s * w2
            M[1, 1] = c + v * w1 * w1
            M[1, 2] = v * w1 * w2 - s * w0
            M[2, 0] = v * w2 * w0 - s * w1
            M[2, 1] = v * w2 * w1 + s * w0
            M[2, 2] = c + v * w2 * w2
        # local = placement · motion
        PR = place_R[k]
        L = np.empty((3, 3))
        lp = np.empty(3)
        for i in range(3):
            for j in range(3):
                L[i, j] = PR[i, 0] * M[0, j] + PR[i, 1] * M[1, j] + PR[i, 2] * M[2, j]
            lp[i] = place_p[k, i] + PR[i, 0] * t0 + PR[i, 1] * t1 + PR[i, 2] * t2
        a = parent[k]
        if a < 0:
            for i in range(3):
                for j in range(3):
                    R[k, i, j] = L[i, j]
                p[k, i] = lp[i]
        else:
            for i in range(3):
                for j in range(3):
                    R[k, i, j] = R[a, i, 0] * L[0, j] + R[a, i, 1] * L[1, j] + R[a, i, 2] * L[2, j]
                p[k, i] = R[a, i, 0] * lp[0] + R[a, i, 1] * lp[1] + R[a, i, 2] * lp[2] + p[a, i]
    return R, p


@njit
def damper_cycle(
    q: FloatArray,
    pose: FloatArray,
    prev_pose: FloatArray,
    use_prev: bool,
    chain: tuple[Any, ...],
    shapes: tuple[Any, ...],
    prisms: tuple[Any, ...],
    damper: tuple[float, float, float, float, float, float, float],
    ddq_max: FloatArray,
    n_fixed: int,
) -> tuple[
    int,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    NDArray[np.int64],
    FloatArray,
    FloatArray,
    FloatArray,
    float,
    bool,
]:
    """(status, distance (S, P), normal (S, P, 3), robot point (S, P, 3), obstacle point
    (S, P, 3), kept rows' indices (k,), their G (k, n), h (k,) and distance (k,), min clearance,
    v_obs used), all in the base frame. The rows kept are `select_rows`' (the first `n_fixed`
    and those within influence).

    chain = (parent, place_R, place_p, axis, prismatic, support) of `SerialChain`;
    shapes = (joint, a, b, radius, features) of the measured shapes (end points in the joint
    frame), the robot's shapes first and their features after them; features (S0, 3): the rows of
    each shape's end sphere a, end sphere b and nearest prism edge (−1: none), see _measure_pairs;
    prisms = (V, Eh, L, N, c, x0, x1, tiny) of `PrismSet`;
    damper = (d_s, δ, influence, Δt, max platform speed, braking share, min accel);
    ddq_max: the joints' acceleration limits for planner/safety/damper.py's profile (empty: no
    profile).
    """
    parent, place_R, place_p, axis, prismatic, _ = chain
    shape_joint = shapes[0]
    ck = prisms[4]
    dt = damper[3]
    max_platform_speed = damper[4]
    n = q.shape[0]
    S = shape_joint.shape[0]
    P = ck.shape[0]
    dist = np.empty((S, P))
    normal = np.empty((S, P, 3))
    rpt = np.empty((S, P, 3))
    opt = np.empty((S, P, 3))
    G = np.zeros((S * P, n))
    h = np.empty(S * P)
    Rj, pj = chain_frames(q, parent, place_R, place_p, axis, prismatic)
    Rb = quat_matrix(pose[3:7])
    pb = pose[:3]
    # the platform's motion since the last cycle (for v_obs), as _obstacle_velocity decides it
    feed = use_prev
    R0 = quat_matrix(prev_pose[3:7])
    p0 = prev_pose[:3]
    if feed:
        same = True
        for i in range(7):
            if pose[i] != prev_pose[i]:
                same = False
        if same:
            feed = False
    if feed:
        lin = math.sqrt((pb[0] - p0[0]) ** 2 + (pb[1] - p0[1]) ** 2 + (pb[2] - p0[2]) ** 2) / dt
        tr = 0.0
        for i in range(3):
            for j in range(3):
                tr += R0[j, i] * Rb[j, i]
        cosang = min(max(0.5 * (tr - 1.0), -1.0), 1.0)
        ang = math.acos(cosang) / dt
        if lin > max_platform_speed or ang > max_platform_speed:
            feed = False
    status, min_clr = _measure_pairs(
        Rj, pj, Rb, pb, shapes, prisms, damper[2], dist, normal, rpt, opt
    )
    if status == OK:
        _damper_rows(
            Rj,
            pj,
            Rb,
            pb,
            R0,
            p0,
            feed,
            chain,
            shape_joint,
            dist,
            normal,
            rpt,
            opt,
            damper,
            ddq_max,
            G,
            h,
        )
    idx, Gs, hs, ds = select_rows(G, h, dist.reshape(-1), damper[2], n_fixed)
    return status, dist, normal, rpt, opt, idx, Gs, hs, ds, min_clr, feed


@njit
def _measure_pairs(
    Rj: FloatArray,
    pj: FloatArray,
    Rb: FloatArray,
    pb: FloatArray,
    shapes: tuple[Any, ...],
    prisms: tuple[Any, ...],
    influence: float,
    dist: FloatArray,
    normal: FloatArray,
    rpt: FloatArray,
    opt: FloatArray,
) -> tuple[int, float]:
    """Fill dist, normal, rpt, opt (base frame); (status, min clearance).

    The shapes' features (`features[si]` = rows of its end spheres a, b and of the prisms' edge
    nearest its axis, −1 for none) are the best candidates of each class of the shape's own
    search: end a against the edges, end b against the edges, the vertices against the segment.
    A feature of a pair beyond `influence` is not measured, nor one at the pair's own nearest
    point (`_same_witness`: its row would be the pair's): distance inf, vectors 0."""
    shape_joint, shape_a, shape_b, radius, features = shapes
    V, Eh, Lk, Nk, ck, x0, x1, tiny = prisms
    S0 = features.shape[0]
    P, K = ck.shape
    Aw = np.empty(3)
    Bw = np.empty(3)
    dab = np.empty(3)
    seg = np.empty(3)
    nw = np.empty(3)
    min_clr = np.inf
    for si in range(S0):
        j = shape_joint[si]
        # axis end points: joint frame → base → world
        for i in range(3):
            ab = pj[j, i]
            bb = pj[j, i]
            for m in range(3):
                ab += Rj[j, i, m] * shape_a[si, m]
                bb += Rj[j, i, m] * shape_b[si, m]
            rpt[si, 0, i] = ab  # scratch: the base-frame end points
            opt[si, 0, i] = bb
        for i in range(3):
            Aw[i] = (
                Rb[i, 0] * rpt[si, 0, 0] + Rb[i, 1] * rpt[si, 0, 1] + Rb[i, 2] * rpt[si, 0, 2]
            ) + pb[i]
            Bw[i] = (
                Rb[i, 0] * opt[si, 0, 0] + Rb[i, 1] * opt[si, 0, 1] + Rb[i, 2] * opt[si, 0, 2]
            ) + pb[i]
            dab[i] = Bw[i] - Aw[i]
        xlo = min(Aw[0], Bw[0])
        xhi = max(Aw[0], Bw[0])
        uy = dab[1]
        uz = dab[2]
        Ls = math.hypot(uy, uz)
        if Ls == 0.0:
            Lsafe = 1.0
            e1y, e1z = 1.0, 0.0
        else:
            Lsafe = Ls
            e1y, e1z = uy / Ls, uz / Ls
        for pm in range(P):
            if xlo < x0[pm] or xhi > x1[pm]:
                return FALLBACK, min_clr
            # the best candidate of each class (end a / end b against the edges, the vertices
            # against the segment): the shape's features; the least of them is the pair's
            b0 = np.inf
            k0 = 0
            c0 = 0.0
            b1 = np.inf
            k1 = 0
            c1 = 0.0
            b2 = np.inf
            k2 = 0
            c2 = 0.0
            sep = False
            numin = np.inf
            numax = -np.inf
            for k in range(K):  # end point a, then b, against every edge
                cl, d2 = _edge_candidate(Aw[1], Aw[2], V, Eh, Lk, Nk, ck, pm, k)
                if d2 < b0:
                    b0 = d2
                    k0 = k
                    c0 = cl
            for k in range(K):
                cl, d2 = _edge_candidate(Bw[1], Bw[2], V, Eh, Lk, Nk, ck, pm, k)
                if d2 < b1:
                    b1 = d2
                    k1 = k
                    c1 = cl
            # separating axis among the polygon's edge normals: both end points outside one edge
            for k in range(K):
                ha = Aw[1] * Nk[pm, k, 0] + Aw[2] * Nk[pm, k, 1] - ck[pm, k]
                hb = Bw[1] * Nk[pm, k, 0] + Bw[2] * Nk[pm, k, 1] - ck[pm, k]
                if min(ha, hb) > 0.0:
                    sep = True
            for k in range(K):  # polygon vertices against the segment
                wy = V[pm, k, 0] - Aw[1]
                wz = V[pm, k, 1] - Aw[2]
                sig = wy * e1y + wz * e1z
                nu = -wy * e1z + wz * e1y
                numin = min(numin, nu)
                numax = max(numax, nu)
                clv = min(max(sig, 0.0), Ls)
                rv = sig - clv
                d2 = nu * nu + rv * rv
                if d2 < b2:
                    b2 = d2
                    k2 = k
                    c2 = clv
            if not sep and not numin * numax > 0.0:
                # the segment may meet the prism: penetration depth is the numpy path's job
                return FALLBACK, min_clr
            # the pair's minimum: the first class on ties, as one search over all candidates
            bcls = 0
            bk = k0
            bcl = c0
            if b1 < b0:
                bcls = 1
                bk = k1
                bcl = c1
            if b2 < min(b0, b1):
                bcls = 2
                bk = k2
                bcl = c2
            # write the pair's witness into its own slot, then (within influence) the
            # features' into theirs; one copy of the arithmetic, so both paths agree bit for bit
            near = True
            for t in range(4):
                if t == 0:
                    slot, cls, kk, cc = si, bcls, bk, bcl
                else:
                    slot = features[si, t - 1]
                    if slot < 0:
                        break
                    cls = t - 1
                    kk = k0 if cls == 0 else (k1 if cls == 1 else k2)
                    cc = c0 if cls == 0 else (c1 if cls == 1 else c2)
                    if not near:
                        dist[slot, pm] = np.inf
                        for i in range(3):
                            normal[slot, pm, i] = 0.0
                            rpt[slot, pm, i] = 0.0
                            opt[slot, pm, i] = 0.0
                        continue
                if cls < 2:
                    qy = V[pm, kk, 0] + cc * Eh[pm, kk, 0]
                    qz = V[pm, kk, 1] + cc * Eh[pm, kk, 1]
                    s = float(cls)
                else:
                    qy = V[pm, kk, 0]
                    qz = V[pm, kk, 1]
                    s = cc / Lsafe
                for i in range(3):
                    seg[i] = Aw[i] + s * dab[i]
                gy = seg[1] - qy
                gz = seg[2] - qz
                dd = math.hypot(gy, gz)
                nw[0] = 0.0
                if dd > tiny[pm]:
                    nw[1] = gy / dd
                    nw[2] = gz / dd
                else:  # touching: the nearest edge's normal
                    nw[1] = Nk[pm, kk, 0]
                    nw[2] = Nk[pm, kk, 1]
                # back to the base frame: Rbᵀ v (vectors), Rbᵀ (x − pb) (points)
                for i in range(3):
                    normal[slot, pm, i] = Rb[0, i] * nw[0] + Rb[1, i] * nw[1] + Rb[2, i] * nw[2]
                sx, sy, sz = seg[0] - pb[0], seg[1] - pb[1], seg[2] - pb[2]
                oy, oz = qy - pb[1], qz - pb[2]
                for i in range(3):
                    rpt[slot, pm, i] = Rb[0, i] * sx + Rb[1, i] * sy + Rb[2, i] * sz
                    opt[slot, pm, i] = Rb[0, i] * sx + Rb[1, i] * oy + Rb[2, i] * oz
                d = dd - radius[slot]
                dist[slot, pm] = d
                if t == 0:
                    min_clr = min(min_clr, d)
                    near = d < influence
                elif _same_witness(dist, rpt, slot, si, pm):
                    # the pair's own nearest point (the class that holds its minimum, or one
                    # tied with it at the same point, as an end nearest a corner): its row again
                    dist[slot, pm] = np.inf
                    for i in range(3):
                        normal[slot, pm, i] = 0.0
                        rpt[slot, pm, i] = 0.0
                        opt[slot, pm, i] = 0.0
    return OK, min_clr


SAME_WITNESS_TOL = 1e-12
"""m: a feature this close to the pair's distance, at a robot point this close to the pair's
witness, is the pair's own nearest point."""


@njit_inline
def _same_witness(dist: FloatArray, rpt: FloatArray, slot: int, si: int, pm: int) -> bool:
    tol = SAME_WITNESS_TOL
    return (
        abs(dist[slot, pm] - dist[si, pm]) <= tol
        and abs(rpt[slot, pm, 0] - rpt[si, pm, 0]) <= tol
        and abs(rpt[slot, pm, 1] - rpt[si, pm, 1]) <= tol
        and abs(rpt[slot, pm, 2] - rpt[si, pm, 2]) <= tol
    )


@njit_inline
def _edge_candidate(
    ey: float,
    ez: float,
    V: FloatArray,
    Eh: FloatArray,
    Lk: FloatArray,
    Nk: FloatArray,
    ck: FloatArray,
    pm: int,
    k: int,
) -> tuple[float, float]:
    """(clamped coordinate along edge k, squared distance) of the point (ey, ez) to edge k of
    prism pm's cross-section."""
    wy = ey - V[pm, k, 0]
    wz = ez - V[pm, k, 1]
    tau = wy * Eh[pm, k, 0] + wz * Eh[pm, k, 1]
    hh = ey * Nk[pm, k, 0] + ez * Nk[pm, k, 1] - ck[pm, k]
    cl = min(max(tau, 0.0), Lk[pm, k])
    r = tau - cl
    return cl, hh * hh + r * r


@njit
def _damper_rows(
    Rj: FloatArray,
    pj: FloatArray,
    Rb: FloatArray,
    pb: FloatArray,
    R0: FloatArray,
    p0: FloatArray,
    feed: bool,
    chain: tuple[Any, ...],
    shape_joint: NDArray[np.int64],
    dist: FloatArray,
    normal: FloatArray,
    rpt: FloatArray,
    opt: FloatArray,
    damper: tuple[float, float, float, float, float, float, float],
    ddq_max: FloatArray,
    G: FloatArray,
    h: FloatArray,
) -> None:
    """Fill G (zeroed by the caller) and h."""
    axis, prismatic, support = chain[3], chain[4], chain[5]
    d_s, delta, influence, dt, _, braking_share, min_accel = damper
    n = axis.shape[0]
    S, P = dist.shape
    seg = np.empty(3)
    for si in range(S):
        j = shape_joint[si]
        for pm in range(P):
            row = si * P + pm
            d = dist[si, pm]
            hr = delta * (d - d_s)
            if d < influence:
                nx, ny, nz = normal[si, pm, 0], normal[si, pm, 1], normal[si, pm, 2]
                px, py, pz = rpt[si, pm, 0], rpt[si, pm, 1], rpt[si, pm, 2]
                for k in range(n):
                    if not support[j, k]:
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
                    G[row, k] = -g
                if ddq_max.shape[0] == n:
                    # planner/safety/damper.py: the approach never has to be braked faster than κ
                    # a_n
                    a = 0.0
                    for k in range(n):
                        a += abs(G[row, k]) * ddq_max[k]
                    a *= braking_share
                    gap = d - d_s
                    if a >= min_accel and gap * delta * delta > a:
                        hr = math.sqrt(max(2.0 * a * gap - a * a / (delta * delta), 0.0))
                if feed:
                    # velocity (base frame) of the obstacle point fixed in the world
                    ox, oy, oz = opt[si, pm, 0], opt[si, pm, 1], opt[si, pm, 2]
                    vn = 0.0
                    for i in range(3):
                        wi = Rb[i, 0] * ox + Rb[i, 1] * oy + Rb[i, 2] * oz + pb[i] - p0[i]
                        seg[i] = wi
                    for i in range(3):
                        before = R0[0, i] * seg[0] + R0[1, i] * seg[1] + R0[2, i] * seg[2]
                        vn += normal[si, pm, i] * (opt[si, pm, i] - before) / dt
                    hr -= vn
            h[row] = hr


@njit
def select_rows(
    G: FloatArray, h: FloatArray, d: FloatArray, influence: float, n_fixed: int
) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
    """The rows kept for the solver and the record: the first `n_fixed` always, the others
    within `influence`; (indices, G, h, d) of those rows."""
    k = d.shape[0]
    idx = np.empty(k, dtype=np.int64)
    m = 0
    for i in range(k):
        if i < n_fixed or d[i] < influence:
            idx[m] = i
            m += 1
    n = G.shape[1]
    Gs = np.empty((m, n))
    hs = np.empty(m)
    ds = np.empty(m)
    for r in range(m):
        i = idx[r]
        for c in range(n):
            Gs[r, c] = G[i, c]
        hs[r] = h[i]
        ds[r] = d[i]
    return idx[:m], Gs, hs, ds
