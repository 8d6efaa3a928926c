"""The measured per-cycle quantities of a log's cycles table in one compiled pass over the
table's stacked columns: each cycle's validity (t, q, q̇ and the platform pose finite), forward
kinematics of the logged URDF's serial chain, the kinetic energy ½ q̇ᵀM(q)q̇ of the measured
state, the tracking error ‖x_ref − FK(q)‖ against the previous record's target, and the exact
clearance (every collision capsule under the logged platform pose against every obstacle
polytope). One pass: the joint frames serve all three, and no per-column temporaries are made.

Why compiled: the reference (birm_logs/analysis/series.py) calls pinocchio four times per cycle
from Python and the vectorised distances per chunk, ~40 µs per cycle; this is the same arithmetic
at a few hundred ns. What it computes, as the reference does:

- joint frames: oMi_k = oMi_parent · placement_k · exp(axis_k q_k) (pinocchio's
  forwardKinematics; planner.robot.model.SerialChain);
- K = Σ_bodies ½ (m |v_c|² + ωᵀ I_c ω), the body velocities from the joint axes: the same
  quadratic form as ½ q̇ᵀ M q̇ with pinocchio's CRBA M (model.inertias: mass, centre of mass and
  rotational inertia about it in the joint frame, fixed links already merged);
- the tracking error as `birm_logs.analysis.series.tracking` gives it, to the bit (its sums in
  numpy's order): FK moved by the platform pose, against the previous record's x_ref where the
  step to it is no gap;
- the clearance as `birm_logs.analysis.clearance.min_clearance` gives it, the minimum over
  every shape × obstacle pair of their exact signed distance
  (birm_logs/analysis/clearance_kernel.py; each computed as bounded_distance.py does it, the
  same value from fewer of its candidates), computed for fewer pairs: first the previous
  cycle's nearest pair (on a trajectory, most often the nearest again; the first cycle's: any
  pair), then each segment's other pairs unless the bound the segment carries
  (birm_logs/analysis/carried_bound.py: the least bound found on its pairs when it was last
  looked at, less how far it has moved since) shows them all beyond the best distance so far
  by more than PRUNE_SLACK (they cannot be the minimum), then each pair unless a lower bound
  shows that of it: first the gap between the boxes about the segment and the obstacle, then
  the bound the pair's last exact distance carries (what prunes the pairs a few centimetres
  beyond the nearest on a slow trajectory), then the facet planes' bound (and a ball's about
  an obstacle that is no solid). A pair whose segment has not moved to the bit since its last
  exact distance takes that value (a robot at rest). The
  reference keeps every pair within the slack of its first pair's distance; both return the
  minimum over all pairs, and the minimum of the same exact values is the same to the bit.

tests/analysis/test_measured_kernel.py holds the results equal to the reference to 1e-12 (the
tracking error to numpy's of the same FK bit for bit).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from birm_logs.analysis.bounded_distance import ROUNDING_MARGIN, bounded_segment_distance
from birm_logs.analysis.carried_bound import apart, carried_bound, carried_lower, same_ends
from planner.jit import njit, njit_inline
from planner.robot.chain_frames import chain_frames_into
from planner.robot.quaternion import rotation_entries

# the dispatcher holds the Python function as py_func (none under NUMBA_DISABLE_JIT=1, where
# chain_frames_into is that function)
_chain_frames = njit_inline(getattr(chain_frames_into, "py_func", chain_frames_into))
"""`chain_frames_into` (its Python function, compiled again) inlined into the loop below: its
call cost ~100 ns a cycle; the planner's compiled function is unchanged."""

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


