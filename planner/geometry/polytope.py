"""Convex polytopes (paper eq. 13, O = conv{V_1..V_m}) with their H-representation and edges.

`ConvexPolytope(name, vertices)` validates the vertices (finite, (m, 3)), finds the affine
dimension, the extreme vertices, merged facet planes nᵀx ≤ b (outward unit n), each facet's
in-plane edge half-planes and the edge list; degenerate (flat, line, point) sets are kept and
`validate_solid()` rejects them for scenarios. `PolytopeSet` stacks many polytopes into padded
feature arrays (`PolytopeFeatures`) for the batched queries of `polytope_distance`; both move
rigidly (`transformed(R, p)`, R a rotation) without a new hull. Units: metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from planner.errors import PlannerError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

__all__ = ["ConvexPolytope", "GeometryError", "PolytopeFeatures", "PolytopeSet"]

# Relative tolerance for the affine dimension of a vertex set and for merging coplanar facets.
_DIM_TOL = 1e-10
_MERGE_TOL = 1e-10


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
class PolytopeFeatures:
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

    def transformed(self, R: FloatArray, p: FloatArray) -> PolytopeFeatures:
        Rt = R.T
        normals = self.normals @ Rt
        hp_normals = self.hp_normals @ Rt
        return PolytopeFeatures(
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


def _stack(feats: list[PolytopeFeatures]) -> PolytopeFeatures:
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

    return PolytopeFeatures(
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


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """np.cross of 3-vectors (broadcast): the same products and differences in the same order,
    without its axis handling, which cost more than the arithmetic on a polytope's few facets
    (a log's model builds its obstacles' hulls once per read)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    c0 = a1 * b2 - a2 * b1
    out = np.empty((*np.shape(c0), 3))
    out[..., 0] = c0
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _next(a: NDArray[Any], axis: int = 0) -> NDArray[Any]:
    """np.roll(a, -1, axis) for axis 0 or 1: each entry's successor, the first after the last."""
    if axis == 0:
        return np.concatenate([a[1:], a[:1]])
    return np.concatenate([a[:, 1:], a[:, :1]], axis=1)


