"""coal (GJK/EPA) as the distance oracle, and random polytope/query generators for the tests."""

from __future__ import annotations

import coal
import numpy as np
from numpy.typing import NDArray

from planner.geometry.polytope_distance import ConvexPolytope

FloatArray = NDArray[np.float64]

# Tightened from coal's defaults (1e-6): with these, GJK/EPA agree with the exact path to ~1e-12.
# Not tighter for GJK: with gjk_tolerance = 1e-14 coal reports false contact (distance 0) for
# 29 of 2000 outside points near prism (bridge-member) facets; 1e-12 gives none.
GJK_TOL = 1e-12
EPA_TOL = 1e-14


def request() -> coal.DistanceRequest:
    req = coal.DistanceRequest()
    req.gjk_tolerance = GJK_TOL
    req.epa_tolerance = EPA_TOL
    req.gjk_max_iterations = 1000
    req.epa_max_iterations = 1000
    return req


def coal_polytope(poly: ConvexPolytope) -> coal.ConvexBase | _Placed:
    """coal geometry for `poly` (placed at the identity): qhull's hull for solids, a fan of the
    extreme points for a flat polygon (coal's support function on ≤ 32 points is a brute-force max,
    so the triangles are irrelevant), and a radius-0 capsule or sphere for a segment or a point."""
    pts = np.asarray(poly.extreme_vertices, dtype=float)
    if poly.affine_dim <= 1:  # coal's Convex misjudges these (GJK on a degenerate triangle)
        a, b = pts[0], pts[-1]
        return _segment_shape(a, b)
    sv = coal.StdVec_Vec3s()
    if poly.affine_dim == 3:
        for v in poly.vertices:
            sv.append(np.asarray(v, dtype=float))
        return coal.ConvexBase.convexHull(sv, False, "")
    while len(pts) < 3:
        pts = np.vstack([pts, pts[:1]])
    for v in pts:
        sv.append(v)
    tr = coal.StdVec_Triangle()
    for i in range(1, len(pts) - 1):
        tr.append(coal.Triangle(0, i, i + 1))
    return coal.Convex(sv, tr)


class _Placed:
    """A coal shape with its own placement (segments and points are not Convex objects)."""

    def __init__(self, geom: coal.CollisionGeometry, T: coal.Transform3s) -> None:
        self.geom = geom
        self.T = T


def _segment_shape(a: FloatArray, b: FloatArray) -> _Placed:
    L = float(np.linalg.norm(b - a))
    if L == 0.0:
        T = coal.Transform3s()
        T.setTranslation(np.asarray(a, dtype=float))
        return _Placed(coal.Sphere(0.0), T)
    return _Placed(coal.Capsule(0.0, L), coal.Transform3s(_rot_z_to(b - a), (a + b) / 2))


def _geom(cv: coal.ConvexBase | _Placed) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
    if isinstance(cv, _Placed):
        return cv.geom, cv.T
    return cv, coal.Transform3s()


def _rot_z_to(d: FloatArray) -> FloatArray:
    z = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def coal_point(cv: coal.ConvexBase, p: FloatArray, req: coal.DistanceRequest):
    """(distance, point on polytope, normal polytope→point) from coal."""
    T = coal.Transform3s()
    T.setTranslation(np.asarray(p, dtype=float))
    res = coal.DistanceResult()
    g, Tg = _geom(cv)
    d = coal.distance(g, Tg, coal.Sphere(0.0), T, req, res)
    return d, np.array(res.getNearestPoint1()), np.array(res.normal)


def coal_capsule(cv: coal.ConvexBase, a: FloatArray, b: FloatArray, r: float, req):
    """(distance, polytope point, capsule point, normal) from coal."""
    L = float(np.linalg.norm(b - a))
    if L == 0.0:
        geom = coal.Sphere(r)
        T = coal.Transform3s()
        T.setTranslation(np.asarray(a, dtype=float))
    else:
        geom = coal.Capsule(r, L)
        T = coal.Transform3s(_rot_z_to(b - a), (a + b) / 2)
    res = coal.DistanceResult()
    g, Tg = _geom(cv)
    d = coal.distance(g, Tg, geom, T, req, res)
    return (
        d,
        np.array(res.getNearestPoint1()),
        np.array(res.getNearestPoint2()),
        np.array(res.normal),
    )


def random_rotation(rng: np.random.Generator) -> FloatArray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


KINDS = ("solid", "box", "flat", "line", "point")


def random_vertices(rng: np.random.Generator, kind: str) -> FloatArray:
    """4–30 random points (boxes have 8) of the given kind, randomly scaled, rotated, placed."""
    m = int(rng.integers(4, 31))
    scale = float(rng.choice([0.05, 0.5, 2.0]))
    if kind == "solid":
        V = rng.normal(size=(m, 3)) * rng.uniform(0.3, 1.0, size=3)
    elif kind == "box":  # coplanar facets that qhull triangulates and we merge
        h = rng.uniform(0.2, 1.0, size=3)
        V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * h
    elif kind == "flat":
        V = rng.normal(size=(m, 3))
        V[:, 2] = 0.0
    elif kind == "line":
        V = np.outer(rng.normal(size=m), rng.normal(size=3))
    else:
        V = np.zeros((m, 3))
    return (V * scale) @ random_rotation(rng).T + rng.normal(size=3) * scale


def random_query_point(rng: np.random.Generator, poly: ConvexPolytope) -> FloatArray:
    """Inside (solids), near the surface (both sides) or far."""
    V = poly.extreme_vertices
    c = V.mean(axis=0)
    size = float(max(np.max(np.linalg.norm(V - c, axis=1)), 1e-3))
    mode = rng.integers(0, 4)
    if mode == 0:  # convex combination: inside (or on a degenerate polytope)
        w = rng.dirichlet(np.ones(len(V)))
        return w @ V
    if mode == 1:  # near a vertex/edge/face, outside or inside by up to 1 % of the size
        w = rng.dirichlet(np.full(len(V), 0.2))
        return w @ V + rng.normal(size=3) * size * 10.0 ** rng.uniform(-6, -2)
    if mode == 2:
        return c + rng.normal(size=3) * size * 1.5
    return c + rng.normal(size=3) * size * 20.0
