"""Distances from robot geometry (points, spheres, capsules) to convex polytopes.

Paper section III.C: an obstacle is O = conv{V_1..V_m} (eq. 13); the distance from a robot point P
to O and the collision vector n come from the small QP (16)

    min_e  eᵀe   s.t.  (V_i − P)ᵀ e ≥ 1  for all i,      d = 1/‖e‖,  n_paper = e/‖e‖²,

whose solution is the supporting hyperplane {x : eᵀ(x − P) = 1} that separates P from O.
`eq16_distance` solves exactly that problem (the method of record). The production path
(`point_polytope_distance`, `capsule_polytope_distance` and their batched forms) is an exact,
closed-form feature enumeration on a precomputed H-representation plus edge list, vectorised with
numpy; it agrees with (16) and with coal's GJK/EPA to 1e-9 (tests/distance).

Conventions (all results):
- `distance` is signed: > 0 separated, < 0 penetrating (= −penetration depth), for capsules and
  spheres the radius is already subtracted.
- `normal` is a unit vector pointing FROM the polytope TO the robot geometry (coal's `normal`
  with the polytope as object 1). The paper's collision vector n (robot point → obstacle) points
  the other way: n_paper = −d·normal, and nᵀṖ in eq. (17) is the approach speed, so the damper
  row of eq. (19) with this convention is  −normalᵀ J_p(q) q̇ ≤ δ (d − d_s).
- Penetration depth is the minimum translation distance (what EPA reports); for a point it is the
  distance to the nearest facet plane.

Algorithm (outside): the closest point of a convex polytope to an outside point lies on a facet
interior (the projection onto the facet plane falls inside the facet polygon), on an edge, or at a
vertex; all candidates are real point-to-polytope distances, so their minimum is exact. For a
segment, the candidates are: both endpoints against the polytope, every vertex against the segment,
and every edge against the segment where both closest-point parameters are interior. Penetration:
the origin is inside K = O ⊕ (−S); the depth is min over facet normals u of K of its support
h_K(u), and the facet normals of K are the facet normals of O and the normalised edge × segment
cross products, so the minimum over that (super)set is exact.

The 2-D reduction of the paper's conclusion is `PrismPolytope`: a convex polygon cross-section in
the (y, z) plane extruded along x (the bridge axis), with point and capsule queries done in 2-D.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from planner.errors import PlannerError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

__all__ = [
    "CapsuleDistanceResult",
    "CapsuleDistances",
    "ConvexPolytope",
    "DistanceResult",
    "GeometryError",
    "PointDistances",
    "PolytopeSet",
    "PrismPolytope",
    "capsule_polytope_distance",
    "capsules_polytopes_distance",
    "eq16_distance",
    "point_polytope_distance",
    "points_polytopes_distance",
    "sphere_polytope_distance",
]

# Relative tolerance for the affine dimension of a vertex set and for merging coplanar facets.
_DIM_TOL = 1e-10
_MERGE_TOL = 1e-10
# Below this (relative to the polytope scale) a separation vector is too short to give a normal.
_NORMAL_TOL = 1e-12


class GeometryError(PlannerError):
    """A polytope or a query is unusable: `name` is the polytope or argument, `problem` says why."""

    def __init__(self, name: str, problem: str) -> None:
        super().__init__(f"geometry '{name}': {problem}")
        self.name = name
        self.problem = problem


# --------------------------------------------------------------------------------------------
# Feature arrays. A polytope is stored padded to fixed counts so that many polytopes stack into
# one array per feature kind (a PolytopeSet); padding duplicates an existing feature, which never
# changes a minimum or a maximum, so no masks are needed.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Features:
    """Feature arrays with a leading polytope axis P.

    normals (P,F,3), offsets (P,F): facet planes nᵀx ≤ b (outward unit n).
    hp_normals (P,F,K,3), hp_offsets (P,F,K): in-plane edge half-planes of each facet polygon
        (mᵀx ≤ c for every point whose projection lies in the facet).
    edge_a (P,E,3), edge_d (P,E,3), edge_inv (P,E): edge start, direction, 1/‖d‖² (0 if ‖d‖ = 0).
    verts (P,M,3): extreme points.
    solid (P,): affine dimension 3. flat (P,): affine dimension 2 (facets are ±n).
    scale (P,): size of the polytope, for relative tolerances.
    """

    normals: FloatArray
    offsets: FloatArray
    hp_normals: FloatArray
    hp_offsets: FloatArray
    edge_a: FloatArray
    edge_d: FloatArray
    edge_inv: FloatArray
    verts: FloatArray
    solid: BoolArray
    flat: BoolArray
    scale: FloatArray

    def transformed(self, R: FloatArray, p: FloatArray) -> _Features:
        Rt = R.T
        normals = self.normals @ Rt
        hp_normals = self.hp_normals @ Rt
        return _Features(
            normals=normals,
            offsets=self.offsets + normals @ p,
            hp_normals=hp_normals,
            hp_offsets=self.hp_offsets + hp_normals @ p,
            edge_a=self.edge_a @ Rt + p,
            edge_d=self.edge_d @ Rt,
            edge_inv=self.edge_inv,
            verts=self.verts @ Rt + p,
            solid=self.solid,
            flat=self.flat,
            scale=self.scale,
        )


def _pad(a: FloatArray, n: int, axis: int) -> FloatArray:
    """Pad `a` along `axis` to length n by repeating its first entry."""
    k = a.shape[axis]
    if k == n:
        return a
    idx = np.concatenate([np.arange(k), np.zeros(n - k, dtype=np.intp)])
    return np.take(a, idx, axis=axis)


def _stack(feats: list[_Features]) -> _Features:
    F = max(f.normals.shape[1] for f in feats)
    K = max(f.hp_normals.shape[2] for f in feats)
    E = max(f.edge_a.shape[1] for f in feats)
    M = max(f.verts.shape[1] for f in feats)

    def cat(get: Any, n: int, axis: int, k_pad: int | None = None) -> FloatArray:
        out = []
        for f in feats:
            a = get(f)
            if k_pad is not None:
                a = _pad(a, k_pad, 2)
            out.append(_pad(a, n, axis))
        return np.concatenate(out, axis=0)

    return _Features(
        normals=cat(lambda f: f.normals, F, 1),
        offsets=cat(lambda f: f.offsets, F, 1),
        hp_normals=cat(lambda f: f.hp_normals, F, 1, K),
        hp_offsets=cat(lambda f: f.hp_offsets, F, 1, K),
        edge_a=cat(lambda f: f.edge_a, E, 1),
        edge_d=cat(lambda f: f.edge_d, E, 1),
        edge_inv=cat(lambda f: f.edge_inv, E, 1),
        verts=cat(lambda f: f.verts, M, 1),
        solid=np.concatenate([f.solid for f in feats]),
        flat=np.concatenate([f.flat for f in feats]),
        scale=np.concatenate([f.scale for f in feats]),
    )


def _plane_basis(n: FloatArray) -> tuple[FloatArray, FloatArray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _polygon_halfplanes(poly: FloatArray, n: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Half-planes (m, c) of a convex polygon given counter-clockwise about its normal n."""
    d = np.roll(poly, -1, axis=0) - poly
    m = np.cross(d, n)
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    return m, np.einsum("ij,ij->i", m, poly)


