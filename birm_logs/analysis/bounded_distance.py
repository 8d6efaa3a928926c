"""`clearance_kernel.segment_distance` (the exact signed distance of a segment to a convex
polytope, the minimum over its candidate values) computing fewer of the candidates: the same
value to the bit, at a fraction of the cost where the segment is near one feature.

segment_distance returns the minimum of every candidate value (each endpoint's distance to
each facet it projects into and to each edge, or its depth inside a solid; the segment's
distance to each vertex and to each edge at interior closest points), or the penetration depth.
This one computes each candidate it computes by the same expression, so the minimum is the same
value, and skips a candidate only when a lower bound on it exceeds the least candidate value
found so far, U, by more than a margin that covers the rounding of both:

- an endpoint x whose largest facet-plane value nᵀx − b exceeds U (every point of the polytope
  is at least that far): all of x's candidates;
- an edge or a vertex lies on facet planes (`feature_facets`): x is at least |nᵀx − b| of
  each from it, a point of the segment at least the least |nᵀz − b| over the segment;
- a facet's candidate |nᵀx − b| is known before its in-facet test: that test is skipped when
  the value is not below U (no bound: the value itself);
- where every edge lies on two planes and every vertex on three (a solid's), fewer planes
  within U + margin than that rule them all out without a look at each.

The margin matters: with none, rounding lets 5 of the test's 2400 random segments get another
value (a candidate a little below its bound); with ROUNDING_MARGIN none does.

An endpoint inside a solid gives a negative candidate, below every other (none is negative):
then only such candidates are computed. The penetration depth is computed as segment_distance
does it. tests/analysis/test_bounded_distance.py holds the two equal bit for bit on random
segments and polytopes of every kind.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from birm_logs.analysis.clearance_kernel import PARALLEL, penetration
from planner.jit import njit_inline

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

ROUNDING_MARGIN = 1e-11
"""Relative to the coordinates' magnitude (1 + the largest |coordinate| of the segment and the
polytope): what is added to the caller's slack before a bound may skip a candidate. The values
compared are a few flops each (errors ~1e-15 of the magnitude) and a feature lies on its facet
planes to 1e-12 of it (`feature_facets`)."""

ON_PLANE = 1e-12
"""A feature lies on a facet plane when both its ends are within this (relative to the
polytope's magnitude) of it; only then is the plane used to bound its distance."""


def feature_facets(
    normals: FloatArray, offsets: FloatArray, edge_a: FloatArray, edge_d: FloatArray,
    verts: FloatArray,
) -> tuple[IntArray, IntArray, FloatArray, BoolArray]:  # fmt: skip
    """For padded polytope features (P, F facets, E edges, M vertices): two facets each edge
    lies on (P, E, 2) and three each vertex lies on (P, M, 3), F where there are fewer (the
    bounded distance reads a zero there, no bound), each polytope's magnitude (P,), the
    largest |coordinate| of its vertices (inf where a normal is not of unit length: then nothing
    is skipped; |nᵀx − b| ≤ distance needs ‖n‖ = 1), and whether every edge has its two facets
    and every vertex its three (P, 2): then fewer planes that near rule them all out."""
    P, F = offsets.shape
    reach = np.abs(verts).reshape(P, -1).max(axis=1, initial=0.0)
    length = np.sqrt((normals * normals).sum(axis=-1))  # (P, F)
    # a normal neither of unit length nor zero (the dummy facet of a segment or a point) would
    # make a plane's value no bound: such a polytope's candidates are never skipped
    planes_bound = ((np.abs(length - 1.0) <= 1e-12) | (length == 0.0)).all(axis=1)
    reach[~planes_bound] = np.inf
    tol = ON_PLANE * (1.0 + reach)[:, None, None]

    def on(points: FloatArray) -> NDArray[np.bool_]:  # (P, X, 3) -> (P, X, F)
        dev = np.abs(np.einsum("pxi,pfi->pxf", points, normals) - offsets[:, None, :])
        return dev <= tol

    def first(mask: NDArray[np.bool_], k: int) -> IntArray:
        """The first k facets of each row that hold, F (no bound) past the last."""
        rank = np.sort(np.where(mask, np.arange(F), F), axis=-1)
        pad = np.full((*rank.shape[:-1], max(0, k - F)), F)
        return np.concatenate([rank, pad], axis=-1)[..., :k].astype(np.int64)

    edge_facets = first(on(edge_a) & on(edge_a + edge_d), 2)
    vert_facets = first(on(verts), 3)
    complete = np.column_stack(
        [(edge_facets < F).reshape(P, -1).all(axis=1), (vert_facets < F).reshape(P, -1).all(axis=1)]
    )
    return edge_facets, vert_facets, reach, complete


@njit_inline
def bounded_segment_distance(
    A: FloatArray, B: FloatArray, seg: int, p: int, normals: FloatArray, offsets: FloatArray,
    hp_normals: FloatArray, hp_offsets: FloatArray, edge_a: FloatArray, edge_d: FloatArray,
    edge_inv: FloatArray, verts: FloatArray, solid: BoolArray, flat: BoolArray,
    facets: tuple[IntArray, IntArray, FloatArray, BoolArray], slack: float, sv: FloatArray,
) -> float:  # fmt: skip
    """`segment_distance` of the segment A[seg]–B[seg] to polytope p, to the bit, skipping
    candidates whose bound exceeds the least one found by more than ``slack`` (m; inf: none
    skipped) plus the rounding margin; ``facets``: `feature_facets` of the polytopes; sv:
    scratch (3, facets + 1). One body, no helpers taking arrays: an inlined helper's array
    arguments kept their reference counting in the loop (~60 ns a pair on Bridge-I). The one
    exception, `clearance_kernel.penetration`, is reached only when every facet plane leaves
    the segment possibly inside."""
    edge_facets, vert_facets, reach, complete = facets
    nf = normals.shape[1]
    ne = edge_a.shape[1]
    nk = hp_normals.shape[2]
    a0, a1, a2 = A[seg, 0], A[seg, 1], A[seg, 2]
    b0, b1, b2 = B[seg, 0], B[seg, 1], B[seg, 2]
    mag = max(max(max(abs(a0), abs(a1)), max(abs(a2), abs(b0))), max(abs(b1), abs(b2)))
    margin = slack + ROUNDING_MARGIN * (1.0 + mag + reach[p])
    # sv[0], sv[1]: the ends' facet-plane values nᵀx − b; sv[2]: the least |nᵀz − b| over the
    # segment's points z; entry nf: 0 (no facet, no bound)
    smax0 = -np.inf
    smax1 = -np.inf
    pb = -np.inf  # the segment's plane bound: no point of it is nearer than this
    for f in range(nf):
        n0, n1, n2 = normals[p, f, 0], normals[p, f, 1], normals[p, f, 2]
        v0 = a0 * n0 + a1 * n1 + a2 * n2 - offsets[p, f]
        v1 = b0 * n0 + b1 * n1 + b2 * n2 - offsets[p, f]
        sv[0, f] = v0
        sv[1, f] = v1
        smax0 = v0 if v0 > smax0 else smax0
        smax1 = v1 if v1 > smax1 else smax1
        sv[2, f] = min(abs(v0), abs(v1)) if v0 * v1 > 0.0 else 0.0
        pb = max(pb, min(v0, v1))
    sv[0, nf] = 0.0
    sv[1, nf] = 0.0
    sv[2, nf] = 0.0
    sol = bool(solid[p])
    U = np.inf
    # an end inside the solid: its depth (negative) is below every other candidate
    if sol and smax0 < 0.0:
        U = smax0
    if sol and smax1 < 0.0:
        U = min(U, smax1)
    u0 = b0 - a0
    u1 = b1 - a1
    u2 = b2 - a2
    uu = u0 * u0 + u1 * u1 + u2 * u2
    for end in range(2):
        # the end's candidates (`clearance_kernel._point_distance`), all at least smax away
        smax = smax0 if end == 0 else smax1
        if U < 0.0 or smax > U + margin:
            continue
        x0, x1, x2 = (a0, a1, a2) if end == 0 else (b0, b1, b2)
        # the nearest plane first: where x projects into that facet, its value is x's distance
        best = 0
        for f in range(1, nf):
            if sv[end, f] > sv[end, best]:
                best = f
        for r in range(nf):
            f = best if r == 0 else (r - 1 if r <= best else r)
            v = abs(sv[end, f])
            if not v < U:
                continue
            inside = True  # segment_distance's hmax ≤ 0 (a NaN value counts for nothing)
            for k in range(nk):
                h = x0 * hp_normals[p, f, k, 0] + x1 * hp_normals[p, f, k, 1]
                if h + x2 * hp_normals[p, f, k, 2] - hp_offsets[p, f, k] > 0.0:
                    inside = False
                    break
            if inside:
                U = v
        if complete[p, 0]:  # each edge lies on two planes: fewer than two within reach, none
            near = 0
            for f in range(nf):
                near += abs(sv[end, f]) <= U + margin
            if near < 2:
                continue
        for e in range(ne):
            lb = max(abs(sv[end, edge_facets[p, e, 0]]), abs(sv[end, edge_facets[p, e, 1]]))
            if max(lb, smax) > U + margin:
                continue
            w0 = x0 - edge_a[p, e, 0]
            w1 = x1 - edge_a[p, e, 1]
            w2 = x2 - edge_a[p, e, 2]
            d0, d1, d2 = edge_d[p, e, 0], edge_d[p, e, 1], edge_d[p, e, 2]
            t = (w0 * d0 + w1 * d1 + w2 * d2) * edge_inv[p, e]
            t = min(max(t, 0.0), 1.0)
            r0 = w0 - t * d0
            r1 = w1 - t * d1
            r2 = w2 - t * d2
            v = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            if v < U:
                U = v
    # the segment's candidates (each at least pb away); where every vertex lies on three
    # planes and every edge on two, fewer planes within reach rule them all out
    go = not (U < 0.0 or pb > U + margin)
    near = 0
    if go:
        for f in range(nf):
            near += sv[2, f] <= U + margin
    if go and (near >= 3 or not complete[p, 1]):
        uinv = 1.0 / uu if uu > 0.0 else 0.0
        for m in range(verts.shape[1]):
            lb = max(sv[2, vert_facets[p, m, 0]], sv[2, vert_facets[p, m, 1]])
            if max(max(lb, sv[2, vert_facets[p, m, 2]]), pb) > U + margin:
                continue
            w0 = verts[p, m, 0] - a0
            w1 = verts[p, m, 1] - a1
            w2 = verts[p, m, 2] - a2
            t = min(max((w0 * u0 + w1 * u1 + w2 * u2) * uinv, 0.0), 1.0)
            r0 = w0 - t * u0
            r1 = w1 - t * u1
            r2 = w2 - t * u2
            d = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            if d < U:
                U = d
    if go and (near >= 2 or not complete[p, 0]):
        for k in range(ne):
            lb = max(sv[2, edge_facets[p, k, 0]], sv[2, edge_facets[p, k, 1]])
            if max(lb, pb) > U + margin:
                continue
            D0, D1, D2 = edge_d[p, k, 0], edge_d[p, k, 1], edge_d[p, k, 2]
            w0 = a0 - edge_a[p, k, 0]
            w1 = a1 - edge_a[p, k, 1]
            w2 = a2 - edge_a[p, k, 2]
            e = D0 * D0 + D1 * D1 + D2 * D2
            bb = u0 * D0 + u1 * D1 + u2 * D2
            c = w0 * u0 + w1 * u1 + w2 * u2
            fd = w0 * D0 + w1 * D1 + w2 * D2
            den = uu * e - bb * bb
            if not den > PARALLEL * uu * e:
                continue
            se = (bb * fd - c * e) / den
            te = (uu * fd - bb * c) / den
            if not (se > 0.0 and se < 1.0 and te > 0.0 and te < 1.0):
                continue
            r0 = w0 + se * u0 - te * D0
            r1 = w1 + se * u1 - te * D1
            r2 = w2 + se * u2 - te * D2
            d = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            if d < U:
                U = d
    d_out = U
    if not (sol or flat[p]):
        return d_out
    # the penetration depth as segment_distance computes it
    depth = np.inf
    for f in range(nf):
        h = -min(sv[0, f], sv[1, f])
        if h < depth:
            depth = h
    if not depth > 0.0:
        return d_out
    return penetration(
        depth, d_out, a0, a1, a2, b0, b1, b2, u0, u1, u2, uu, p, edge_d, verts, hp_normals,
        hp_offsets, sol, sv[0, 0], sv[1, 0],
    )  # fmt: skip
