"""The compiled per-cycle path of the collision dampers on prism bridges (planner/jit.py says why).

One call does what `CollisionAvoidance.measure` + `rows` do with numpy for the common case:

1. the joint frames of the serial chain at q (planner/robot/chain_frames.py, as pinocchio's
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

from planner.geometry.prism import PrismTables
from planner.jit import njit, njit_inline
from planner.robot.chain_frames import chain_frames
from planner.robot.frames import quat_matrix, quat_matrix_into
from planner.safety.damper_rows import kept_rows_into
from planner.safety.kernel_inputs import DamperParams, KernelShapes

FloatArray = NDArray[np.float64]

OK = 0
FALLBACK = 1


@njit
def damper_cycle(
    q: FloatArray,
    pose: FloatArray,
    prev_pose: FloatArray,
    use_prev: bool,
    chain: tuple[Any, ...],
    shapes: KernelShapes,
    prisms: PrismTables,
    damper: DamperParams,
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

    chain = `SerialChain.arrays` (parent, place_R, place_p, axis, prismatic, support);
    prisms = `PrismTables`;
    ddq_max: the joints' acceleration limits for planner/safety/damper.py's profile (empty: no
    profile). `damper_into` without its scratch: every array made here.
    """
    parent, place_R, place_p, axis, prismatic, _ = chain
    n = q.shape[0]
    S = shapes.joint.shape[0]
    P = prisms.c.shape[0]
    Rj, pj = chain_frames(q, parent, place_R, place_p, axis, prismatic)
    Rb = quat_matrix(pose[3:7])
    work = damper_work(S * P)
    idx = np.empty(S * P, dtype=np.int64)
    G = np.empty((S * P, n))
    h = np.empty(S * P)
    d = np.empty(S * P)
    status, m, min_clr, feed = damper_into(
        Rj, pj, Rb, pose, prev_pose, use_prev, chain, shapes, prisms, damper, ddq_max, n_fixed,
        work, idx, G, h, d,
    )  # fmt: skip
    dist, normal, rpt, opt, _ = work
    return (
        status,
        dist[: S * P].reshape((S, P)),
        normal[: S * P].reshape((S, P, 3)),
        rpt[: S * P].reshape((S, P, 3)),
        opt[: S * P].reshape((S, P, 3)),
        idx[:m],
        G[:m],
        h[:m],
        d[:m],
        min_clr,
        feed,
    )