def _order_ccw(points: FloatArray, n: FloatArray) -> FloatArray:
    u, w = _plane_basis(n)
    c = points.mean(axis=0)
    ang = np.arctan2((points - c) @ w, (points - c) @ u)
    return points[np.argsort(ang)]


def _edges_arrays(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    inv = np.divide(1.0, dd, out=np.zeros_like(dd), where=dd > 0.0)
    return a, d, inv


def _build_features(name: str, V: FloatArray) -> tuple[int, FloatArray, _Features]:
    """Affine dimension, extreme points and feature arrays of conv(V)."""
    centroid = V.mean(axis=0)
    centred = V - centroid
    scale = float(max(np.max(np.linalg.norm(centred, axis=1)), 1e-300))
    _, sv, vt = np.linalg.svd(centred, full_matrices=True)
    sv = np.concatenate([sv, np.zeros(3 - sv.size)])
    tol = _DIM_TOL * scale + 1e-14 * (1.0 + float(np.max(np.abs(centroid))))
    dim = int(np.sum(sv > tol))

    facets_n: list[FloatArray] = []
    facets_b: list[float] = []
    facets_hp: list[tuple[FloatArray, FloatArray]] = []
    segs: list[tuple[FloatArray, FloatArray]] = []
    edge_arrays: tuple[FloatArray, FloatArray] | None = None

    if dim == 3:
        try:
            hull = ConvexHull(V)
        except QhullError as exc:  # pragma: no cover - qhull rejects what SVD accepted
            raise GeometryError(name, f"convex hull failed: {exc}") from exc
        ext = V[hull.vertices]
        eqs = hull.equations
        nF = eqs.shape[0]
        close = (np.abs(eqs[:, None, :3] - eqs[None, :, :3]).max(axis=-1) < _MERGE_TOL) & (
            np.abs(eqs[:, None, 3] - eqs[None, :, 3]) < _MERGE_TOL * scale
        )
        label = np.full(nF, -1)
        ng = 0
        for i in range(nF):
            if label[i] < 0:
                label[close[i] & (label < 0)] = ng
                ng += 1
        simp = hull.simplices
        if ng == nF:  # no coplanar triangles: each triangle is a facet, oriented about its normal
            P0, P1, P2 = V[simp[:, 0]], V[simp[:, 1]], V[simp[:, 2]]
            flip = np.einsum("ij,ij->i", np.cross(P1 - P0, P2 - P0), eqs[:, :3]) < 0
            simp = np.where(flip[:, None], simp[:, [0, 2, 1]], simp)
            polys: list[IntArray] = list(simp)
            g_eq = eqs
        else:
            polys = []
            first = [int(np.flatnonzero(label == k)[0]) for k in range(ng)]
            g_eq = eqs[first]
            for k in range(ng):
                idx = np.unique(simp[label == k])
                nrm = g_eq[k, :3]
                u, w = _plane_basis(nrm)
                q = V[idx] - V[idx].mean(axis=0)
                polys.append(idx[np.argsort(np.arctan2(q @ w, q @ u))])
        if ng == nF:
            T = V[simp]  # (F, 3, 3), counter-clockwise about the normal
            d = np.roll(T, -1, axis=1) - T
            m3 = np.cross(d, eqs[:, None, :3])
            m3 /= np.linalg.norm(m3, axis=-1, keepdims=True)
            facets_n = list(eqs[:, :3])
            facets_b = list(-eqs[:, 3])
            facets_hp = list(zip(m3, np.einsum("fkj,fkj->fk", m3, T), strict=True))
            pairs = np.concatenate([simp[:, [0, 1]], simp[:, [1, 2]], simp[:, [2, 0]]])
        else:
            for k, idx in enumerate(polys):
                nrm = g_eq[k, :3]
                m, c = _polygon_halfplanes(V[idx], nrm)
                facets_n.append(nrm)
                facets_b.append(-float(g_eq[k, 3]))
                facets_hp.append((m, c))
            pairs = np.concatenate([np.column_stack([p, np.roll(p, -1)]) for p in polys])
        pairs = np.unique(np.sort(pairs, axis=1), axis=0)
        edge_arrays = (V[pairs[:, 0]], V[pairs[:, 1]])
        verts = ext
    elif dim == 2:
        nrm = vt[2]
        off = float(centroid @ nrm)
        u, w = vt[0], vt[1]
        flat2 = np.column_stack([centred @ u, centred @ w])
        try:
            hull2 = ConvexHull(flat2)
        except QhullError as exc:  # pragma: no cover
            raise GeometryError(name, f"polygon hull failed: {exc}") from exc
        # Points of the polygon, exactly in the plane nᵀx = off. qhull's 2-D order is
        # counter-clockwise in (u, w), i.e. about u × w = ±n: fix the orientation explicitly.
        poly = (
            centroid + np.outer(flat2[hull2.vertices, 0], u) + np.outer(flat2[hull2.vertices, 1], w)
        )
        if np.dot(np.cross(u, w), nrm) < 0:
            poly = poly[::-1]
        for sgn in (1.0, -1.0):
            pp = poly if sgn > 0 else poly[::-1]
            m, c = _polygon_halfplanes(pp, sgn * nrm)
            facets_n.append(sgn * nrm)
            facets_b.append(sgn * off)
            facets_hp.append((m, c))
        segs = [(poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly))]
        verts = poly
    elif dim == 1:
        t = centred @ vt[0]
        v0, v1 = V[int(np.argmin(t))], V[int(np.argmax(t))]
        segs = [(v0, v1)]
        verts = np.array([v0, v1])
    else:
        segs = [(centroid, centroid)]
        verts = centroid[None, :].copy()

    if not facets_n:  # dummy facet that is never the winner: in-facet test always fails
        facets_n = [np.zeros(3)]
        facets_b = [0.0]
        facets_hp = [(np.zeros((1, 3)), np.array([-1.0]))]
    if edge_arrays is None:
        edge_arrays = (
            np.array([s[0] for s in segs], dtype=float),
            np.array([s[1] for s in segs], dtype=float),
        )
    K = max(len(h[1]) for h in facets_hp)
    hp_n = np.array([_pad(h[0], K, 0) for h in facets_hp])
    hp_c = np.array([_pad(h[1], K, 0) for h in facets_hp])
    ea, ed, einv = _edges_arrays(*edge_arrays)
    feats = _Features(
        normals=np.array(facets_n)[None],
        offsets=np.array(facets_b, dtype=float)[None],
        hp_normals=hp_n[None],
        hp_offsets=hp_c[None],
        edge_a=ea[None],
        edge_d=ed[None],
        edge_inv=einv[None],
        verts=np.asarray(verts, dtype=float)[None],
        solid=np.array([dim == 3]),
        flat=np.array([dim == 2]),
        scale=np.array([scale]),
    )
    return dim, np.asarray(verts, dtype=float), feats


