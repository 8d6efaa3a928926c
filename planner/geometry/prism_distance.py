"""Fast exact capsule/sphere distances to prisms extruded along world x (the bridge members).

Every parametric bridge member is a prism Q × [x0, x1]: a convex polygon Q in (y, z) extruded
along the bridge axis x (planner/world/bridge.py). This module measures all robot capsules against
all
such prisms in one vectorised call, in the WORLD frame where the prisms are fixed: the ≤ 4 robot
segments are moved into the world by the platform pose (cheap) instead of moving the obstacles into
the base frame, and normals and witness points go back to the base frame afterwards
(`PrismSet.capsules_distance_base`). Results are
`planner.geometry.polytope_distance.CapsuleDistances` with the same
conventions as the general path (`capsules_polytopes_distance`): signed distance with the radius
subtracted (−penetration depth of the axis segment when it meets the prism), unit normal from the
prism to the robot, segment parameter s ∈ [0, 1], witness points on both sides.

Why it is exact. dist²(p, Q × [x0, x1]) = dist²_yz(p_yz, Q) + dist²_x(p_x, [x0, x1]); along the
segment this is a convex C¹ piecewise quadratic in s, so its minimum is attained at a segment end
point or where one of its pieces is stationary. The pieces are the closest features of the prism:
side faces, side edges (the polygon's vertices extruded), cap faces, cap edges and the 2K vertices.
Each candidate below is the distance between a real segment point and a real prism point (so it is
never below the true minimum), and the minimising pair is always one of them:

* the segment end points and, when the segment crosses x0 or x1, its points on those planes, each
  against the whole prism (point–polygon in (y, z) plus the x gap);
* each side edge (vertex V_k extruded) against the segment, where the nearest segment point lies
  within [x0, x1] (a 2-D point–segment projection);
* each of the 2K prism vertices against the segment (3-D projection, clamped);
* each of the 2K cap edges against the segment, where both closest-point parameters are interior.

A side face or cap face paired with an interior segment point only wins when the segment is parallel
to it (then an end point or a crossing point ties) or meets it (then it penetrates).

Fast path. When every segment lies within every prism's x-range (always, on the built-in bridges:
30 m long members around a robot a few metres wide), the nearest prism point of each segment point
has the same x, so the problem is the 2-D segment–polygon one in the cross-section (the paper's
reduction): d = min(end points vs polygon edges, polygon vertices vs segment), i.e. 3K clamped
point–segment problems per pair, computed as two small matrix products in edge-local and
segment-local coordinates. Pairs that reach past a prism end take the 3-D-prism path above
(vectorised over those pairs only).

Penetration (the axis segment meets the prism's interior): the depth is the minimum translation
distance, min over the facet normals u of K = O ⊕ (−S) of the support h_K(u), exactly as the general
path defines it: the prism's K side normals and two caps, and the normalised cross products of its
edges with the segment, e_x × u (side edges) and (0, E_k) × u (cap edges), whose supports reduce to
closed forms in the edge offsets. It is computed for the pairs that the separating-axis test (2-D)
or Cyrus–Beck clipping (3-D) finds intersecting, only. Witness on the segment as in the general
path (the deepest end point for a facet normal, 0.5 on a tie; for an edge × segment normal the
closest point of the segment's line to the edge line), except that the edge line used is the one
that supports the prism in the winning direction (the general path takes the first edge of that
direction in its edge list, which for a prism can be a parallel edge that is not in contact).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.geometry.polytope_distance import CapsuleDistances, GeometryError, PrismPolytope
from planner.world.bridge import BridgeMember

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

__all__ = ["PrismSet"]

# A separation vector shorter than this (relative to the prism's size) gives no direction.
_NORMAL_TOL = 1e-12
# Edge × segment directions shorter than this (relative to |u|) are skipped (as the general path).
_CROSS_TOL = 1e-12


@dataclass
class _Pairs:
    """Per-pair results of the axis segment (no radius), flat over n pairs."""

    distance: FloatArray  # (n,)
    normal: FloatArray  # (n, 3)
    s: FloatArray  # (n,)
    seg: FloatArray  # (n, 3)
    poly: FloatArray  # (n, 3)
    maybe_inside: BoolArray  # (n,) segment meets the closed prism (candidates for penetration)


class PrismSet:
    """Convex prisms Q_j × [x0_j, x1_j] (Q_j in (y, z), counter-clockwise), padded to K vertices.

    A polygon with k < K vertices repeats its first vertex: the padding edges have zero length and
    edge 0's direction and normal, so they add only duplicates of existing candidates.
    """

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
        P = len(prisms)
        K = max(len(p.section) for p in prisms)
        V = np.zeros((P, K, 2))
        Eh = np.zeros((P, K, 2))
        L = np.zeros((P, K))
        for i, pr in enumerate(prisms):
            sec = pr.section  # counter-clockwise (validated by PrismPolytope)
            k = len(sec)
            d = np.roll(sec, -1, axis=0) - sec
            ln = np.linalg.norm(d, axis=1)
            V[i, :k] = sec
            V[i, k:] = sec[0]
            Eh[i, :k] = d / ln[:, None]
            Eh[i, k:] = Eh[i, 0]
            L[i, :k] = ln
        N = np.stack([Eh[..., 1], -Eh[..., 0]], axis=-1)  # outward for a ccw polygon
        c = np.einsum("pkj,pkj->pk", N, V)
        self.K = K
        self.V = V
        self.Eh = Eh
        self.L = L
        self.N = N
        self.c = c
        # min over the polygon of N_k · y (the support of −N_k), for the cap-edge cross directions
        self.cmin = np.einsum("pkj,pmj->pkm", N, V).min(axis=-1)
        self.x0 = np.array([p.x_min for p in prisms])
        self.x1 = np.array([p.x_max for p in prisms])
        # size, as the general path measures it (max vertex distance from the vertex mean)
        cen = V.mean(axis=1, keepdims=True)
        rr = np.einsum("pkj,pkj->pk", V - cen, V - cen).max(axis=1)
        self.scale = np.sqrt(rr + (0.5 * (self.x1 - self.x0)) ** 2)
        self._tiny = _NORMAL_TOL * self.scale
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
        self._tiny_max = float(self._tiny.max())
        self._x0_max = float(self.x0.max())
        self._x1_min = float(self.x1.min())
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
        r: _Pairs,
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
    ) -> _Pairs:
        """Signed distances of the axis segments X[:S] → X[S:] to all prisms, flat (S·P) pairs."""
        ii, jj = self._pair_index(S)
        xs = X[:, 0]
        if force_3d:
            r = self._pairs_3d(X[ii], X[S + ii], jj)
        else:
            r = self._fast_2d(X, S, ii, jj, edges_only)
            if xs.min() < self._x0_max or xs.max() > self._x1_min:  # some pair may be out
                lo = np.minimum(xs[:S], xs[S:])
                hi = np.maximum(xs[:S], xs[S:])
                out = (lo[ii] < self.x0[jj]) | (hi[ii] > self.x1[jj])
                if out.any():
                    k = np.flatnonzero(out)
                    r3 = self._pairs_3d(X[ii[k]], X[S + ii[k]], jj[k])
                    r.distance[k] = r3.distance
                    r.normal[k] = r3.normal
                    r.s[k] = r3.s
                    r.seg[k] = r3.seg
                    r.poly[k] = r3.poly
                    r.maybe_inside[k] = r3.maybe_inside
        if r.maybe_inside.any():
            k = np.flatnonzero(r.maybe_inside)
            a, b = X[ii[k]], X[S + ii[k]]
            depth, ustar, s_in = self._penetration(a, b, jj[k])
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
    ) -> _Pairs:
        """The cross-section problem for every pair (exact where the segment is within the
        prism's x-range): end points vs polygon edges, polygon vertices vs the segment.

        X (2S, 3) holds the segments' a then b points (world). Written for few numpy calls: on
        these tiny arrays the per-call overhead, not the arithmetic, is the cost."""
        P, K = self.c.shape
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
        cl = np.minimum(np.maximum(tau, 0.0), self.L, out=C[:2])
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
        SN = (self.V - A[:, None, None, 1:]) @ E12  # (S, P, K, 2)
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
            ok = dist > self._tiny[jj]
            normal[:, 1:] = np.where(
                ok[:, None], gap / np.where(ok, dist, 1.0)[:, None], self.N[jj, kk]
            )
        poly = seg.copy()
        poly[:, 1:] = q
        # separating axes: the polygon's edge normals, then (if needed) the segment's normal
        sep = (np.minimum(h[0], h[1]) > 0.0).any(axis=-1)
        if not sep.all():
            sep |= nu.min(axis=-1) * nu.max(axis=-1) > 0.0
        return _Pairs(dist, normal, s, seg, poly, ~sep.reshape(n))

    def _pairs_3d(self, a: FloatArray, b: FloatArray, j: IntArray) -> _Pairs:
        """The full prism problem for n pairs (segment a_i→b_i vs prism j_i), see the module
        docstring for the candidates."""
        n = a.shape[0]
        K = self.K
        V, Eh, Lk, N, c = self.V[j], self.Eh[j], self.L[j], self.N[j], self.c[j]
        x0, x1 = self.x0[j], self.x1[j]
        u = b - a
        ux = u[:, 0]
        uyz = u[:, 1:]
        Ls = np.hypot(uyz[:, 0], uyz[:, 1])
        uu3 = ux * ux + Ls * Ls
        has = Ls > 0.0
        Linv = np.divide(1.0, Ls, out=np.zeros_like(Ls), where=has)
        e1 = uyz * Linv[:, None]
        e1[:, 0] += ~has
        e2 = np.stack([-e1[:, 1], e1[:, 0]], axis=1)
        # (1) end points and the crossings of x0, x1, against the whole prism
        hasx = ux != 0.0
        uxi = np.divide(1.0, ux, out=np.zeros_like(ux), where=hasx)
        sx0 = np.where(hasx, np.clip((x0 - a[:, 0]) * uxi, 0.0, 1.0), 0.0)
        sx1 = np.where(hasx, np.clip((x1 - a[:, 0]) * uxi, 0.0, 1.0), 1.0)
        sp = np.stack([np.zeros(n), np.ones(n), sx0, sx1], axis=1)  # (n, 4)
        X4 = a[:, None, :] + sp[..., None] * u[:, None, :]
        X4[:, 1] = b  # exactly
        W = X4[:, :, None, 1:] - V[:, None]  # (n, 4, K, 2)
        tau = np.einsum("nmkj,nkj->nmk", W, Eh)
        h = np.einsum("nmkj,nkj->nmk", W, N)
        cl = np.minimum(np.maximum(tau, 0.0), Lk[:, None])
        r = tau - cl
        de2 = h * h + r * r
        ke = de2.argmin(axis=-1)  # (n, 4)
        ii = np.arange(n)[:, None]
        out_yz = h.max(axis=-1) > 0.0
        qyz = np.where(
            out_yz[..., None],
            V[ii, ke] + cl[ii, np.arange(4)[None, :], ke][..., None] * Eh[ii, ke],
            X4[..., 1:],
        )
        dyz2 = np.where(out_yz, de2[ii, np.arange(4)[None, :], ke], 0.0)
        xc = np.minimum(np.maximum(X4[..., 0], x0[:, None]), x1[:, None])
        dx = X4[..., 0] - xc
        d2_pts = dyz2 + dx * dx
        q_pts = np.concatenate([xc[..., None], qyz], axis=-1)  # (n, 4, 3)
        # (2) side edges (V_k extruded) vs the segment, nearest segment point within [x0, x1]
        Wv = V - a[:, None, 1:]
        sig = np.einsum("nkj,nj->nk", Wv, e1)
        nu = np.einsum("nkj,nj->nk", Wv, e2)
        clv = np.minimum(np.maximum(sig, 0.0), Ls[:, None])
        s_side = clv * Linv[:, None]
        x_side = a[:, 0, None] + s_side * ux[:, None]
        ok_side = (x_side >= x0[:, None]) & (x_side <= x1[:, None])
        rv = sig - clv
        d2_side = np.where(ok_side, nu * nu + rv * rv, np.inf)
        q_side = np.concatenate([x_side[..., None], V], axis=-1)
        # (3) the 2K prism vertices (x_c, V_k) vs the segment, 3-D projection
        xcap = np.stack([x0, x1], axis=1)  # (n, 2)
        dxc = xcap - a[:, 0, None]
        uu3i = np.divide(1.0, uu3, out=np.zeros_like(uu3), where=uu3 > 0.0)
        t = (dxc[:, :, None] * ux[:, None, None] + (sig * Ls[:, None])[:, None, :]) * uu3i[
            :, None, None
        ]
        t = np.minimum(np.maximum(t, 0.0), 1.0)  # (n, 2, K)
        rx = dxc[:, :, None] - t * ux[:, None, None]
        ra = sig[:, None, :] - t * Ls[:, None, None]
        d2_vert = rx * rx + (nu * nu)[:, None, :] + ra * ra
        q_vert = np.concatenate(
            [
                np.broadcast_to(xcap[:, :, None, None], (n, 2, K, 1)),
                np.broadcast_to(V[:, None], (n, 2, K, 2)),
            ],
            axis=-1,
        )
        # (4) the 2K cap edges vs the segment, both parameters interior
        ta, tb = tau[:, 0], tau[:, 1]  # along-edge coordinates of a and b
        ha, hb = h[:, 0], h[:, 1]
        ue = tb - ta  # u_yz · ê_k
        un = hb - ha  # u_yz · N_k
        dd = ux[:, None, None] * (-dxc)[:, :, None] - (sig * Ls[:, None])[:, None, :]  # U · w0
        den = uu3[:, None] - ue * ue  # (n, K)
        okd = den > 1e-14 * uu3[:, None]
        dens = np.where(okd, den, 1.0)
        se = (ue[:, None, :] * ta[:, None, :] - dd) / dens[:, None, :]
        te = (uu3[:, None, None] * ta[:, None, :] - ue[:, None, :] * dd) / dens[:, None, :]
        ok_e = okd[:, None, :] & (se > 0.0) & (se < 1.0) & (te > 0.0) & (te < Lk[:, None, :])
        ex = -dxc[:, :, None] + se * ux[:, None, None]
        ee = ta[:, None, :] + se * ue[:, None, :] - te
        en = ha[:, None, :] + se * un[:, None, :]
        d2_edge = np.where(ok_e, ex * ex + ee * ee + en * en, np.inf)
        q_edge = np.concatenate(
            [
                np.broadcast_to(xcap[:, :, None, None], (n, 2, K, 1)),
                (V[:, None] + te[..., None] * Eh[:, None]),
            ],
            axis=-1,
        )
        d2_all = np.concatenate(
            [d2_pts, d2_side, d2_vert.reshape(n, 2 * K), d2_edge.reshape(n, 2 * K)], axis=1
        )
        s_all = np.concatenate(
            [sp, s_side, t.reshape(n, 2 * K), np.clip(se, 0.0, 1.0).reshape(n, 2 * K)], axis=1
        )
        q_all = np.concatenate(
            [q_pts, q_side, q_vert.reshape(n, 2 * K, 3), q_edge.reshape(n, 2 * K, 3)], axis=1
        )
        kc = d2_all.argmin(axis=1)
        i1 = np.arange(n)
        s = s_all[i1, kc]
        q = q_all[i1, kc]
        seg = a + s[:, None] * u
        seg[kc == 1] = b[kc == 1]
        gap = seg - q
        dist = np.linalg.norm(gap, axis=1)
        ok = dist > self._tiny[j]
        # fallback direction at contact: the most violated facet at the segment point
        hs = np.einsum("nkj,nj->nk", N, seg[:, 1:]) - c
        kf = hs.argmax(axis=1)
        fb = np.zeros((n, 3))
        fb[:, 1:] = N[i1, kf]
        cap_lo, cap_hi = x0 - seg[:, 0], seg[:, 0] - x1
        hf = hs[i1, kf]
        use_lo = (cap_lo > hf) & (cap_lo >= cap_hi)
        use_hi = (cap_hi > hf) & ~use_lo
        fb[use_lo] = (-1.0, 0.0, 0.0)
        fb[use_hi] = (1.0, 0.0, 0.0)
        normal = np.where(ok[:, None], gap / np.where(ok, dist, 1.0)[:, None], fb)
        # Cyrus–Beck: does the segment meet the closed prism?  α s ≤ β for every facet
        alpha = np.concatenate([un, -ux[:, None], ux[:, None]], axis=1)
        beta = np.concatenate([-ha, (a[:, 0] - x0)[:, None], (x1 - a[:, 0])[:, None]], axis=1)
        pos, neg = alpha > 0.0, alpha < 0.0
        ratio = beta / np.where(pos | neg, alpha, 1.0)
        s_lo = np.maximum(np.where(neg, ratio, -np.inf).max(axis=1), 0.0)
        s_hi = np.minimum(np.where(pos, ratio, np.inf).min(axis=1), 1.0)
        meets = (s_lo <= s_hi) & np.all(pos | neg | (beta >= 0.0), axis=1)
        return _Pairs(dist, normal, s, seg, q, meets)

    def _penetration(
        self, a: FloatArray, b: FloatArray, j: IntArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Minimum translation distance of segments a→b out of prisms j (n pairs): depth (> 0 when
        the segment meets the interior), unit direction (prism → robot), segment parameter."""
        n = a.shape[0]
        V, Eh, N, c, cmin = self.V[j], self.Eh[j], self.N[j], self.c[j], self.cmin[j]
        x0, x1, scale = self.x0[j], self.x1[j], self.scale[j]
        u = b - a
        ux = u[:, 0]
        uyz = u[:, 1:]
        un_ = np.sqrt(ux * ux + np.einsum("nj,nj->n", uyz, uyz))
        ha = np.einsum("nkj,nj->nk", N, a[:, 1:]) - c
        hb = np.einsum("nkj,nj->nk", N, b[:, 1:]) - c
        un = hb - ha  # N_k · u_yz
        # facets: K sides, caps +x, −x
        d_side = -np.minimum(ha, hb)
        d_cap = np.stack([x1 - np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0]) - x0], 1)
        # e_x × u = (0, −u_z, u_y): the segment's normal in (y, z), ± ; support of V along it
        Ls = np.hypot(uyz[:, 0], uyz[:, 1])
        ok_w = Ls > _CROSS_TOL * un_
        m = np.stack([-uyz[:, 1], uyz[:, 0]], axis=1) / np.where(ok_w, Ls, 1.0)[:, None]
        pv = np.einsum("nkj,nj->nk", V, m) - np.einsum("nj,nj->n", a[:, 1:], m)[:, None]
        d_w = np.where(ok_w[:, None], np.stack([pv.max(axis=1), -pv.min(axis=1)], 1), np.inf)
        # (0, ê_k) × u = (−un_k, u_x N_k) (unnormalised), ±
        wn = np.sqrt(un * un + ux[:, None] ** 2)
        ok_k = wn > _CROSS_TOL * un_[:, None]
        wni = 1.0 / np.where(ok_k, wn, 1.0)
        uxc = ux[:, None]
        hO_p = np.maximum(-un * x0[:, None], -un * x1[:, None]) + np.where(
            uxc >= 0.0, uxc * c, uxc * cmin
        )
        hO_m = np.maximum(un * x0[:, None], un * x1[:, None]) - np.where(
            uxc >= 0.0, uxc * cmin, uxc * c
        )
        wa = -un * a[:, 0, None] + uxc * (ha + c)
        wb = -un * b[:, 0, None] + uxc * (hb + c)
        d_kp = np.where(ok_k, (hO_p - np.minimum(wa, wb)) * wni, np.inf)
        d_km = np.where(ok_k, (hO_m + np.maximum(wa, wb)) * wni, np.inf)
        K = self.K
        allv = np.concatenate([d_side, d_cap, d_w, d_kp, d_km], axis=1)  # (n, 3K + 4)
        jh = allv.argmin(axis=1)
        i1 = np.arange(n)
        depth = allv[i1, jh]
        # directions and contact parameters
        ustar = np.zeros((n, 3))
        s_in = np.zeros(n)
        tie_tol = 1e-12 * np.maximum(scale, un_)
        g = jh < K  # side facet k
        if g.any():
            k = jh[g]
            ustar[g, 1:] = N[i1[g], k]
            du = -un[i1[g], k]  # ustar·a − ustar·b
            s_in[g] = np.where(np.abs(du) <= tie_tol[g], 0.5, np.where(du < 0.0, 0.0, 1.0))
        for col, sgn in ((K, 1.0), (K + 1, -1.0)):  # caps
            g = jh == col
            if g.any():
                ustar[g, 0] = sgn
                du = -sgn * ux[g]
                s_in[g] = np.where(np.abs(du) <= tie_tol[g], 0.5, np.where(du < 0.0, 0.0, 1.0))
        for col, sgn in ((K + 2, 1.0), (K + 3, -1.0)):  # e_x × u: contact at the support vertex
            g = jh == col
            if g.any():
                kv = pv[g].argmax(axis=1) if sgn > 0 else pv[g].argmin(axis=1)
                ustar[g, 1:] = sgn * m[g]
                Wv = V[i1[g], kv] - a[g, 1:]
                s_in[g] = np.clip(np.einsum("nj,nj->n", Wv, uyz[g]) / (Ls[g] ** 2), 0.0, 1.0)
        g = jh >= K + 4  # cap edge k × u
        if g.any():
            gi = i1[g]
            col = jh[g] - (K + 4)
            sgns = np.where(col < K, 1.0, -1.0)
            k = col % K
            unk, uxg = un[gi, k], ux[gi]
            w = np.empty((len(gi), 3))
            w[:, 0] = -unk
            w[:, 1:] = uxg[:, None] * N[gi, k]
            w *= (sgns * wni[gi, k])[:, None]
            ustar[g] = w
            # the supporting cap edge line: cap x where sgn·(−un)·x is largest, and edge k itself
            # when sgn·u_x ≥ 0, else the parallel edge through the polygon's far vertex
            xs = np.where(sgns * -unk >= 0.0, x1[gi], x0[gi])
            own = sgns * uxg >= 0.0
            far = np.einsum("nj,nmj->nm", N[gi, k], V[gi]).argmin(axis=1)
            vk = np.where(own[:, None], V[gi, k], V[gi, far])
            ek = Eh[gi, k]
            w0 = a[g] - np.concatenate([xs[:, None], vk], axis=1)
            U = u[g]
            Dv = np.concatenate([np.zeros((len(gi), 1)), ek], axis=1)
            A_ = np.einsum("nj,nj->n", U, U)
            B_ = np.einsum("nj,nj->n", U, Dv)
            d_ = np.einsum("nj,nj->n", U, w0)
            e_ = np.einsum("nj,nj->n", Dv, w0)
            den = A_ - B_ * B_
            s_in[g] = np.clip((B_ * e_ - d_) / np.where(den > 0.0, den, 1.0), 0.0, 1.0)
        s_in = np.where(un_ > 0.0, s_in, 0.0)
        return depth, ustar, s_in
