"""The lower bound a clearance distance carries to later cycles
(birm_logs/analysis/measured_kernel.py): on a slow trajectory, or one that keeps near an
obstacle, the boxes about a segment and an obstacle say little of pairs a few centimetres
farther than the nearest, while the segment moves a few millimetres a cycle; the distance
computed some cycles ago, less how far the segment has moved since, still shows such a pair
cannot be the minimum. The kernel carries one per pair (from its last exact distance) and one
per segment (the least of its pairs' bounds, so that one test can pass over all of them).
tests/analysis/test_carried_bound.py checks the bound against the distance computed at the new
place, for moves from one ulp to metres."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from birm_logs.analysis.bounded_distance import ROUNDING_MARGIN
from birm_logs.analysis.clearance_kernel import PARALLEL
from planner.jit import njit_inline

FloatArray = NDArray[np.float64]


@njit_inline
def carried_bound(d: float, uu: float, scale: float) -> float:
    """From ``d``, a segment's exact distance to a polytope as computed (a segment of squared
    length ``uu``; ``scale``: 1 + the largest |coordinate| of it and of the polytope), a lower
    bound on its true distance (−inf where there is none: d not clearly positive). The value
    computed is the least of its candidates; it exceeds the true distance by at most their
    rounding and the features' own (ROUNDING_MARGIN · scale), and where an edge and the
    segment count as parallel (clearance_kernel.PARALLEL) by PARALLEL·uu/(2·true distance),
    at most PARALLEL·uu/d where d² > 4·PARALLEL·uu (then the true distance is at least d/2)."""
    if not (d > 0.0 and d * d > 4.0 * PARALLEL * uu):
        return -np.inf
    return d - ROUNDING_MARGIN * scale - PARALLEL * uu / d


@njit_inline
def carried_lower(
    A: FloatArray,
    B: FloatArray,
    s: int,
    then_a: FloatArray,
    then_b: FloatArray,
    at: int,
    bound: float,
) -> float:
    """A lower bound on the true distance of segment A_s B_s to a polytope (or to each of a
    set of them) that was at least ``bound`` (a `carried_bound`) when the segment ran from
    then_a[at] to then_b[at]. Moving the ends by ΔA and ΔB moves every point of the segment by
    at most max(|ΔA|, |ΔB|), and the distance to a convex set is 1-Lipschitz in the segment:
    it is now at least bound − max(|ΔA|, |ΔB|) (the squares' and the root's rounding, a few
    ulps, covered by the factor)."""
    da = 0.0
    db = 0.0
    for i in range(3):
        x = A[s, i] - then_a[at, i]
        y = B[s, i] - then_b[at, i]
        da += x * x
        db += y * y
    return bound - math.sqrt(max(da, db)) * (1.0 + 1e-12)


@njit_inline
def apart(lower: float, scale: float, limit: float) -> bool:
    """Whether a segment whose true distance is at least ``lower`` (> 0: outside) has a
    computed distance beyond ``limit``: the computed one is the true one to within its
    rounding and the features' own (ROUNDING_MARGIN · ``scale``, `carried_bound`'s), and
    outside it is the unsigned distance."""
    return lower - ROUNDING_MARGIN * scale > max(limit, 0.0)


@njit_inline
def same_ends(
    A: FloatArray, B: FloatArray, s: int, then_a: FloatArray, then_b: FloatArray, pair: int
) -> bool:
    """Whether segment s's ends are those of then_a[pair], then_b[pair] to the bit (a zero's
    sign too): then its distance is the one computed then."""
    for i in range(3):
        a, b = A[s, i], B[s, i]
        ta, tb = then_a[pair, i], then_b[pair, i]
        if not (a == ta and b == tb):
            return False
        if math.copysign(1.0, a) != math.copysign(1.0, ta):
            return False
        if math.copysign(1.0, b) != math.copysign(1.0, tb):
            return False
    return True