def _as_rotation(R: ArrayLike, p: ArrayLike, what: str) -> tuple[FloatArray, FloatArray]:
    Rm = np.asarray(R, dtype=float)
    pv = np.asarray(p, dtype=float)
    if Rm.shape != (3, 3) or pv.shape != (3,):
        raise GeometryError(
            what, f"rigid transform needs R (3,3) and p (3,), got {Rm.shape}, {pv.shape}"
        )
    if not (np.all(np.isfinite(Rm)) and np.all(np.isfinite(pv))):
        raise GeometryError(what, "rigid transform is not finite")
    if np.max(np.abs(Rm.T @ Rm - np.eye(3))) > 1e-9 or np.linalg.det(Rm) < 0:
        raise GeometryError(what, "R is not a rotation matrix (RᵀR ≠ I or det < 0)")
    return Rm, pv


@dataclass(frozen=True, eq=False)
class ConvexPolytope:
    """A convex polytope conv{vertices} (eq. 13), with its H-representation cached.

    `vertices` is the V-representation as given (m, 3). Derived on construction: `affine_dim`
    (0..3), `extreme_vertices`, facet planes (`facet_normals`, `facet_offsets`: nᵀx ≤ b, merged
    coplanar triangles) and edges. Degenerate (flat, line, point) sets are accepted and handled by
    the distance functions; `validate_solid()` rejects them for scenarios.
    """

    name: str
    vertices: FloatArray
    affine_dim: int = field(init=False)
    extreme_vertices: FloatArray = field(init=False, repr=False)
    _feat: _Features = field(init=False, repr=False)

    def __post_init__(self) -> None:
        V = np.array(self.vertices, dtype=float)
        if V.ndim != 2 or V.shape[1] != 3 or V.shape[0] < 1:
            raise GeometryError(self.name, f"vertices must be an (m, 3) array, got shape {V.shape}")
        if not np.all(np.isfinite(V)):
            raise GeometryError(self.name, "vertices contain NaN or inf")
        V.setflags(write=False)
        dim, ext, feats = _build_features(self.name, V)
        ext.setflags(write=False)
        object.__setattr__(self, "vertices", V)
        object.__setattr__(self, "affine_dim", dim)
        object.__setattr__(self, "extreme_vertices", ext)
        object.__setattr__(self, "_feat", feats)

    @classmethod
    def _from_parts(
        cls, name: str, vertices: FloatArray, dim: int, ext: FloatArray, feat: _Features
    ) -> ConvexPolytope:
        obj = object.__new__(cls)
        object.__setattr__(obj, "name", name)
        object.__setattr__(obj, "vertices", vertices)
        object.__setattr__(obj, "affine_dim", dim)
        object.__setattr__(obj, "extreme_vertices", ext)
        object.__setattr__(obj, "_feat", feat)
        return obj

    @property
    def is_solid(self) -> bool:
        return self.affine_dim == 3

    @property
    def facet_normals(self) -> FloatArray:
        """Outward unit facet normals (F, 3); empty for a polytope of dimension < 2."""
        return self._feat.normals[0] if self.affine_dim >= 2 else np.zeros((0, 3))

    @property
    def facet_offsets(self) -> FloatArray:
        """Offsets b of the facet planes nᵀx ≤ b (F,)."""
        return self._feat.offsets[0] if self.affine_dim >= 2 else np.zeros(0)

    @property
    def edges(self) -> FloatArray:
        """Edges as (E, 2, 3) endpoint pairs."""
        a, d = self._feat.edge_a[0], self._feat.edge_d[0]
        return np.stack([a, a + d], axis=1)

    def validate_solid(self) -> None:
        """Raise GeometryError unless this is a solid (≥ 4 affinely independent vertices)."""
        m = self.vertices.shape[0]
        if m < 4:
            raise GeometryError(self.name, f"a solid needs at least 4 vertices, got {m}")
        if self.affine_dim < 3:
            kind = {
                0: "all vertices coincide",
                1: "the vertices are collinear",
                2: "the vertices are coplanar",
            }
            raise GeometryError(
                self.name, f"degenerate polytope: {kind[self.affine_dim]} (no volume)"
            )

    def contains(self, point: ArrayLike, tol: float = 0.0) -> bool:
        """True if `point` is inside or within `tol` of the polytope."""
        return point_polytope_distance(point, self).distance <= tol

    def transformed(self, R: ArrayLike, p: ArrayLike, name: str | None = None) -> ConvexPolytope:
        """This polytope moved by x ↦ R x + p (vertices and facet planes, no new hull)."""
        Rm, pv = _as_rotation(R, p, self.name)
        V = self.vertices @ Rm.T + pv
        ext = self.extreme_vertices @ Rm.T + pv
        V.setflags(write=False)
        ext.setflags(write=False)
        return ConvexPolytope._from_parts(
            name or self.name, V, self.affine_dim, ext, self._feat.transformed(Rm, pv)
        )