def _plane_basis(n: FloatArray) -> tuple[FloatArray, FloatArray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = _cross(n, a)
    u /= np.linalg.norm(u)
    return u, _cross(n, u)


def _polygon_halfplanes(poly: FloatArray, n: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Half-planes (m, c) of a convex polygon given counter-clockwise about its normal n."""
    d = _next(poly) - poly
    m = _cross(d, n)
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    return m, np.einsum("ij,ij->i", m, poly)


def _order_ccw(points: FloatArray, n: FloatArray) -> FloatArray:
    u, w = _plane_basis(n)
    c = points.mean(axis=0)
    ang = np.arctan2((points - c) @ w, (points - c) @ u)
    return points[np.argsort(ang)]


def _merged_facets(
    V: FloatArray, simp: IntArray, label: IntArray, normals: FloatArray
) -> tuple[list[tuple[FloatArray, FloatArray]], IntArray]:
    """Each merged facet's in-plane half-planes (group k: the triangles of ``simp`` labelled
    k, its polygon counter-clockwise about normals[k]) and the polygons' vertex pairs: what
    `_polygon_halfplanes` gives per polygon, the same floats, vectorised over the facets of one
    vertex count (a Python loop per facet cost ~50 µs of a box's ~1 ms)."""
    ng = len(normals)
    mark = np.zeros((ng, len(V)), np.bool_)
    mark[np.repeat(label, simp.shape[1]), simp.reshape(-1)] = True
    sizes = mark.sum(axis=1)
    rows, cols = np.nonzero(mark)  # each group's vertices, ascending (np.unique's order)
    halfplanes: list[tuple[FloatArray, FloatArray]] = [(np.zeros((0, 3)), np.zeros(0))] * ng
    pairs = []
    for K in np.unique(sizes):
        groups = np.flatnonzero(sizes == K)
        idx = cols[np.isin(rows, groups)].reshape(len(groups), K)
        basis = [_plane_basis(n) for n in normals[groups]]
        u = np.array([b[0] for b in basis])
        w = np.array([b[1] for b in basis])
        # the angles as each polygon's own products give them (a batched product may round
        # otherwise, and a −0 for a +0 at ±π turns the polygon's first vertex)
        for j in range(len(groups)):
            q = V[idx[j]] - V[idx[j]].mean(axis=0)
            idx[j] = idx[j][np.argsort(np.arctan2(q @ w[j], q @ u[j]))]
        poly = V[idx]  # (G, K, 3)
        m = _cross(_next(poly, axis=1) - poly, normals[groups][:, None, :])
        m /= np.linalg.norm(m, axis=-1, keepdims=True)
        c = np.einsum("ij,ij->i", m.reshape(-1, 3), poly.reshape(-1, 3)).reshape(len(groups), K)
        for j, g in enumerate(groups):
            halfplanes[g] = (m[j], c[j])
        pairs.append(np.stack([idx, _next(idx, axis=1)], axis=-1).reshape(-1, 2))
    return halfplanes, np.concatenate(pairs)


def _edges_arrays(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    inv = np.divide(1.0, dd, out=np.zeros_like(dd), where=dd > 0.0)
    return a, d, inv


def _build_features(name: str, V: FloatArray) -> tuple[int, FloatArray, PolytopeFeatures]:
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
            flip = np.einsum("ij,ij->i", _cross(P1 - P0, P2 - P0), eqs[:, :3]) < 0
            simp = np.where(flip[:, None], simp[:, [0, 2, 1]], simp)
            T = V[simp]  # (F, 3, 3), counter-clockwise about the normal
            d = _next(T, axis=1) - T
            m3 = _cross(d, eqs[:, None, :3])
            m3 /= np.linalg.norm(m3, axis=-1, keepdims=True)
            facets_n = list(eqs[:, :3])
            facets_b = list(-eqs[:, 3])
            facets_hp = list(zip(m3, np.einsum("fkj,fkj->fk", m3, T), strict=True))
            pairs = np.concatenate([simp[:, [0, 1]], simp[:, [1, 2]], simp[:, [2, 0]]])
        else:
            g_eq = eqs[np.unique(label, return_index=True)[1]]  # each group's first triangle
            facets_n = list(g_eq[:, :3])
            facets_b = list(-g_eq[:, 3])
            facets_hp, pairs = _merged_facets(V, simp, label, g_eq[:, :3])
        # the edges: the distinct vertex pairs in lexicographic order (np.unique of the rows)
        ends = np.sort(pairs, axis=1).astype(np.int64)
        keys = np.unique(ends[:, 0] * len(V) + ends[:, 1])
        pairs = np.column_stack([keys // len(V), keys % len(V)])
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
        if np.dot(_cross(u, w), nrm) < 0:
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
    feats = PolytopeFeatures(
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
    features: PolytopeFeatures = field(init=False, repr=False)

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
        object.__setattr__(self, "features", feats)

    @classmethod
    def _from_parts(
        cls, name: str, vertices: FloatArray, dim: int, ext: FloatArray, feat: PolytopeFeatures
    ) -> ConvexPolytope:
        obj = object.__new__(cls)
        object.__setattr__(obj, "name", name)
        object.__setattr__(obj, "vertices", vertices)
        object.__setattr__(obj, "affine_dim", dim)
        object.__setattr__(obj, "extreme_vertices", ext)
        object.__setattr__(obj, "features", feat)
        return obj

    @property
    def is_solid(self) -> bool:
        return self.affine_dim == 3

    @property
    def facet_normals(self) -> FloatArray:
        """Outward unit facet normals (F, 3); empty for a polytope of dimension < 2."""
        return self.features.normals[0] if self.affine_dim >= 2 else np.zeros((0, 3))

    @property
    def facet_offsets(self) -> FloatArray:
        """Offsets b of the facet planes nᵀx ≤ b (F,)."""
        return self.features.offsets[0] if self.affine_dim >= 2 else np.zeros(0)

    @property
    def edges(self) -> FloatArray:
        """Edges as (E, 2, 3) endpoint pairs."""
        a, d = self.features.edge_a[0], self.features.edge_d[0]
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

    def transformed(self, R: ArrayLike, p: ArrayLike, name: str | None = None) -> ConvexPolytope:
        """This polytope moved by x ↦ R x + p (vertices and facet planes, no new hull)."""
        Rm, pv = _as_rotation(R, p, self.name)
        V = self.vertices @ Rm.T + pv
        ext = self.extreme_vertices @ Rm.T + pv
        V.setflags(write=False)
        ext.setflags(write=False)
        return ConvexPolytope._from_parts(
            name or self.name, V, self.affine_dim, ext, self.features.transformed(Rm, pv)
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
        self.features = _stack([p.features for p in self.polytopes])

    def __len__(self) -> int:
        return len(self.polytopes)

    def transformed(self, R: ArrayLike, p: ArrayLike) -> PolytopeSet:
        Rm, pv = _as_rotation(R, p, "PolytopeSet")
        out = object.__new__(PolytopeSet)
        out.polytopes = tuple(q.transformed(Rm, pv) for q in self.polytopes)
        out.names = self.names
        out.features = self.features.transformed(Rm, pv)
        return out

    def transformed_features_only(self, R: ArrayLike, p: ArrayLike) -> PolytopeSet:
        """Like `transformed`, but `polytopes` keeps the untransformed objects (cheapest)."""
        Rm, pv = _as_rotation(R, p, "PolytopeSet")
        out = object.__new__(PolytopeSet)
        out.polytopes = self.polytopes
        out.names = self.names
        out.features = self.features.transformed(Rm, pv)
        return out
