"""The scalar 2-D prism distance: the paper's reduction, one query at a time, as an oracle.

`ScalarPrism(prism)` answers point and capsule queries on one `PrismPolytope` in its (y, z)
cross-section (falling back to the general 3-D path where the 2-D reduction is not exact). The
production path is the vectorised `planner.geometry.prism_distance.PrismSet`; the tests check
both against this and against coal.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.geometry.polytope_distance import (
    CapsuleDistanceResult,
    DistanceResult,
    capsule_polytope_distance,
)
from planner.geometry.prism import PrismPolytope

FloatArray = NDArray[np.float64]


def _vec3(x: ArrayLike, what: str) -> FloatArray:
    v = np.asarray(x, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{what}: expected a finite 3-vector, got {v!r}")
    return v


class ScalarPrism:
    """Point and capsule distances to one prism, computed in its cross-section plane."""

    def __init__(self, prism: PrismPolytope) -> None:
        sec = prism.section  # counter-clockwise
        d = np.roll(sec, -1, axis=0) - sec
        m = np.column_stack([d[:, 1], -d[:, 0]])
        m /= np.linalg.norm(m, axis=1, keepdims=True)
        self.section = sec
        self.x_min = prism.x_min
        self.x_max = prism.x_max
        self.polytope = prism.polytope
        self._m = m
        self._c = np.einsum("ij,ij->i", m, sec)
        self._ea = sec
        self._ed = d
        self._einv = 1.0 / np.einsum("ij,ij->i", d, d)

    def _point2(self, y: FloatArray) -> tuple[float, FloatArray, FloatArray, bool]:
        """Signed 2-D distance of y to the section, unit normal, closest point, inside."""
        h = self._m @ y - self._c
        j = int(np.argmax(h))
        if h[j] <= 0.0:
            return float(h[j]), self._m[j], y - h[j] * self._m[j], True
        W = y - self._ea
        t = np.clip(np.einsum("ij,ij->i", W, self._ed) * self._einv, 0.0, 1.0)
        R = W - t[:, None] * self._ed
        d2 = np.einsum("ij,ij->i", R, R)
        k = int(np.argmin(d2))
        d = float(np.sqrt(d2[k]))
        n = R[k] / d if d > 0 else self._m[j]
        return d, n, y - R[k], False

    def point_distance(self, p: ArrayLike) -> DistanceResult:
        """Exact point–prism distance computed in the cross-section plane."""
        X = _vec3(p, "point")
        d2, n2, c2, in2 = self._point2(X[1:])
        lo, hi = X[0] - self.x_min, self.x_max - X[0]
        dx = max(-lo, -hi, 0.0)  # > 0 beyond an end cap
        ex = np.array([-1.0 if lo < hi else 1.0, 0.0, 0.0])
        xc = min(max(X[0], self.x_min), self.x_max)
        lateral = np.array([0.0, n2[0], n2[1]])
        if dx == 0.0:  # within the slab x_min ≤ x ≤ x_max
            if not in2:
                return DistanceResult(d2, lateral, np.array([X[0], *c2]), False, 0.0)
            depth = min(-d2, lo, hi)
            if depth == -d2:  # a side wall is nearest
                cp = np.array([X[0], *c2])
                return DistanceResult(-depth, lateral, cp, depth > 0, depth)
            cp = np.array([self.x_min if lo < hi else self.x_max, X[1], X[2]])
            return DistanceResult(-depth, ex, cp, depth > 0, depth)
        if in2:  # beyond an end cap, in front of the section
            return DistanceResult(dx, ex, np.array([xc, X[1], X[2]]), False, 0.0)
        v = np.array([X[0] - xc, X[1] - c2[0], X[2] - c2[1]])
        d = float(np.linalg.norm(v))
        return DistanceResult(d, v / d, np.array([xc, *c2]), False, 0.0)

    def capsule_distance(self, a: ArrayLike, b: ArrayLike, radius: float) -> CapsuleDistanceResult:
        """Capsule–prism distance in 2-D where that is exact, else the 3-D path.

        Exact in 2-D when the segment's x-range lies within [x_min, x_max] and the segment is
        separated from the prism: then the nearest prism point of each segment point has the same
        x, so the problem is the 2-D segment–polygon one.
        """
        A0 = _vec3(a, "capsule a")
        A1 = _vec3(b, "capsule b")
        if min(A0[0], A1[0]) < self.x_min or max(A0[0], A1[0]) > self.x_max:
            return capsule_polytope_distance(A0, A1, radius, self.polytope)
        y0, y1 = A0[1:], A1[1:]
        u = y1 - y0
        # separating edge half-plane? (2-D segment–polygon intersection test)
        h0 = self._m @ y0 - self._c
        h1 = self._m @ y1 - self._c
        sep_edge = bool(np.any(np.minimum(h0, h1) > 0.0))
        if not sep_edge:
            # the segment direction's normal may separate too
            nu = np.array([-u[1], u[0]])
            if nu @ nu > 0:
                pr = self.section @ nu - y0 @ nu
                sep_edge = bool(pr.min() > 0.0 or pr.max() < 0.0)
        if not sep_edge:
            return capsule_polytope_distance(A0, A1, radius, self.polytope)
        best = (np.inf, 0.0, np.zeros(2), np.zeros(2))  # d, s, seg point, poly point
        for s_end, y in ((0.0, y0), (1.0, y1)):
            d, _, c2, _ = self._point2(y)
            if d < best[0]:
                best = (d, s_end, y, c2)
        uu = float(u @ u)
        if uu > 0:
            W = self.section - y0
            t = np.clip(W @ u / uu, 0.0, 1.0)
            R = W - t[:, None] * u
            d2 = np.einsum("ij,ij->i", R, R)
            k = int(np.argmin(d2))
            if np.sqrt(d2[k]) < best[0]:
                best = (float(np.sqrt(d2[k])), float(t[k]), y0 + t[k] * u, self.section[k])
        dist, s, yp, yq = best
        v = yp - yq
        n2 = v / dist if dist > 0 else np.array([1.0, 0.0])
        x = A0[0] + s * (A1[0] - A0[0])
        n = np.array([0.0, n2[0], n2[1]])
        seg = np.array([x, yp[0], yp[1]])
        return CapsuleDistanceResult(
            distance=dist - radius,
            normal=n,
            s=s,
            segment_point=seg,
            witness_point=seg - radius * n,
            polytope_point=np.array([x, yq[0], yq[1]]),
            inside=False,
            penetration_depth=0.0,
        )