class PolytopeSet:
    """Many polytopes stacked into padded feature arrays for batched queries.

    Build it once per scenario; `transformed(R, p)` moves all of them into another frame (the robot
    base under platform drift) with a handful of array products.
    """

    def __init__(self, polytopes: list[ConvexPolytope] | tuple[ConvexPolytope, ...]) -> None:
        if len(polytopes) == 0:
            raise GeometryError("PolytopeSet", "needs at least one polytope")
        self.polytopes: tuple[ConvexPolytope, ...] = tuple(polytopes)
        self.names: tuple[str, ...] = tuple(p.name for p in self.polytopes)
        self._feat = _stack([p._feat for p in self.polytopes])

    def __len__(self) -> int:
        return len(self.polytopes)

    def transformed(self, R: ArrayLike, p: ArrayLike) -> PolytopeSet:
        Rm, pv = _as_rotation(R, p, "PolytopeSet")
        out = object.__new__(PolytopeSet)
        out.polytopes = tuple(q.transformed(Rm, pv) for q in self.polytopes)
        out.names = self.names
        out._feat = self._feat.transformed(Rm, pv)
        return out

    def transformed_features_only(self, R: ArrayLike, p: ArrayLike) -> PolytopeSet:
        """Like `transformed`, but `polytopes` keeps the untransformed objects (cheapest)."""
        Rm, pv = _as_rotation(R, p, "PolytopeSet")
        out = object.__new__(PolytopeSet)
        out.polytopes = self.polytopes
        out.names = self.names
        out._feat = self._feat.transformed(Rm, pv)
        return out


# --------------------------------------------------------------------------------------------
# Vectorised cores. Query arrays have shape (..., 3) broadcasting against the polytope axis P.
# --------------------------------------------------------------------------------------------


def _take(a: FloatArray, idx: IntArray, shape: tuple[int, ...]) -> FloatArray:
    """a[..., idx, :] with a of shape (P, N, 3) broadcast to shape + (N, 3)."""
    b = np.broadcast_to(a, (*shape, *a.shape[-2:]))
    return np.take_along_axis(b, idx[..., None, None], axis=-2)[..., 0, :]


def _take1(a: FloatArray, idx: IntArray, shape: tuple[int, ...]) -> FloatArray:
    b = np.broadcast_to(a, (*shape, a.shape[-1]))
    return np.take_along_axis(b, idx[..., None], axis=-1)[..., 0]


def _safe_unit(v: FloatArray, fallback: FloatArray) -> FloatArray:
    nv = np.linalg.norm(v, axis=-1, keepdims=True)
    fb_n = np.linalg.norm(fallback, axis=-1, keepdims=True)
    ex = np.zeros_like(fallback)
    ex[..., 0] = 1.0
    fb = np.where(fb_n > 0.5, fallback, ex)
    return np.where(nv > 0, v / np.where(nv > 0, nv, 1.0), fb)


@dataclass
class _PointCore:
    distance: FloatArray
    normal: FloatArray
    closest: FloatArray
    inside: BoolArray
    s: FloatArray  # facet plane values (..., F)