@njit_inline
def _kinetic_energy(
    dq: FloatArray,
    R: FloatArray,
    p: FloatArray,
    axis: FloatArray,
    prismatic: BoolArray,
    support: BoolArray,
    mass: FloatArray,
    lever: FloatArray,
    inertia: FloatArray,
    axes: FloatArray,
) -> float:
    """½ Σ_k (m_k |v_c,k|² + ω_kᵀ I_k ω_k) of the bodies moved by the joints (axes: scratch
    (n, 3), each joint's axis in the base frame)."""
    n = dq.shape[0]
    for j in range(n):
        for i in range(3):
            axes[j, i] = R[j, i, 0] * axis[j, 0] + R[j, i, 1] * axis[j, 1] + R[j, i, 2] * axis[j, 2]
    ke = 0.0
    for k in range(n):
        lx, ly, lz = lever[k, 0], lever[k, 1], lever[k, 2]
        c0 = p[k, 0] + R[k, 0, 0] * lx + R[k, 0, 1] * ly + R[k, 0, 2] * lz
        c1 = p[k, 1] + R[k, 1, 0] * lx + R[k, 1, 1] * ly + R[k, 1, 2] * lz
        c2 = p[k, 2] + R[k, 2, 0] * lx + R[k, 2, 1] * ly + R[k, 2, 2] * lz
        v0 = v1 = v2 = 0.0
        o0 = o1 = o2 = 0.0
        for j in range(n):
            if not support[k, j]:
                continue
            a0, a1, a2 = axes[j, 0], axes[j, 1], axes[j, 2]
            w = dq[j]
            if prismatic[j]:
                v0 += w * a0
                v1 += w * a1
                v2 += w * a2
            else:
                r0 = c0 - p[j, 0]
                r1 = c1 - p[j, 1]
                r2 = c2 - p[j, 2]
                v0 += w * (a1 * r2 - a2 * r1)
                v1 += w * (a2 * r0 - a0 * r2)
                v2 += w * (a0 * r1 - a1 * r0)
                o0 += w * a0
                o1 += w * a1
                o2 += w * a2
        # ω in body k's frame, then ωᵀ I ω
        b0 = R[k, 0, 0] * o0 + R[k, 1, 0] * o1 + R[k, 2, 0] * o2
        b1 = R[k, 0, 1] * o0 + R[k, 1, 1] * o1 + R[k, 2, 1] * o2
        b2 = R[k, 0, 2] * o0 + R[k, 1, 2] * o1 + R[k, 2, 2] * o2
        Ik = inertia[k]
        rot = (
            b0 * (Ik[0, 0] * b0 + Ik[0, 1] * b1 + Ik[0, 2] * b2)
            + b1 * (Ik[1, 0] * b0 + Ik[1, 1] * b1 + Ik[1, 2] * b2)
            + b2 * (Ik[2, 0] * b0 + Ik[2, 1] * b1 + Ik[2, 2] * b2)
        )
        ke += 0.5 * (mass[k] * (v0 * v0 + v1 * v1 + v2 * v2) + rot)
    return ke


@njit_inline
def _world_point(
    R: FloatArray,
    p: FloatArray,
    j: int,
    x: FloatArray,
    s: int,
    Rb: FloatArray,
    pb: FloatArray,
    tmp: FloatArray,
    out: FloatArray,
) -> None:
    """out[s] = Rb (R[j] x[s] + p[j]) + pb: a point of joint j's frame in the world
    (indexes, not array views: a view per point cost its reference counting)."""
    for i in range(3):
        tmp[i] = (R[j, i, 0] * x[s, 0] + R[j, i, 1] * x[s, 1] + R[j, i, 2] * x[s, 2]) + p[j, i]
    for i in range(3):
        out[s, i] = (Rb[i, 0] * tmp[0] + Rb[i, 1] * tmp[1] + Rb[i, 2] * tmp[2]) + pb[i]


@njit_inline
def _cycle_state(
    columns: FloatArray, c: int, n: int, q: FloatArray, dq: FloatArray, pose: FloatArray
) -> bool:
    """Cycle c's q, q̇ and platform pose out of the stacked columns (a pose that is all NaN:
    a fixed robot, at the world origin); whether they and t are finite (`series.state_ok`)."""
    ok = math.isfinite(columns[0, c])
    for j in range(n):
        q[j] = columns[1 + j, c]
        dq[j] = columns[1 + n + j, c]
        ok = ok and math.isfinite(q[j]) and math.isfinite(dq[j])
    unset = True
    at = 4 + 2 * n
    for i in range(7):
        pose[i] = columns[at + i, c]
        unset = unset and math.isnan(pose[i])
    if unset:
        for i in range(7):
            pose[i] = 0.0
        pose[6] = 1.0
    for i in range(7):
        ok = ok and math.isfinite(pose[i])
    return ok


_rotation_entries = njit_inline(rotation_entries)


@njit_inline
def _base_rotation(pose: FloatArray, Rb: FloatArray) -> None:
    """The platform's rotation from its quaternion xyzw (`planner.robot.quaternion`'s
    rotation_entries compiled in, as the reference's `series.base_rotations` computes it)."""
    (
        Rb[0, 0], Rb[0, 1], Rb[0, 2], Rb[1, 0], Rb[1, 1], Rb[1, 2], Rb[2, 0], Rb[2, 1], Rb[2, 2]
    ) = _rotation_entries(pose[3], pose[4], pose[5], pose[6])  # fmt: skip


