"""Fast exact capsule/sphere distances to prisms extruded along world x (the bridge members).

`PrismSet` measures all robot capsules (axis segments a → b with radii) against all prisms
Q × [x0, x1] (convex polygon Q in (y, z), planner/geometry/prism.py) in one vectorised call, in
the WORLD frame where the prisms are fixed; `capsules_distance_base` moves the segments in by the
platform pose and the normals and witnesses back to the base frame. Results are
`CapsuleDistances` with the conventions of the general path (`capsules_polytopes_distance`):
signed distance with the radius subtracted (−penetration depth of the axis segment when it
meets the prism), unit normal from the prism to the robot, segment parameter s ∈ [0, 1].

Pairs within a prism's x-range take the exact 2-D reduction in the cross-section (the paper's);
the others, and those that may penetrate, take prism_distance_3d. Why each is exact:
docs/geometry.md. The compiled per-cycle copy of the 2-D path is planner/safety/collision_kernel.py
(same candidates in the same order); this module is its reference.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from planner.geometry.polytope import GeometryError
from planner.geometry.polytope_distance import CapsuleDistances
from planner.geometry.prism import PrismPolytope, prism_tables
from planner.geometry.prism_distance_3d import PrismPairs, pairs_3d, penetration
from planner.world.bridge import BridgeMember

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

__all__ = ["PrismSet"]


class PrismSet:
    """Convex prisms Q_j × [x0_j, x1_j] (Q_j in (y, z), counter-clockwise), packed as
    `PrismTables` (padded to K vertices), measured against many capsules at once."""

    def __init__(
        self,
        names: Sequence[str],
        sections: Sequence[FloatArray],
        x_min: Sequence[float],
        x_max: Sequence[float],
    ) -> None:
        if not len(sections):
            raise GeometryError("PrismSet", "needs at least one prism")
        if not (len(names) == len(sections) == len(x_min) == len(x_max)):
            raise GeometryError("PrismSet", "names, sections, x_min, x_max differ in length")
        prisms = [
            PrismPolytope(str(n), np.asarray(s, dtype=float), float(a), float(b))
            for n, s, a, b in zip(names, sections, x_min, x_max, strict=True)
        ]
        self.prisms: tuple[PrismPolytope, ...] = tuple(prisms)
        self.names: tuple[str, ...] = tuple(p.name for p in prisms)
        t = prism_tables(prisms)
        self.tables = t
        """The packed prisms (the 3-D path's and the compiled kernel's input)."""
        P, K = t.V.shape[:2]
        V, Eh, N, c = t.V, t.Eh, t.N, t.c
        self.K = K
        # world point (x, y, z) → edge-local coordinates of every (prism, edge): along-edge offset
        # τ = (y − V_k)·ê_k (length units) and normal offset h = N_k·y − c_k, as X @ Mp + Mp0
        Mp = np.zeros((3, 2, P, K))
        Mp[1, 0] = Eh[..., 0]
        Mp[2, 0] = Eh[..., 1]
        Mp[1, 1] = N[..., 0]
        Mp[2, 1] = N[..., 1]
        self._Mp = Mp.reshape(3, 2 * P * K)
        self._Mp0 = np.stack([-np.einsum("pkj,pkj->pk", V, Eh), -c])  # (2, P, K)
        self._VE = np.concatenate([V, Eh], axis=-1)  # (P, K, 4)
        self._cls = np.repeat(np.arange(3), K)  # candidate group of a flat index in [0, 3K)
        self._kk = np.tile(np.arange(K), 3)  # its vertex/edge
        self._ex2 = np.array([1.0, 0.0])
        self._rot = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, -1.0, 1.0, 0.0]])
        self._tiny_max = float(t.tiny.max())
        self._x0_max = float(t.x0.max())
        self._x1_min = float(t.x1.min())
        self._idx: dict[int, tuple[IntArray, IntArray]] = {}

    @classmethod
    def from_members(cls, members: Sequence[BridgeMember | PrismPolytope]) -> PrismSet:
        """From bridge members that are prisms (`section` set) or `PrismPolytope`s."""
        names, secs, lo, hi = [], [], [], []
        for m in members:
            if isinstance(m, BridgeMember) and m.section is None:
                raise GeometryError(m.name, "not a prism along x (no cross-section)")
            sec = m.section
            assert sec is not None
            names.append(m.name)
            secs.append(np.asarray(sec, dtype=float))
            lo.append(float(m.x_min))
            hi.append(float(m.x_max))
        return cls(names, secs, lo, hi)

    def __len__(self) -> int:
        return len(self.prisms)

    def _pair_index(self, S: int) -> tuple[IntArray, IntArray]:
        idx = self._idx.get(S)
        if idx is None:
            P = len(self.prisms)
            idx = (np.repeat(np.arange(S), P), np.tile(np.arange(P), S))
            self._idx[S] = idx
        return idx

    # ------------------------------------------------------------------ public entry points
    def capsules_distance(
        self,
        a: FloatArray,
        b: FloatArray,
        radius: FloatArray | float,
        *,
        force_3d: bool = False,
    ) -> CapsuleDistances:
        """All pairs (S capsules × P prisms), world frame → arrays (S, P) (vectors (S, P, 3)).

        `a`, `b` (S, 3) are the capsule axis end points (a sphere has a == b), `radius` (S,) or a
        scalar. `force_3d` takes the 3-D-prism path for every pair (for tests; same results).
        """
        A = np.asarray(a, dtype=float)
        B = np.asarray(b, dtype=float)
        if A.ndim != 2 or A.shape[1] != 3 or B.shape != A.shape:
            raise GeometryError("capsules", f"a, b must be (S, 3), got {A.shape}, {B.shape}")
        S, P = A.shape[0], len(self.prisms)
        r = self._axis(np.concatenate([A, B]), S, force_3d)
        rad = np.broadcast_to(np.asarray(radius, dtype=float), (S,))
        return self._result(r, S, P, rad, r.normal, r.seg, r.poly)

    def capsules_distance_base(
        self,
        a_base: FloatArray,
        b_base: FloatArray,
        radius: FloatArray | float,
        R: FloatArray,
        p: FloatArray,
        edges_only: NDArray[np.bool_] | None = None,
    ) -> CapsuleDistances:
        """As `capsules_distance`, for segments given in the robot-base frame with the platform
        pose (R, p): base vector v ↦ world R v + p. The segments are moved into the world, measured
        there, and normals and points are returned in the base frame.

        `edges_only` (S,) marks segments measured against the prisms' edges along x only (the
        cross-section's vertices): the nearest bridge edge to the segment, whichever end is
        nearer the faces. Where the 2-D reduction does not apply (a segment past a prism's
        x-range, or meeting it) such a segment gets the full distance."""
        S = a_base.shape[0]
        X = np.concatenate([a_base, b_base]) @ R.T + p
        r = self._axis(X, S, False, edges_only)
        P = len(self.prisms)
        out = np.stack([r.normal, r.seg - p, r.poly - p]) @ R
        rad = np.broadcast_to(np.asarray(radius, dtype=float), (S,))
        return self._result(r, S, P, rad, out[0], out[1], out[2])

    def _result(
        self,
        r: PrismPairs,
        S: int,
        P: int,
        rad: FloatArray,
        normal: FloatArray,
        seg: FloatArray,
        poly: FloatArray,
    ) -> CapsuleDistances:
        d = r.distance.reshape(S, P)
        nrm = normal.reshape(S, P, 3)
        sp = seg.reshape(S, P, 3)
        return CapsuleDistances(
            distance=d - rad[:, None],
            normal=nrm,
            s=r.s.reshape(S, P),
            segment_point=sp,
            witness_point=sp - rad[:, None, None] * nrm,
            polytope_point=poly.reshape(S, P, 3),
            inside=d < 0.0,
            penetration_depth=np.maximum(-d, 0.0),
            names=self.names,
        )

    # ------------------------------------------------------------------ axis segments
    def _axis(
        self,
        X: FloatArray,
        S: int,
        force_3d: bool,
        edges_only: NDArray[np.bool_] | None = None,
    ) -> PrismPairs:
        """Signed distances of the axis segments X[:S] → X[S:] to all prisms, flat (S·P) pairs."""
        ii, jj = self._pair_index(S)
        xs = X[:, 0]
        if force_3d:
            r = pairs_3d(self.tables, X[ii], X[S + ii], jj)
        else:
            r = self._fast_2d(X, S, ii, jj, edges_only)
            if xs.min() < self._x0_max or xs.max() > self._x1_min:  # some pair may be out
                lo = np.minimum(xs[:S], xs[S:])
                hi = np.maximum(xs[:S], xs[S:])
                out = (lo[ii] < self.tables.x0[jj]) | (hi[ii] > self.tables.x1[jj])
                if out.any():
                    k = np.flatnonzero(out)
                    r3 = pairs_3d(self.tables, X[ii[k]], X[S + ii[k]], jj[k])
                    r.distance[k] = r3.distance
                    r.normal[k] = r3.normal
                    r.s[k] = r3.s
                    r.seg[k] = r3.seg
                    r.poly[k] = r3.poly
                    r.maybe_inside[k] = r3.maybe_inside
        if r.maybe_inside.any():
            k = np.flatnonzero(r.maybe_inside)
            a, b = X[ii[k]], X[S + ii[k]]
            depth, ustar, s_in = penetration(self.tables, a, b, jj[k])
            pen = depth > 0.0
            if pen.any():
                k = k[pen]
                depth, ustar, s_in = depth[pen], ustar[pen], s_in[pen]
                seg = a[pen] + s_in[:, None] * (b[pen] - a[pen])
                r.distance[k] = -depth
                r.normal[k] = ustar
                r.s[k] = s_in
                r.seg[k] = seg
                r.poly[k] = seg + depth[:, None] * ustar
        return r

    def _fast_2d(
        self,
        X: FloatArray,
        S: int,
        ii: IntArray,
        jj: IntArray,
        edges_only: NDArray[np.bool_] | None = None,
    ) -> PrismPairs:
        """The cross-section problem for every pair (exact where the segment is within the
        prism's x-range): end points vs polygon edges, polygon vertices vs the segment.

        X (2S, 3) holds the segments' a then b points (world). Written for few numpy calls: on
        these tiny arrays the per-call overhead, not the arithmetic, is the cost."""
        P, K = self.tables.c.shape
        n = S * P
        A = X[:S]
        dab = X[S:] - A  # (S, 3) segment vectors
        # end points in edge-local coordinates: τ (along, from V_k) and h (normal), (2, S, P, K)
        G = (X @ self._Mp).reshape(2, S, 2, P, K)
        G += self._Mp0
        tau = G[:, :, 0]
        h = G[:, :, 1]
        D = np.empty((3, S, P, K))  # squared distances: a vs edges, b vs edges, vertices vs seg
        C = np.empty((3, S, P, K))  # clamped along-coordinates of the candidates
        cl = np.minimum(np.maximum(tau, 0.0), self.tables.L, out=C[:2])
        r = tau - cl
        np.multiply(h, h, out=D[:2])
        D[:2] += r * r
        # polygon vertices in segment-local coordinates σ (along, from a) and ν (normal)
        u = dab[:, 1:]
        Ls = np.hypot(u[:, 0], u[:, 1])
        z = Ls == 0.0  # a point in (y, z): any unit frame, (1, 0)
        Lsafe = Ls + z
        e1 = (u + z[:, None] * self._ex2) / Lsafe[:, None]
        E12 = (e1 @ self._rot).reshape(S, 1, 2, 2)  # columns e1, e2 = e1 turned +90°
        SN = (self.tables.V - A[:, None, None, 1:]) @ E12  # (S, P, K, 2)
        sig = SN[..., 0]
        nu = SN[..., 1]
        clv = np.minimum(np.maximum(sig, 0.0), Ls[:, None, None], out=C[2])
        rv = sig - clv
        np.multiply(nu, nu, out=D[2])
        D[2] += rv * rv
        if edges_only is not None and edges_only.any():
            D[:2, edges_only] = np.inf
        kc = D.transpose(1, 2, 0, 3).reshape(n, 3 * K).argmin(axis=1)
        cls = self._cls[kc]
        kk = self._kk[kc]
        clk = C[cls, ii, jj, kk]
        is_pt = cls < 2
        ve = self._VE[jj, kk]  # vertex and unit edge direction
        q = ve[:, :2] + (clk * is_pt)[:, None] * ve[:, 2:]
        s = np.where(is_pt, cls, clk / Lsafe[ii])
        seg = X[ii] + s[:, None] * dab[ii]
        gap = seg[:, 1:] - q
        dist = np.hypot(gap[:, 0], gap[:, 1])
        normal = np.zeros((n, 3))
        if dist.min() > self._tiny_max:
            np.divide(gap, dist[:, None], out=normal[:, 1:])
        else:  # touching: the nearest edge's normal where the gap gives no direction
            ok = dist > self.tables.tiny[jj]
            normal[:, 1:] = np.where(
                ok[:, None], gap / np.where(ok, dist, 1.0)[:, None], self.tables.N[jj, kk]
            )
        poly = seg.copy()
        poly[:, 1:] = q
        # separating axes: the polygon's edge normals, then (if needed) the segment's normal
        sep = (np.minimum(h[0], h[1]) > 0.0).any(axis=-1)
        if not sep.all():
            sep |= nu.min(axis=-1) * nu.max(axis=-1) > 0.0
        return PrismPairs(dist, normal, s, seg, poly, ~sep.reshape(n))