def _point_core(X: FloatArray, f: _Features) -> _PointCore:
    Xc = X[..., None, :, None]  # (..., 1, 3, 1)
    s = (f.normals @ X[..., :, None])[..., 0] - f.offsets  # (..., F)
    shape = s.shape[:-1]
    # in-facet test: projection of X on the facet plane lies in the facet polygon
    hp = (f.hp_normals @ Xc)[..., 0] - f.hp_offsets  # (..., F, K)
    inface = hp.max(axis=-1) <= 0.0
    dF = np.where(inface, np.abs(s), np.inf)
    jf = np.argmin(dF, axis=-1)
    dFmin = _take1(dF, jf, shape)
    # edges (and through their endpoints, vertices)
    W = X[..., None, :] - f.edge_a  # (..., E, 3)
    t = np.clip(
        np.einsum("...ek,...ek->...e", W, np.broadcast_to(f.edge_d, W.shape)) * f.edge_inv, 0.0, 1.0
    )
    R = W - t[..., None] * f.edge_d
    dE2 = np.einsum("...ek,...ek->...e", R, R)
    je = np.argmin(dE2, axis=-1)
    dEmin = np.sqrt(_take1(dE2, je, shape))
    Rmin = _take(R, je, shape)
    # inside (solids): nearest facet plane
    jmax = np.argmax(s, axis=-1)
    smax = _take1(s, jmax, shape)
    nmax = _take(f.normals, jmax, shape)
    inside = f.solid & (smax < 0.0)

    use_f = dFmin <= dEmin
    nf = _take(f.normals, jf, shape)
    sf = _take1(s, jf, shape)
    # facet candidate: signed side (a flat polygon is seen from both sides through ±n)
    n_facet = np.where((sf >= 0.0)[..., None], nf, -nf)
    tiny = _NORMAL_TOL * f.scale
    n_edge = np.where(
        (dEmin > tiny)[..., None], Rmin / np.where(dEmin > tiny, dEmin, 1.0)[..., None], nmax
    )
    n_out = _safe_unit(np.where(use_f[..., None], n_facet, n_edge), nmax)
    d_out = np.where(use_f, dFmin, dEmin)
    c_out = np.where(use_f[..., None], X - sf[..., None] * nf, X - Rmin)

    distance = np.where(inside, smax, d_out)
    normal = np.where(inside[..., None], nmax, n_out)
    closest = np.where(inside[..., None], X - smax[..., None] * nmax, c_out)
    return _PointCore(distance, normal, closest, inside, s)


@dataclass
class _SegCore:
    distance: FloatArray  # of the axis segment (no radius)
    normal: FloatArray
    seg_param: FloatArray
    seg_point: FloatArray
    poly_point: FloatArray
    inside: BoolArray
    depth: FloatArray


def _segment_core(A0: FloatArray, A1: FloatArray, f: _Features) -> _SegCore:
    A0, A1 = np.broadcast_arrays(A0, A1)
    p0 = _point_core(A0, f)
    p1 = _point_core(A1, f)
    shape = p0.distance.shape
    A0 = np.broadcast_to(A0, (*shape, 3))
    A1 = np.broadcast_to(A1, (*shape, 3))
    u = A1 - A0
    uu = np.einsum("...k,...k->...", u, u)
    uinv = np.divide(1.0, uu, out=np.zeros_like(uu), where=uu > 0.0)

    # vertices against the segment
    W = f.verts - A0[..., None, :]  # (..., M, 3)
    tv = np.clip(np.einsum("...mk,...k->...m", W, u) * uinv[..., None], 0.0, 1.0)
    Rv = W - tv[..., None] * u[..., None, :]  # polytope vertex − segment point
    dv2 = np.einsum("...mk,...mk->...m", Rv, Rv)
    jv = np.argmin(dv2, axis=-1)
    dv = np.sqrt(_take1(dv2, jv, shape))
    sv = _take1(tv, jv, shape)
    yv = _take(np.broadcast_to(f.verts, W.shape), jv, shape)

    # edges against the segment, interior closest points only
    D = np.broadcast_to(f.edge_d, (*shape, *f.edge_d.shape[-2:]))
    w0 = A0[..., None, :] - f.edge_a  # (..., E, 3)
    a = uu[..., None]
    e = np.einsum("...ek,...ek->...e", D, D)
    b = np.einsum("...ek,...k->...e", D, u)
    c = np.einsum("...ek,...k->...e", w0, u)
    fd = np.einsum("...ek,...ek->...e", D, w0)
    den = a * e - b * b
    ok = den > 1e-14 * a * e
    dens = np.where(ok, den, 1.0)
    se = (b * fd - c * e) / dens
    te = (a * fd - b * c) / dens
    se = np.where(ok, se, 0.5)
    ok &= (se > 0.0) & (se < 1.0) & (te > 0.0) & (te < 1.0)
    Re = w0 + se[..., None] * u[..., None, :] - te[..., None] * D  # segment point − edge point
    de2 = np.where(ok, np.einsum("...ek,...ek->...e", Re, Re), np.inf)
    je = np.argmin(de2, axis=-1)
    dee = np.sqrt(_take1(de2, je, shape))
    see = _take1(se, je, shape)
    Ree = _take(Re, je, shape)

    # choose the outside candidate
    cand_d = np.stack([p0.distance, p1.distance, dv, dee], axis=-1)
    k = np.argmin(cand_d, axis=-1)
    d_out = _take1(cand_d, k, shape)
    s_out = np.choose(k, [np.zeros(shape), np.ones(shape), sv, see])
    seg_pt = A0 + s_out[..., None] * u
    poly_pt = np.choose(k[..., None], [p0.closest, p1.closest, yv, seg_pt - Ree])
    tiny = (_NORMAL_TOL * f.scale)[..., None]
    sep = seg_pt - poly_pt
    nsep = np.linalg.norm(sep, axis=-1, keepdims=True)
    n_pt = np.where((k == 0)[..., None], p0.normal, p1.normal)
    n_out = np.where(
        (k <= 1)[..., None],
        n_pt,
        np.where(nsep > tiny, sep / np.where(nsep > tiny, nsep, 1.0), n_pt),
    )

    # penetration: origin in K = O ⊕ (−S); depth = min over candidate normals of h_K
    hF = -np.minimum(p0.s, p1.s)  # (..., F)
    Cr = np.cross(D, u[..., None, :])  # (..., E, 3)
    ncr = np.linalg.norm(Cr, axis=-1)
    lens = np.sqrt(e * a)
    okc = ncr > 1e-12 * np.where(lens > 0, lens, 1.0)
    w = Cr / np.where(okc, ncr, 1.0)[..., None]
    vw = np.einsum("...ek,...mk->...em", w, np.broadcast_to(f.verts, (*shape, *f.verts.shape[-2:])))
    wa0 = np.einsum("...ek,...k->...e", w, A0)
    wa1 = np.einsum("...ek,...k->...e", w, A1)
    hp_ = np.where(okc, vw.max(axis=-1) - np.minimum(wa0, wa1), np.inf)
    hm_ = np.where(okc, -vw.min(axis=-1) + np.maximum(wa0, wa1), np.inf)
    hall = np.concatenate([hF, hp_, hm_], axis=-1)
    dirs = np.concatenate(
        [np.broadcast_to(f.normals, (*shape, *f.normals.shape[-2:])), w, -w], axis=-2
    )
    jh = np.argmin(hall, axis=-1)
    depth = _take1(hall, jh, shape)
    ustar = _take(dirs, jh, shape)
    # flat polygons: only a transversal crossing through the polygon penetrates
    s00 = p0.s[..., 0]
    s10 = p1.s[..., 0]
    cross_ok = s00 * s10 < 0.0
    tau = np.where(cross_ok, s00 / np.where(cross_ok, s00 - s10, 1.0), 0.0)
    Xc = A0 + tau[..., None] * u
    hpc = (f.hp_normals[..., 0, :, :] @ Xc[..., :, None])[..., 0] - f.hp_offsets[..., 0, :]
    flat_hit = cross_ok & (hpc.max(axis=-1) <= 0.0)
    inside = (depth > 0.0) & (f.solid | (f.flat & flat_hit))

    ua0 = np.einsum("...k,...k->...", ustar, A0)
    ua1 = np.einsum("...k,...k->...", ustar, A1)
    tie = np.abs(ua0 - ua1) <= 1e-12 * np.maximum(f.scale, np.sqrt(uu))
    s_in = np.where(tie, 0.5, np.where(ua0 < ua1, 0.0, 1.0))
    # an edge × segment normal is ⟂ the segment: the contact is where the segment meets the edge
    # line seen along u*, i.e. the (unclamped) closest points of the two lines
    nF = hF.shape[-1]
    nE = Cr.shape[-2]
    is_cross = jh >= nF
    ke = np.where(is_cross, (jh - nF) % nE, 0)
    s_cross = np.clip(_take1(se, ke, shape), 0.0, 1.0)
    s_in = np.where(is_cross, s_cross, s_in)
    s_in = np.where(uu > 0, s_in, 0.0)
    seg_in = A0 + s_in[..., None] * u
    poly_in = seg_in + depth[..., None] * ustar

    ins = inside[..., None]
    return _SegCore(
        distance=np.where(inside, -depth, d_out),
        normal=np.where(ins, ustar, n_out),
        seg_param=np.where(inside, s_in, s_out),
        seg_point=np.where(ins, seg_in, seg_pt),
        poly_point=np.where(ins, poly_in, poly_pt),
        inside=inside,
        depth=np.where(inside, depth, 0.0),
    )


