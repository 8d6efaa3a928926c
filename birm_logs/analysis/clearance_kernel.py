"""The exact signed distance of a capsule to a convex polytope as one compiled scalar function:
the arithmetic of `planner.geometry.polytope_distance._segment_core` (facets, edges, vertices,
the penetration depth over the facet normals and edge × axis directions), written per pair
instead of vectorised over arrays, for the clearance of every logged cycle
(birm_logs/analysis/measured_kernel.py). Only the distance is computed (no normal or witness
points). The vectorised function is the reference: tests/analysis/test_measured_kernel.py holds
the two equal to rounding.

Polytopes come as `PolytopeSet.features` (padded by repeating a feature, which changes no
minimum or maximum); `p` indexes the polytope.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit, njit_inline

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

PARALLEL = 1e-14
"""An edge and the segment are taken as parallel (their interior closest points not a
candidate; the ends' candidates stand for them) where sin² of their angle is at most this:
there the distance computed exceeds the true one by at most sin·(overlap), or
PARALLEL·(overlap)²/(2·distance) away from touching."""


@njit_inline
def _dot3(a0: float, a1: float, a2: float, b: FloatArray) -> float:
    return a0 * b[0] + a1 * b[1] + a2 * b[2]


@njit_inline
def _plane_values(
    x0: float, x1: float, x2: float, normals: FloatArray, offsets: FloatArray, s: FloatArray
) -> None:
    """s[f] = n_fᵀx − b_f for every facet f of one polytope."""
    for f in range(normals.shape[0]):
        s[f] = _dot3(x0, x1, x2, normals[f]) - offsets[f]


@njit_inline
def _point_distance(
    x0: float,
    x1: float,
    x2: float,
    p: int,
    normals: FloatArray,
    offsets: FloatArray,
    hp_normals: FloatArray,
    hp_offsets: FloatArray,
    edge_a: FloatArray,
    edge_d: FloatArray,
    edge_inv: FloatArray,
    solid: bool,
    s: FloatArray,
) -> float:
    """Signed distance of the point x to polytope p (`_point_core`); leaves the facet plane
    values in s."""
    _plane_values(x0, x1, x2, normals[p], offsets[p], s)
    nf = normals.shape[1]
    d_face = np.inf
    smax = -np.inf
    for f in range(nf):
        hmax = -np.inf
        for k in range(hp_normals.shape[2]):
            h = _dot3(x0, x1, x2, hp_normals[p, f, k]) - hp_offsets[p, f, k]
            if h > hmax:
                hmax = h
        if hmax <= 0.0 and abs(s[f]) < d_face:
            d_face = abs(s[f])
        if s[f] > smax:
            smax = s[f]
    if solid and smax < 0.0:
        return smax
    d2_edge = np.inf
    for e in range(edge_a.shape[1]):
        w0 = x0 - edge_a[p, e, 0]
        w1 = x1 - edge_a[p, e, 1]
        w2 = x2 - edge_a[p, e, 2]
        d = edge_d[p, e]
        t = (w0 * d[0] + w1 * d[1] + w2 * d[2]) * edge_inv[p, e]
        t = min(max(t, 0.0), 1.0)
        r0 = w0 - t * d[0]
        r1 = w1 - t * d[1]
        r2 = w2 - t * d[2]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        if d2 < d2_edge:
            d2_edge = d2
    d_edge = math.sqrt(d2_edge)
    return d_face if d_face <= d_edge else d_edge


@njit_inline
def penetration(
    depth: float, d_out: float, a0: float, a1: float, a2: float, b0: float, b1: float,
    b2: float, u0: float, u1: float, u2: float, uu: float, p: int, edge_d: FloatArray,
    verts: FloatArray, hp_normals: FloatArray, hp_offsets: FloatArray, sol: bool, s00: float,
    s10: float,
) -> float:  # fmt: skip
    """The end of a segment–polytope distance once the facet normals leave the segment A–B
    (u = B − A, uu = |u|²) possibly inside polytope p: ``depth`` (> 0) the least penetration
    over the facet normals, ``d_out`` the distance from outside, s00 and s10 the ends' values
    of facet 0's plane (a flat polygon's). The edge × axis directions lower the depth; −depth
    where the segment is inside (a solid) or crosses the polygon, else d_out. Shared by
    `segment_distance` and `bounded_distance.bounded_segment_distance`, so both give the same
    value."""
    for k in range(edge_d.shape[1]):
        D0, D1, D2 = edge_d[p, k, 0], edge_d[p, k, 1], edge_d[p, k, 2]
        e = D0 * D0 + D1 * D1 + D2 * D2
        c0 = D1 * u2 - D2 * u1
        c1 = D2 * u0 - D0 * u2
        c2 = D0 * u1 - D1 * u0
        ncr = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        lens = math.sqrt(e * uu)
        if not ncr > 1e-12 * (lens if lens > 0 else 1.0):
            continue
        c0 /= ncr
        c1 /= ncr
        c2 /= ncr
        vmax = -np.inf
        vmin = np.inf
        for m in range(verts.shape[1]):
            v = c0 * verts[p, m, 0] + c1 * verts[p, m, 1] + c2 * verts[p, m, 2]
            vmax = max(vmax, v)
            vmin = min(vmin, v)
        wa0 = c0 * a0 + c1 * a1 + c2 * a2
        wa1 = c0 * b0 + c1 * b1 + c2 * b2
        depth = min(depth, vmax - min(wa0, wa1))
        depth = min(depth, -vmin + max(wa0, wa1))
        if not depth > 0.0:
            return d_out
    if sol:
        return -depth
    # a flat polygon: only a transversal crossing through it penetrates
    if not s00 * s10 < 0.0:
        return d_out
    tau = s00 / (s00 - s10)
    x0 = a0 + tau * u0
    x1 = a1 + tau * u1
    x2 = a2 + tau * u2
    for k in range(hp_normals.shape[2]):
        h = x0 * hp_normals[p, 0, k, 0] + x1 * hp_normals[p, 0, k, 1]
        if h + x2 * hp_normals[p, 0, k, 2] - hp_offsets[p, 0, k] > 0.0:
            return d_out
    return -depth


@njit
def segment_distance(
    A: FloatArray,
    B: FloatArray,
    seg: int,
    p: int,
    normals: FloatArray,
    offsets: FloatArray,
    hp_normals: FloatArray,
    hp_offsets: FloatArray,
    edge_a: FloatArray,
    edge_d: FloatArray,
    edge_inv: FloatArray,
    verts: FloatArray,
    solid: BoolArray,
    flat: BoolArray,
    s0: FloatArray,
    s1: FloatArray,
) -> float:
    """Signed distance (m, no radius) of the segment A[seg]–B[seg] to polytope p; s0, s1:
    scratch of one entry per facet (rows, not views: a view per call cost its reference
    counting)."""
    a0, a1, a2 = A[seg, 0], A[seg, 1], A[seg, 2]
    b0, b1, b2 = B[seg, 0], B[seg, 1], B[seg, 2]
    sol = bool(solid[p])
    d0 = _point_distance(
        a0, a1, a2, p, normals, offsets, hp_normals, hp_offsets, edge_a, edge_d, edge_inv,
        sol, s0,
    )  # fmt: skip
    d1 = _point_distance(
        b0, b1, b2, p, normals, offsets, hp_normals, hp_offsets, edge_a, edge_d, edge_inv,
        sol, s1,
    )  # fmt: skip
    u0 = b0 - a0
    u1 = b1 - a1
    u2 = b2 - a2
    uu = u0 * u0 + u1 * u1 + u2 * u2
    uinv = 1.0 / uu if uu > 0.0 else 0.0
    # the polytope's vertices against the segment
    dv2 = np.inf
    for m in range(verts.shape[1]):
        w0 = verts[p, m, 0] - a0
        w1 = verts[p, m, 1] - a1
        w2 = verts[p, m, 2] - a2
        t = min(max((w0 * u0 + w1 * u1 + w2 * u2) * uinv, 0.0), 1.0)
        r0 = w0 - t * u0
        r1 = w1 - t * u1
        r2 = w2 - t * u2
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        if d2 < dv2:
            dv2 = d2
    # its edges against the segment, interior closest points only
    de2 = np.inf
    ne = edge_a.shape[1]
    for k in range(ne):
        D = edge_d[p, k]
        w0 = a0 - edge_a[p, k, 0]
        w1 = a1 - edge_a[p, k, 1]
        w2 = a2 - edge_a[p, k, 2]
        e = D[0] * D[0] + D[1] * D[1] + D[2] * D[2]
        bb = _dot3(u0, u1, u2, D)
        c = w0 * u0 + w1 * u1 + w2 * u2
        fd = _dot3(w0, w1, w2, D)
        den = uu * e - bb * bb
        if not den > PARALLEL * uu * e:
            continue
        se = (bb * fd - c * e) / den
        te = (uu * fd - bb * c) / den
        if not (se > 0.0 and se < 1.0 and te > 0.0 and te < 1.0):
            continue
        r0 = w0 + se * u0 - te * D[0]
        r1 = w1 + se * u1 - te * D[1]
        r2 = w2 + se * u2 - te * D[2]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        if d2 < de2:
            de2 = d2
    d_out = min(min(d0, d1), min(math.sqrt(dv2), math.sqrt(de2)))
    fl = bool(flat[p])
    if not (sol or fl):
        return d_out  # a segment or a point: nothing to be inside of
    # penetration: the origin in O ⊕ (−S); depth = min over candidate directions of h_K
    # (depth ≤ 0 is "not inside" whatever the remaining directions give: stop there)
    depth = np.inf
    for f in range(normals.shape[1]):
        h = -min(s0[f], s1[f])
        if h < depth:
            depth = h
    if not depth > 0.0:
        return d_out
    return penetration(
        depth, d_out, a0, a1, a2, b0, b1, b2, u0, u1, u2, uu, p, edge_d, verts, hp_normals,
        hp_offsets, sol, s0[0], s1[0],
    )  # fmt: skip