@njit_inline
def _tracking_error(
    columns: FloatArray, c: int, n: int, Rb: FloatArray, pose: FloatArray, x_base: FloatArray
) -> float:
    """‖x_ref(t_c) − x_world‖, x_ref(t_c) the previous record's target, x_world the end
    effector moved by the platform pose; in the order numpy's `series.tracking` sums them (its
    einsum over j adds terms 0 and 2 in one SIMD lane, then term 1; the norm adds left to
    right), so the column is the reference's to the bit."""
    at = 1 + 2 * n
    d2 = 0.0
    for i in range(3):
        xw = ((Rb[i, 0] * x_base[0] + Rb[i, 2] * x_base[2]) + Rb[i, 1] * x_base[1]) + pose[i]
        d = columns[at + i, c - 1] - xw
        d2 = d * d if i == 0 else d2 + d * d
    return math.sqrt(d2)


@njit_inline
def _sphere_bound(A: FloatArray, B: FloatArray, s: int, centre: FloatArray, k: int) -> float:
    """‖c_k − segment A_s B_s‖: with R_k the radius of a ball about c_k holding polytope k,
    this minus R_k bounds the signed distance of the segment to it from below (outside: the
    ball is nearer; inside: moving the segment by R_k − ‖·‖ away from c_k clears the ball, so
    the penetration depth is at most that)."""
    u0 = B[s, 0] - A[s, 0]
    u1 = B[s, 1] - A[s, 1]
    u2 = B[s, 2] - A[s, 2]
    w0 = centre[k, 0] - A[s, 0]
    w1 = centre[k, 1] - A[s, 1]
    w2 = centre[k, 2] - A[s, 2]
    uu = u0 * u0 + u1 * u1 + u2 * u2
    t = (w0 * u0 + w1 * u1 + w2 * u2) / uu if uu > 0.0 else 0.0
    t = min(max(t, 0.0), 1.0)
    r0 = w0 - t * u0
    r1 = w1 - t * u1
    r2 = w2 - t * u2
    return math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)


@njit_inline
def _box_gap2(
    A: FloatArray, B: FloatArray, s: int, lo: FloatArray, hi: FloatArray, k: int
) -> float:
    """The squared gap between the box about segment A_s B_s and polytope k's box (lo[k],
    hi[k], of its extreme points): where it is > 0, the segment is at least its root from the
    polytope (disjoint boxes bound the distance of what they hold from below); 0 where they
    touch, which says nothing, not even of a penetration. Without branches: whether an axis
    has a gap is as good as random a pair to the next."""
    g2 = 0.0
    for i in range(3):
        a, b = A[s, i], B[s, i]
        g = max(max(lo[k, i] - max(a, b), min(a, b) - hi[k, i]), 0.0)
        g2 += g * g
    return g2


@njit_inline
def _pair_bound(
    A: FloatArray,
    B: FloatArray,
    s: int,
    k: int,
    solid: BoolArray,
    lb_normals: FloatArray,
    lb_offsets: FloatArray,
    lb_none: BoolArray,
    centre: FloatArray,
    ball: FloatArray,
) -> float:
    """A lower bound on the signed distance of segment A_s B_s to polytope k: the larger of its
    facet planes' (what bounds a box) and, for an obstacle that is no solid, a ball's about it
    (what bounds a flat polygon in its plane; for a box the planes' bound is the tighter one
    where it matters)."""
    best = -np.inf if solid[k] else _sphere_bound(A, B, s, centre, k) - ball[k]
    if lb_none[k]:
        return best
    for f in range(lb_normals.shape[1]):
        va = A[s, 0] * lb_normals[k, f, 0] + A[s, 1] * lb_normals[k, f, 1]
        va = va + A[s, 2] * lb_normals[k, f, 2] - lb_offsets[k, f]
        vb = B[s, 0] * lb_normals[k, f, 0] + B[s, 1] * lb_normals[k, f, 1]
        vb = vb + B[s, 2] * lb_normals[k, f, 2] - lb_offsets[k, f]
        best = max(best, min(va, vb))
    return best