# --------------------------------------------------------------------------------------------
# Public results and entry points
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DistanceResult:
    """Point (or sphere) to polytope. `closest_point` is on the polytope's boundary."""

    distance: float
    normal: FloatArray
    closest_point: FloatArray
    inside: bool
    penetration_depth: float


@dataclass(frozen=True)
class CapsuleDistanceResult:
    """Capsule (segment a–b inflated by `radius`) to polytope.

    `segment_point` = a + s (b − a) is the robot-side witness on the capsule axis; `witness_point`
    = segment_point − radius · normal is on the capsule surface (nᵀJ_p is the same at both, since
    they differ by a vector along n on one rigid link). `polytope_point` is the obstacle-side
    witness (when penetrating: the segment point moved out by the penetration depth along normal).
    `inside` means the axis segment meets the polytope; `penetration_depth` is that of the segment
    (0 when separated); `distance` is signed and has the radius subtracted.
    """

    distance: float
    normal: FloatArray
    s: float
    segment_point: FloatArray
    witness_point: FloatArray
    polytope_point: FloatArray
    inside: bool
    penetration_depth: float


@dataclass(frozen=True)
class PointDistances:
    """Batched point/sphere results, arrays of shape (Q, P) (normal etc. (Q, P, 3))."""

    distance: FloatArray
    normal: FloatArray
    closest_point: FloatArray
    inside: BoolArray
    penetration_depth: FloatArray
    names: tuple[str, ...]


@dataclass(frozen=True)
class CapsuleDistances:
    """Batched capsule results, arrays of shape (Q, P) (vectors (Q, P, 3))."""

    distance: FloatArray
    normal: FloatArray
    s: FloatArray
    segment_point: FloatArray
    witness_point: FloatArray
    polytope_point: FloatArray
    inside: BoolArray
    penetration_depth: FloatArray
    names: tuple[str, ...]