@njit
def damper_work(max_rows: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Scratch of `damper_into` for up to `max_rows` shape–prism rows: distance, normal, robot
    and obstacle points (flat: each cycle views them as (S, P) and (S, P, 3)), R of the pose
    before."""
    return (
        np.empty(max_rows),
        np.empty((max_rows, 3)),
        np.empty((max_rows, 3)),
        np.empty((max_rows, 3)),
        np.empty((3, 3)),
    )


@njit
def damper_into(
    Rj: FloatArray,
    pj: FloatArray,
    Rb: FloatArray,
    pose: FloatArray,
    prev_pose: FloatArray,
    use_prev: bool,
    chain: tuple[Any, ...],
    shapes: KernelShapes,
    prisms: PrismTables,
    damper: DamperParams,
    ddq_max: FloatArray,
    n_fixed: int,
    work: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    idx: NDArray[np.int64],
    G: FloatArray,
    h: FloatArray,
    d: FloatArray,
) -> tuple[int, int, float, bool]:
    """The dampers of one cycle from the joint frames (Rj, pj: `chain_frames` of q) and Rb =
    `quat_matrix(pose[3:7])`, allocating nothing: the pairs measured into `work`
    (`damper_work`), the kept rows' indices, G, h and distance into idx, G, h, d (from row 0);
    (status, kept rows, min clearance, v_obs used). The arguments after Rb as `damper_cycle`'s."""
    dist_all, normal_all, rpt_all, opt_all, R0 = work
    S = shapes.joint.shape[0]
    P = prisms.c.shape[0]
    dist = dist_all[: S * P].reshape((S, P))
    normal = normal_all[: S * P].reshape((S, P, 3))
    rpt = rpt_all[: S * P].reshape((S, P, 3))
    opt = opt_all[: S * P].reshape((S, P, 3))
    pb = pose[:3]
    p0 = prev_pose[:3]
    feed = platform_feed(pose, prev_pose, use_prev, Rb, R0, damper.dt, damper.max_platform_speed)
    status, min_clr = measure_pairs(
        Rj, pj, Rb, pb, shapes, prisms, damper.influence, dist, normal, rpt, opt, np.bool_(True)
    )  # every pair's vectors: `damper_cycle` returns them
    rows = 0
    if status == OK:
        rows = kept_rows_into(
            Rj, pj, Rb, pb, R0, p0, feed, chain[3], chain[4], chain[5], shapes.joint, dist,
            normal, rpt, opt, damper, ddq_max, n_fixed, idx, G, h, d,
        )  # fmt: skip
    return status, rows, min_clr, feed


@njit
def platform_feed(
    pose: FloatArray,
    prev_pose: FloatArray,
    use_prev: bool,
    Rb: FloatArray,
    R0: FloatArray,
    dt: float,
    max_platform_speed: float,
) -> bool:
    """Whether the platform's motion since the last cycle feeds the obstacle velocity v_obs
    into the rows, as `CollisionAvoidance._obstacle_velocity` decides it (a pose that moved, no
    faster than `max_platform_speed`); R0 = `quat_matrix(prev_pose[3:7])` written here."""
    pb = pose[:3]
    feed = use_prev
    quat_matrix_into(prev_pose[3:7], R0)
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
    return feed


@njit
def measure_pairs(
    Rj: FloatArray,
    pj: FloatArray,
    Rb: FloatArray,
    pb: FloatArray,
    shapes: KernelShapes,
    prisms: PrismTables,
    influence: float,
    dist: FloatArray,
    normal: FloatArray,
    rpt: FloatArray,
    opt: FloatArray,
    far_vectors: bool | np.bool_,
) -> tuple[int, float]:
    """Fill dist, normal, rpt, opt (base frame); (status, min clearance).

    The shapes' features (`features[si]` = rows of its end spheres a, b and of the prisms' edge
    nearest its axis, −1 for none) are the best candidates of each class of the shape's own
    search: end a against the edges, end b against the edges, the vertices against the segment.
    A feature of a pair beyond `influence` is not measured, nor one at the pair's own nearest
    point (`_same_witness`: its row would be the pair's): distance inf, vectors 0. Without
    `far_vectors` a pair beyond `influence` gets its distance only (its features inf), its
    vectors left as they were: a caller that reads the vectors of the pairs within influence
    only (the rows: `damper_rows.kept_rows_into`) is spared their arithmetic. Callers pass it
    as `np.bool_(...)` (a literal bool would compile this function once per value)."""
    shape_joint, shape_a, shape_b, radius, features = (
        shapes.joint,
        shapes.a,
        shapes.b,
        shapes.radius,
        shapes.features,
    )
    V, Eh, Lk, Nk, ck = prisms.V, prisms.Eh, prisms.L, prisms.N, prisms.c
    x0, x1, tiny = prisms.x0, prisms.x1, prisms.tiny
    S0 = features.shape[0]
    P, K = ck.shape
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
        # world end points A, B and B − A, as scalars (no scratch arrays)
        a0, a1, a2 = rpt[si, 0, 0], rpt[si, 0, 1], rpt[si, 0, 2]
        b0, b1, b2 = opt[si, 0, 0], opt[si, 0, 1], opt[si, 0, 2]
        Ax = (Rb[0, 0] * a0 + Rb[0, 1] * a1 + Rb[0, 2] * a2) + pb[0]
        Ay = (Rb[1, 0] * a0 + Rb[1, 1] * a1 + Rb[1, 2] * a2) + pb[1]
        Az = (Rb[2, 0] * a0 + Rb[2, 1] * a1 + Rb[2, 2] * a2) + pb[2]
        Bx = (Rb[0, 0] * b0 + Rb[0, 1] * b1 + Rb[0, 2] * b2) + pb[0]
        By = (Rb[1, 0] * b0 + Rb[1, 1] * b1 + Rb[1, 2] * b2) + pb[1]
        Bz = (Rb[2, 0] * b0 + Rb[2, 1] * b1 + Rb[2, 2] * b2) + pb[2]
        dx, dy, dz = Bx - Ax, By - Ay, Bz - Az
        xlo = min(Ax, Bx)
        xhi = max(Ax, Bx)
        uy = dy
        uz = dz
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
                cl, d2 = _edge_candidate(Ay, Az, V, Eh, Lk, Nk, ck, pm, k)
                if d2 < b0:
                    b0 = d2
                    k0 = k
                    c0 = cl
            for k in range(K):
                cl, d2 = _edge_candidate(By, Bz, V, Eh, Lk, Nk, ck, pm, k)
                if d2 < b1:
                    b1 = d2
                    k1 = k
                    c1 = cl
            # separating axis among the polygon's edge normals: both end points outside one edge
            for k in range(K):
                ha = Ay * Nk[pm, k, 0] + Az * Nk[pm, k, 1] - ck[pm, k]
                hb = By * Nk[pm, k, 0] + Bz * Nk[pm, k, 1] - ck[pm, k]
                if min(ha, hb) > 0.0:
                    sep = True
            for k in range(K):  # polygon vertices against the segment
                wy = V[pm, k, 0] - Ay
                wz = V[pm, k, 1] - Az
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
                        if far_vectors:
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
                sg0 = Ax + s * dx
                sg1 = Ay + s * dy
                sg2 = Az + s * dz
                gy = sg1 - qy
                gz = sg2 - qz
                dd = math.hypot(gy, gz)
                d = dd - radius[slot]
                dist[slot, pm] = d
                if t == 0:
                    min_clr = min(min_clr, d)
                    near = d < influence
                    if not (near or far_vectors):
                        continue  # the features of a far pair: inf, above
                nw0 = 0.0
                if dd > tiny[pm]:
                    nw1 = gy / dd
                    nw2 = gz / dd
                else:  # touching: the nearest edge's normal
                    nw1 = Nk[pm, kk, 0]
                    nw2 = Nk[pm, kk, 1]
                # back to the base frame: Rbᵀ v (vectors), Rbᵀ (x − pb) (points)
                for i in range(3):
                    normal[slot, pm, i] = Rb[0, i] * nw0 + Rb[1, i] * nw1 + Rb[2, i] * nw2
                sx, sy, sz = sg0 - pb[0], sg1 - pb[1], sg2 - pb[2]
                oy, oz = qy - pb[1], qz - pb[2]
                for i in range(3):
                    rpt[slot, pm, i] = Rb[0, i] * sx + Rb[1, i] * sy + Rb[2, i] * sz
                    opt[slot, pm, i] = Rb[0, i] * sx + Rb[1, i] * oy + Rb[2, i] * oz
                if t > 0 and _same_witness(dist, rpt, slot, si, pm):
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
