"""Exact signed distances from robot geometry (points, spheres, capsules) to convex polytopes.

The production path of paper section III.C: closed-form feature enumeration (facets, edges,
vertices) on each polytope's precomputed H-representation and edge list, vectorised with numpy
over queries × polytopes. It agrees with the paper's QP (16) (tests/oracles/eq16.py) and with
coal's GJK/EPA to 1e-9 (tests/distance). Derivation: docs/geometry.md.

Contract (all results, metres):
- `distance` is signed: > 0 separated, < 0 penetrating (= −penetration depth, the minimum
  translation distance); for capsules and spheres the radius is already subtracted.
- `normal` is a unit vector FROM the polytope TO the robot geometry; the paper's collision
  vector (robot → obstacle) is n_paper = −d·normal, so the damper row (19) reads
  −normalᵀ J_p q̇ ≤ δ (d − d_s).
- capsule results carry the segment parameter s ∈ [0, 1] and witnesses on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.geometry.polytope import ConvexPolytope, GeometryError, PolytopeFeatures, PolytopeSet

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

__all__ = [
    "CapsuleDistanceResult",
    "CapsuleDistances",
    "DistanceResult",
    "PointDistances",
    "capsule_polytope_distance",
    "capsules_polytopes_distance",
    "point_polytope_distance",
    "points_polytopes_distance",
    "sphere_polytope_distance",
]

# Below this (relative to the polytope scale) a separation vector is too short to give a normal.
_NORMAL_TOL = 1e-12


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


def _point_core(X: FloatArray, f: PolytopeFeatures) -> _PointCore:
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


def _segment_core(A0: FloatArray, A1: FloatArray, f: PolytopeFeatures) -> _SegCore:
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
    r = _point_core(X[None, :], poly.features)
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
    r = _segment_core(A0[None, :], A1[None, :], poly.features)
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
        r = _point_core(X, S.features)
    else:
        r = _point_core(X[:, None, :], S.features)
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
        r = _segment_core(A0, A1, S.features)
        rr = rad
    else:
        r = _segment_core(A0[:, None, :], A1[:, None, :], S.features)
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