def _vec3(x: ArrayLike, what: str) -> FloatArray:
    v = np.asarray(x, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise GeometryError(what, f"expected a finite 3-vector, got {v!r}")
    return v


def _pts(x: ArrayLike, what: str) -> FloatArray:
    v = np.asarray(x, dtype=float)
    if v.ndim == 1:
        v = v[None, :]
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise GeometryError(what, f"expected finite (Q, 3) points, got shape {v.shape}")
    return v


def point_polytope_distance(p: ArrayLike, poly: ConvexPolytope) -> DistanceResult:
    """Exact signed distance from point p to the polytope, with unit normal (polytope → point)."""
    X = _vec3(p, "point")
    r = _point_core(X[None, :], poly._feat)
    d = float(r.distance[0])
    return DistanceResult(
        distance=d,
        normal=r.normal[0],
        closest_point=r.closest[0],
        inside=bool(r.inside[0]),
        penetration_depth=-d if r.inside[0] else 0.0,
    )


def sphere_polytope_distance(
    center: ArrayLike, radius: float, poly: ConvexPolytope
) -> DistanceResult:
    """Point distance minus radius (the detection platform is a sphere)."""
    r = point_polytope_distance(center, poly)
    return DistanceResult(
        distance=r.distance - radius,
        normal=r.normal,
        closest_point=r.closest_point,
        inside=r.inside or r.distance < radius,
        penetration_depth=max(radius - r.distance, 0.0),
    )


def capsule_polytope_distance(
    a: ArrayLike, b: ArrayLike, radius: float, poly: ConvexPolytope
) -> CapsuleDistanceResult:
    """Exact signed distance from the capsule (segment a–b, radius) to the polytope."""
    A0 = _vec3(a, "capsule a")
    A1 = _vec3(b, "capsule b")
    if not (np.isfinite(radius) and radius >= 0):
        raise GeometryError("capsule", f"radius must be finite and ≥ 0, got {radius}")
    r = _segment_core(A0[None, :], A1[None, :], poly._feat)
    d = float(r.distance[0])
    n = r.normal[0]
    return CapsuleDistanceResult(
        distance=d - radius,
        normal=n,
        s=float(r.seg_param[0]),
        segment_point=r.seg_point[0],
        witness_point=r.seg_point[0] - radius * n,
        polytope_point=r.poly_point[0],
        inside=bool(r.inside[0]),
        penetration_depth=float(r.depth[0]),
    )


def _as_set(polys: PolytopeSet | list[ConvexPolytope] | tuple[ConvexPolytope, ...]) -> PolytopeSet:
    return polys if isinstance(polys, PolytopeSet) else PolytopeSet(polys)


def points_polytopes_distance(
    points: ArrayLike,
    polys: PolytopeSet | list[ConvexPolytope] | tuple[ConvexPolytope, ...],
    *,
    pairwise: bool = False,
) -> PointDistances:
    """All pairs (Q points × P polytopes) → arrays (Q, P); `pairwise`: point i vs polytope i."""
    S = _as_set(polys)
    X = _pts(points, "points")
    if pairwise:
        if X.shape[0] != len(S):
            raise GeometryError("points", f"pairwise needs {len(S)} points, got {X.shape[0]}")
        r = _point_core(X, S._feat)
    else:
        r = _point_core(X[:, None, :], S._feat)
    return PointDistances(
        distance=r.distance,
        normal=r.normal,
        closest_point=r.closest,
        inside=r.inside,
        penetration_depth=np.where(r.inside, -r.distance, 0.0),
        names=S.names,
    )


def capsules_polytopes_distance(
    a: ArrayLike,
    b: ArrayLike,
    radius: ArrayLike,
    polys: PolytopeSet | list[ConvexPolytope] | tuple[ConvexPolytope, ...],
    *,
    pairwise: bool = False,
) -> CapsuleDistances:
    """All pairs (Q capsules × P polytopes) → arrays (Q, P); `pairwise`: capsule i vs polytope i.

    A sphere is a capsule with a == b; a point is a sphere of radius 0.
    """
    S = _as_set(polys)
    A0 = _pts(a, "capsule a")
    A1 = _pts(b, "capsule b")
    rad = np.broadcast_to(np.asarray(radius, dtype=float), (A0.shape[0],))
    if A1.shape != A0.shape:
        raise GeometryError("capsule b", f"shape {A1.shape} differs from a {A0.shape}")
    if not np.all(np.isfinite(rad)) or np.any(rad < 0):
        raise GeometryError("capsule radius", "radii must be finite and ≥ 0")
    if pairwise:
        if A0.shape[0] != len(S):
            raise GeometryError("capsules", f"pairwise needs {len(S)} capsules, got {A0.shape[0]}")
        r = _segment_core(A0, A1, S._feat)
        rr = rad
    else:
        r = _segment_core(A0[:, None, :], A1[:, None, :], S._feat)
        rr = rad[:, None]
    return CapsuleDistances(
        distance=r.distance - rr,
        normal=r.normal,
        s=r.seg_param,
        segment_point=r.seg_point,
        witness_point=r.seg_point - rr[..., None] * r.normal,
        polytope_point=r.poly_point,
        inside=r.inside,
        penetration_depth=r.depth,
        names=S.names,
    )


# --------------------------------------------------------------------------------------------
# Eq. (16): the paper's method of record
# --------------------------------------------------------------------------------------------


def _polish_active_set(A: FloatArray, act: BoolArray) -> FloatArray | None:
    """Solve min ‖e‖ s.t. A_act e = 1 and check the KKT conditions of (16) (A e ≥ 1, multipliers
    ≥ 0), dropping negative multipliers a few times; None if that does not certify an optimum."""
    act = act.copy()
    for _ in range(A.shape[0]):
        if not act.any():
            return None
        Aa = A[act]
        mu = np.linalg.lstsq(Aa @ Aa.T, np.ones(Aa.shape[0]), rcond=None)[0]
        e = Aa.T @ mu
        if np.min(mu) < -1e-12 * float(np.max(np.abs(mu))):
            act[np.flatnonzero(act)[int(np.argmin(mu))]] = False
            continue
        return e if np.all(A @ e >= 1.0 - 1e-12) else None
    return None


def eq16_distance(
    p: ArrayLike,
    poly: ConvexPolytope,
    *,
    method: Literal["active-set", "lbfgs"] = "active-set",
    polish: bool = True,
) -> DistanceResult:
    """Distance by the QP (16): min eᵀe s.t. (V_i − P)ᵀe ≥ 1; d = 1/‖e‖, closest = P + e/‖e‖².

    method "active-set" solves (16) with daqp (exact active-set, tolerances tightened);
    "lbfgs" maximises its dual 1ᵀλ − ½‖(V − P)ᵀλ‖² over λ ≥ 0 with L-BFGS-B (the paper's
    solver family). The dual Hessian has rank 3, and L-BFGS-B alone stalls at relative errors up
    to ~5e-3 on some cases, so by default (`polish`) the active set it finds is solved exactly
    and certified by the KKT conditions. (16) is infeasible when P is in the polytope (no
    separating plane): then the result falls back to the H-representation (inside, depth).
    """
    X = _vec3(p, "point")
    A = poly.extreme_vertices - X
    e: FloatArray | None = None
    if method == "active-set":
        import daqp

        m = A.shape[0]
        x, _, flag, _ = daqp.solve(
            np.eye(3),
            np.zeros(3),
            np.ascontiguousarray(A),
            np.full(m, 1e30),
            np.ones(m),
            np.zeros(m, dtype=np.intc),
            primal_tol=1e-12,
            dual_tol=1e-14,
        )
        if flag == 1:
            e = np.asarray(x, dtype=float)
    elif method == "lbfgs":
        from scipy.optimize import minimize

        def negdual(lam: FloatArray) -> tuple[float, FloatArray]:
            g = A.T @ lam
            return 0.5 * float(g @ g) - float(lam.sum()), A @ g - 1.0

        lam0 = np.full(A.shape[0], 1.0 / max(float(np.max(np.einsum("ij,ij->i", A, A))), 1e-300))
        res = minimize(
            negdual,
            lam0,
            jac=True,
            method="L-BFGS-B",
            bounds=[(0.0, None)] * A.shape[0],
            options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 500},
        )
        g = A.T @ res.x
        # bounded dual ⇔ primal feasible; an unbounded dual (P inside) shows as a huge λ
        if np.all(A @ g >= 1.0 - 1e-6) and np.isfinite(res.fun) and float(g @ g) < 1e24:
            e = g
            if polish:
                e_p = _polish_active_set(A, res.x > 1e-6 * float(np.max(res.x)))
                if e_p is not None:
                    e = e_p
    else:
        raise GeometryError("eq16_distance", f"unknown method '{method}'")
    if e is None or not np.all(np.isfinite(e)) or float(e @ e) == 0.0:
        return point_polytope_distance(X, poly)
    ee = float(e @ e)
    n_paper = e / ee
    return DistanceResult(
        distance=1.0 / np.sqrt(ee),
        normal=-e / np.sqrt(ee),
        closest_point=X + n_paper,
        inside=False,
        penetration_depth=0.0,
    )