@njit
def measured_cycles(
    columns: FloatArray,
    index: IntArray,
    gap: tuple[float, float],
    chain: tuple[IntArray, FloatArray, FloatArray, FloatArray, BoolArray, BoolArray],
    bodies: tuple[FloatArray, FloatArray, FloatArray],
    ee_joint: int,
    ee_p: FloatArray,
    shapes: tuple[IntArray, FloatArray, FloatArray, FloatArray],
    polys: tuple[Any, ...],
    bounds: tuple[
        FloatArray, FloatArray, BoolArray, FloatArray, FloatArray, FloatArray, FloatArray
    ],
    facets: tuple[IntArray, IntArray, FloatArray, BoolArray],
    prune_slack: float,
    ke: FloatArray,
    tracking_error: FloatArray,
    clearance: FloatArray,
) -> bool:
    """ke[k], tracking_error[k] and clearance[k] (inf when there is nothing to measure) of
    every cycle k, NaN where undefined: a cycle whose t, q, q̇ or platform pose is not finite;
    for the tracking error also the first cycle and one after a gap (index step ≠ 1 or a time
    step off Δt by more than the tolerance: gap = (Δt, tolerance in s)). ``columns``: the
    stacked float columns t, q_0…, dq_0…, x_ref_0…2, base_pose_0…6 (one row each, N cycles).
    False when a capsule end point is not finite (the reference refuses such a cycle)."""
    parent, place_R, place_p, axis, prismatic, support = chain
    mass, lever, inertia = bodies
    shape_joint, shape_a, shape_b, radius = shapes
    normals, offsets, hp_normals, hp_offsets, edge_a, edge_d, edge_inv, verts, solid, flat = polys
    lb_normals, lb_offsets, lb_none, centre, ball, box_lo, box_hi = bounds
    dt, gap_tol = gap
    n = axis.shape[0]
    S = radius.shape[0]
    P = solid.shape[0]
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    Mx = np.empty((3, 3))
    L = np.empty((3, 3))
    lp = np.empty(3)
    q = np.empty(n)
    dq = np.empty(n)
    pose = np.empty(7)
    Rb = np.empty((3, 3))
    x_base = np.empty(3)
    A = np.empty((S, 3))
    B = np.empty((S, 3))
    planes = np.empty((3, normals.shape[1] + 1))
    tmp = np.empty(3)
    axes = np.empty((n, 3))
    # per pair (s·P + k): its last exact distance (no radius), the segment's ends then and the
    # lower bound it carries on later cycles (`carried_bound`)
    last_d = np.empty(S * P)
    then_a = np.zeros((S * P, 3))  # zeros, not garbage: no NaN in a bound's arithmetic
    then_b = np.zeros((S * P, 3))
    carried = np.full(S * P, -np.inf)
    known = np.zeros(S * P, np.bool_)
    # per segment: a lower bound on its distance to every polytope but seg_x[s] (the nearest
    # when it was found; −1: none left out) when its ends were seg_a[s], seg_b[s]
    seg_lb = np.full(S, -np.inf)
    seg_a = np.zeros((S, 3))
    seg_b = np.zeros((S, 3))
    seg_x = np.full(S, -1)
    seg_mag = np.empty(S)  # this cycle's largest |coordinate| of each segment
    poly_mag = np.zeros(P)
    for k in range(P):
        for m in range(verts.shape[1]):
            for i in range(3):
                poly_mag[k] = max(poly_mag[k], abs(verts[k, m, i]))
    poly_reach = poly_mag.max() if P > 0 else 0.0
    nearest = 0  # the previous cycle's nearest pair (s·P + k)
    prev_ok = False
    for c in range(columns.shape[1]):
        ok = _cycle_state(columns, c, n, q, dq, pose)
        step_ok = ok and prev_ok and index[c] - index[c - 1] == 1
        step_ok = step_ok and abs((columns[0, c] - columns[0, c - 1]) - dt) <= gap_tol
        prev_ok = ok
        if not ok:
            ke[c] = np.nan
            tracking_error[c] = np.nan
            clearance[c] = np.nan
            continue
        _base_rotation(pose, Rb)
        _chain_frames(q, parent, place_R, place_p, axis, prismatic, R, p, Mx, L, lp)
        ke[c] = _kinetic_energy(dq, R, p, axis, prismatic, support, mass, lever, inertia, axes)
        for i in range(3):
            if ee_joint < 0:
                x_base[i] = ee_p[i]
            else:
                x_base[i] = (
                    R[ee_joint, i, 0] * ee_p[0]
                    + R[ee_joint, i, 1] * ee_p[1]
                    + R[ee_joint, i, 2] * ee_p[2]
                    + p[ee_joint, i]
                )
        tracking_error[c] = _tracking_error(columns, c, n, Rb, pose, x_base) if step_ok else np.nan
        if S == 0 or P == 0:
            clearance[c] = np.inf
            continue
        for s in range(S):
            j = shape_joint[s]
            _world_point(R, p, j, shape_a, s, Rb, pose, tmp, A)
            _world_point(R, p, j, shape_b, s, Rb, pose, tmp, B)
            mag = 0.0
            for i in range(3):
                if not (np.isfinite(A[s, i]) and np.isfinite(B[s, i])):
                    return False
                mag = max(mag, max(abs(A[s, i]), abs(B[s, i])))
            seg_mag[s] = mag
        # the previous cycle's nearest pair first (the first cycle's: pair 0), exactly: it
        # bounds the minimum from above. Then each segment's pairs, unless what the segment
        # carries shows them all beyond the best distance so far by more than the slack (they
        # cannot be the minimum), then each pair unless a bound shows that of it: disjoint
        # boxes at that distance, the bound its last exact distance carries, its own bound.
        # A pair whose segment has not moved since its last exact distance has that distance.
        out_d = np.inf
        sh0, k0 = nearest // P, nearest % P
        sh = sh0
        for t in range(S):
            rs = radius[sh]
            seg_scale = 1.0 + seg_mag[sh]
            whole = False  # every pair of the segment but seg_x's beyond reach
            fresh = np.inf  # the least bound found on its pairs (but the nearest)
            k = k0
            for u in range(P):
                pair = sh * P + k
                scale = seg_scale + poly_mag[k]
                if t > 0 or u > 0:
                    limit = out_d + prune_slack
                    if u == (1 if t == 0 else 0):
                        lower = carried_lower(A, B, sh, seg_a, seg_b, sh, seg_lb[sh])
                        whole = apart(lower, seg_scale + poly_reach, limit + rs)
                    if whole and k != seg_x[sh]:
                        k = k + 1 if k + 1 < P else 0
                        continue
                    g2 = _box_gap2(A, B, sh, box_lo, box_hi, k)
                    lr = limit + rs
                    if g2 > 0.0 and (lr < 0.0 or g2 > lr * lr):
                        if not whole:
                            fresh = min(fresh, math.sqrt(g2) - ROUNDING_MARGIN * scale)
                        k = k + 1 if k + 1 < P else 0
                        continue
                    lower = carried_lower(A, B, sh, then_a, then_b, pair, carried[pair])
                    if apart(lower, scale, lr):
                        fresh = min(fresh, lower)
                        k = k + 1 if k + 1 < P else 0
                        continue
                    b = _pair_bound(
                        A, B, sh, k, solid, lb_normals, lb_offsets, lb_none, centre, ball
                    )  # fmt: skip
                    if not b - rs <= limit:
                        fresh = min(fresh, max(b - ROUNDING_MARGIN * scale, lower))
                        k = k + 1 if k + 1 < P else 0
                        continue
                if known[pair] and same_ends(A, B, sh, then_a, then_b, pair):
                    d = last_d[pair]
                else:
                    d = bounded_segment_distance(
                        A, B, sh, k, normals, offsets, hp_normals, hp_offsets, edge_a, edge_d,
                        edge_inv, verts, solid, flat, facets, prune_slack, planes,
                    )  # fmt: skip
                    uu = 0.0
                    for i in range(3):
                        then_a[pair, i] = A[sh, i]
                        then_b[pair, i] = B[sh, i]
                        uu += (B[sh, i] - A[sh, i]) * (B[sh, i] - A[sh, i])
                    last_d[pair] = d
                    known[pair] = True
                    carried[pair] = carried_bound(d, uu, scale)
                if t > 0 or u > 0:
                    fresh = min(fresh, carried[pair])
                d -= rs
                if (t == 0 and u == 0) or d < out_d:
                    out_d, nearest = d, pair
                k = k + 1 if k + 1 < P else 0
            if not whole:
                seg_lb[sh] = fresh
                seg_x[sh] = k0 if t == 0 else -1
                for i in range(3):
                    seg_a[sh, i] = A[sh, i]
                    seg_b[sh, i] = B[sh, i]
            sh = sh + 1 if sh + 1 < S else 0
        clearance[c] = out_d
    return True
