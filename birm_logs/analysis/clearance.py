"""Exact robot–bridge clearance of logged cycles: every URDF collision capsule/sphere under the
logged joint placements and platform pose against every logged obstacle polytope
(planner.geometry.polytope_distance, vectorised over cycles). Distances are signed, in metres,
world frame; inf when nothing can be measured."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from birm_logs.analysis.logged_model import LoggedModel
from planner.geometry.polytope import ConvexPolytope
from planner.geometry.polytope_distance import capsules_polytopes_distance
from planner.robot.quaternion import quat_to_matrices

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_DISTANCE_ROWS = 1024
"""Cycles per vectorised distance call (bounds the (cycles × shapes × polytopes × features)
intermediates to a few tens of MB)."""


def shape_segments_world(
    lm: LoggedModel, joint_H: FloatArray, base_pose: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Capsule axis end points (N, S, 3) in the world frame from the joint placements
    `joint_H` (N, n, 4, 4) in the base frame and the platform poses (N, 7)."""
    H = joint_H[:, lm.shape_joint]  # (N, S, 4, 4)
    R, p = H[..., :3, :3], H[..., :3, 3]
    a = np.einsum("nsij,sj->nsi", R, lm.shape_a) + p
    b = np.einsum("nsij,sj->nsi", R, lm.shape_b) + p
    Rb = quat_to_matrices(base_pose[:, 3:7])
    pb = base_pose[:, None, :3]
    return np.einsum("nij,nsj->nsi", Rb, a) + pb, np.einsum("nij,nsj->nsi", Rb, b) + pb


def clearance_pairs(lm: LoggedModel, joint_H: FloatArray, base_pose: FloatArray) -> FloatArray:
    """Signed distances (N, S, P) of every robot shape to every obstacle (m)."""
    n = joint_H.shape[0]
    S = lm.shape_radius.size
    if lm.obstacles is None or S == 0:
        return np.full((n, S, 0), np.inf)
    P = len(lm.obstacles)
    out = np.empty((n, S, P))
    for s in range(0, n, _DISTANCE_ROWS):
        e = min(n, s + _DISTANCE_ROWS)
        A, B = shape_segments_world(lm, joint_H[s:e], base_pose[s:e])
        res = capsules_polytopes_distance(
            A.reshape(-1, 3), B.reshape(-1, 3), np.tile(lm.shape_radius, e - s), lm.obstacles
        )
        out[s:e] = res.distance.reshape(e - s, S, P)
    return out


def _lower_bounds(A: FloatArray, B: FloatArray, r: FloatArray, poly: ConvexPolytope) -> FloatArray:
    """A cheap lower bound (Q,) on the signed capsule–polytope distance: the largest, over the
    facet planes nᵀx ≤ b, of the smaller end-point value of nᵀx − b (a linear function's minimum
    over a segment is at an end point), minus the radius. It also bounds a penetration from
    below, since the exact depth is at most the support in a facet direction."""
    N, off = poly.facet_normals, poly.facet_offsets
    if not N.shape[0]:
        return np.full(A.shape[0], -np.inf)
    return np.asarray(np.minimum(A @ N.T - off, B @ N.T - off).max(axis=1) - r)


PRUNE_SLACK = 1e-9
"""m: a pair is computed exactly unless its lower bound exceeds the cycle's best upper bound by
more than this (round-off guard; the pruning never changes the result)."""


def _exact_pairs(
    A: FloatArray,
    B: FloatArray,
    r: FloatArray,
    polys: Sequence[ConvexPolytope],
    todo: BoolArray,
    exact: FloatArray,
) -> None:
    """Fill exact[c, s·P + j] for the marked (cycle c, shape s, polytope j) pairs."""
    m, SP = todo.shape
    P = len(polys)
    S = SP // P
    t3 = todo.reshape(m, S, P)
    e3 = exact.reshape(m, S, P)
    for j, poly in enumerate(polys):
        c, sh = np.nonzero(t3[:, :, j])
        if c.size:
            k = c * S + sh
            res = capsules_polytopes_distance(A[k], B[k], r[k], [poly])
            e3[c, sh, j] = res.distance[:, 0]


def min_clearance(lm: LoggedModel, joint_H: FloatArray, base_pose: FloatArray) -> FloatArray:
    """Exact per-cycle minimum (N,) over all shape × obstacle pairs of the signed distance (m).

    Equal to the minimum of `clearance_pairs`, computed faster: pairs whose cheap lower bound
    (facet planes) exceeds the exact distance of the cycle's most promising pair cannot be the
    minimum and are skipped; the others get the exact `planner.geometry.polytope_distance` capsule
    computation.
    inf when nothing can be measured.
    """
    n = joint_H.shape[0]
    S = lm.shape_radius.size
    if lm.obstacles is None or S == 0 or n == 0:
        return np.full(n, np.inf)
    polys = lm.obstacles.polytopes
    out = np.empty(n)
    for s0 in range(0, n, _DISTANCE_ROWS):
        e0 = min(n, s0 + _DISTANCE_ROWS)
        m = e0 - s0
        A, B = shape_segments_world(lm, joint_H[s0:e0], base_pose[s0:e0])
        A, B = A.reshape(-1, 3), B.reshape(-1, 3)
        r = np.tile(lm.shape_radius, m)
        P = len(polys)
        lb = np.stack([_lower_bounds(A, B, r, poly) for poly in polys], axis=1).reshape(m, S * P)
        exact = np.full((m, S * P), np.inf)
        # the pair with the smallest lower bound, computed exactly, bounds the minimum from above
        first = np.argmin(lb, axis=1)
        todo = np.zeros((m, S * P), dtype=bool)
        todo[np.arange(m), first] = True
        _exact_pairs(A, B, r, polys, todo, exact)
        best = exact.min(axis=1)
        todo = (lb <= (best + PRUNE_SLACK)[:, None]) & ~np.isfinite(exact)
        _exact_pairs(A, B, r, polys, todo, exact)
        out[s0:e0] = exact.reshape(m, -1).min(axis=1)
    return out