# --------------------------------------------------------------------------------------------
# 2-D reduction: prisms extruded along the bridge axis x
# --------------------------------------------------------------------------------------------


def _polygon2_ccw(poly: FloatArray, name: str) -> FloatArray:
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3 or not np.all(np.isfinite(poly)):
        raise GeometryError(
            name, f"cross-section must be a finite (k, 2) polygon, k ≥ 3, got {poly.shape}"
        )
    try:
        h = ConvexHull(poly)
    except QhullError as exc:
        raise GeometryError(name, f"degenerate cross-section: {exc}".splitlines()[0]) from exc
    if len(h.vertices) != poly.shape[0]:
        raise GeometryError(
            name, "cross-section is not strictly convex (a vertex inside or on an edge)"
        )
    return np.asarray(poly[h.vertices], dtype=float)  # qhull 2-D: counter-clockwise


@dataclass(frozen=True, eq=False)
class PrismPolytope:
    """A convex prism: polygon `section` (k, 2) in (y, z), extruded over x ∈ [x_min, x_max].

    Queries are done in 2-D (the paper's reduction); `polytope` is the same solid in 3-D.
    """

    name: str
    section: FloatArray
    x_min: float
    x_max: float
    polytope: ConvexPolytope = field(init=False, repr=False)
    _m: FloatArray = field(init=False, repr=False)
    _c: FloatArray = field(init=False, repr=False)
    _ea: FloatArray = field(init=False, repr=False)
    _ed: FloatArray = field(init=False, repr=False)
    _einv: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        sec = _polygon2_ccw(np.asarray(self.section, dtype=float), self.name)
        if not (np.isfinite(self.x_min) and np.isfinite(self.x_max) and self.x_max > self.x_min):
            raise GeometryError(self.name, f"need x_min < x_max, got {self.x_min}, {self.x_max}")
        d = np.roll(sec, -1, axis=0) - sec
        m = np.column_stack([d[:, 1], -d[:, 0]])
        m /= np.linalg.norm(m, axis=1, keepdims=True)
        V = np.vstack(
            [np.column_stack([np.full(len(sec), x), sec]) for x in (self.x_min, self.x_max)]
        )
        object.__setattr__(self, "section", sec)
        object.__setattr__(self, "x_min", float(self.x_min))
        object.__setattr__(self, "x_max", float(self.x_max))
        object.__setattr__(self, "polytope", ConvexPolytope(self.name, V))
        object.__setattr__(self, "_m", m)
        object.__setattr__(self, "_c", np.einsum("ij,ij->i", m, sec))
        object.__setattr__(self, "_ea", sec)
        object.__setattr__(self, "_ed", d)
        object.__setattr__(self, "_einv", 1.0 / np.einsum("ij,ij->i", d, d))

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
