"""Eq. (16) vs the fast path, 2-D prism vs 3-D, inside points, transforms, batching, errors."""

from __future__ import annotations

import numpy as np
import pytest
from distance_oracle import random_query_point, random_rotation, random_vertices

from planner.errors import PlannerError
from planner.geometry.polytope_distance import (
    ConvexPolytope,
    GeometryError,
    PolytopeSet,
    PrismPolytope,
    capsule_polytope_distance,
    capsules_polytopes_distance,
    eq16_distance,
    point_polytope_distance,
    points_polytopes_distance,
    sphere_polytope_distance,
)

TOL = 1e-9


def _outside_cases(rng: np.random.Generator, n: int, kinds=("solid", "box", "flat", "line")):
    out = []
    while len(out) < n:
        P = ConvexPolytope("p", random_vertices(rng, str(rng.choice(kinds))))
        p = random_query_point(rng, P)
        if point_polytope_distance(p, P).distance > 1e-6:
            out.append((P, p))
    return out


def test_eq16_active_set_equals_fast_path() -> None:
    rng = np.random.default_rng(16)
    for P, p in _outside_cases(rng, 1000):
        fast = point_polytope_distance(p, P)
        qp = eq16_distance(p, P)
        assert abs(qp.distance - fast.distance) <= TOL * max(1.0, fast.distance)
        assert np.linalg.norm(qp.closest_point - fast.closest_point) <= 1e-8
        assert np.linalg.norm(qp.normal - fast.normal) <= 1e-8 / min(1.0, fast.distance)


def test_eq16_lbfgs_dual_converges() -> None:
    """The paper's L-BFGS route, on the dual of (16): alone it is slow on this rank-3 problem
    (its error is printed); with the active-set polish it matches the exact path."""
    rng = np.random.default_rng(161)
    worst = worst_raw = 0.0
    for P, p in _outside_cases(rng, 40, kinds=("solid", "box")):
        fast = point_polytope_distance(p, P)
        lb = eq16_distance(p, P, method="lbfgs")
        raw = eq16_distance(p, P, method="lbfgs", polish=False)
        worst = max(worst, abs(lb.distance - fast.distance) / max(1.0, fast.distance))
        worst_raw = max(worst_raw, abs(raw.distance - fast.distance) / max(1.0, fast.distance))
    print(
        f"\nL-BFGS-B on the dual of (16): max rel. error {worst_raw:.1e} raw, {worst:.1e} polished"
    )
    assert worst <= TOL


def test_eq16_inside_falls_back_to_penetration() -> None:
    box = ConvexPolytope(
        "box", np.array([[x, y, z] for x in (0, 1) for y in (0, 2) for z in (0, 3)])
    )
    r = eq16_distance([0.2, 1.0, 1.5], box)
    assert r.inside and r.distance == pytest.approx(-0.2) and np.allclose(r.normal, [-1, 0, 0])


def test_inside_points_negative_depth_unit_normal() -> None:
    rng = np.random.default_rng(3)
    n_in = 0
    for _ in range(2000):
        P = ConvexPolytope("s", random_vertices(rng, "solid"))
        w = rng.dirichlet(np.ones(len(P.extreme_vertices)))
        p = w @ P.extreme_vertices
        r = point_polytope_distance(p, P)
        assert abs(np.linalg.norm(r.normal) - 1.0) < 1e-12
        if r.inside:
            n_in += 1
            depth = float(np.min(P.facet_offsets - P.facet_normals @ p))
            assert r.distance == pytest.approx(-depth, abs=1e-12)
            assert r.penetration_depth == pytest.approx(depth, abs=1e-12)
            # the closest point is on the boundary, on the facet whose outward normal is returned
            assert np.allclose(r.closest_point - p, depth * r.normal, atol=1e-12)
            assert point_polytope_distance(r.closest_point, P).distance == pytest.approx(
                0, abs=1e-12
            )
    assert n_in > 1900


def test_degenerate_polytopes_never_crash_and_validate_solid_names_problem() -> None:
    rng = np.random.default_rng(5)
    for kind, word in (("flat", "coplanar"), ("line", "collinear"), ("point", "coincide")):
        P = ConvexPolytope(f"deg-{kind}", random_vertices(rng, kind))
        with pytest.raises(GeometryError, match=word) as exc:
            P.validate_solid()
        assert isinstance(exc.value, PlannerError) and exc.value.name == f"deg-{kind}"
        for _ in range(50):
            p = random_query_point(rng, P)
            r = point_polytope_distance(p, P)
            assert r.distance >= 0 and not r.inside and abs(np.linalg.norm(r.normal) - 1) < 1e-12
            c = capsule_polytope_distance(p, p + rng.normal(size=3), 0.1, P)
            assert np.isfinite(c.distance) and abs(np.linalg.norm(c.normal) - 1) < 1e-12
    with pytest.raises(GeometryError, match="at least 4"):
        ConvexPolytope("tri", np.eye(3)).validate_solid()
    ConvexPolytope("tet", np.vstack([np.zeros(3), np.eye(3)])).validate_solid()


@pytest.mark.parametrize(
    "bad", [np.zeros((0, 3)), np.zeros((4, 2)), np.array([[0, 0, np.nan]] * 4)]
)
def test_bad_vertices_raise(bad) -> None:
    with pytest.raises(GeometryError):
        ConvexPolytope("bad", bad)


def test_bad_queries_raise() -> None:
    P = ConvexPolytope("tet", np.vstack([np.zeros(3), np.eye(3)]))
    with pytest.raises(GeometryError):
        point_polytope_distance([0.0, np.inf, 0.0], P)
    with pytest.raises(GeometryError):
        capsule_polytope_distance([0, 0, 0], [1, 1, 1], -1.0, P)
    with pytest.raises(GeometryError):
        P.transformed(2 * np.eye(3), np.zeros(3))


def test_transformed_equals_rebuilt() -> None:
    rng = np.random.default_rng(11)
    for _ in range(100):
        kind = str(rng.choice(["solid", "box", "flat"]))
        P = ConvexPolytope("p", random_vertices(rng, kind))
        R, t = random_rotation(rng), rng.normal(size=3)
        moved = P.transformed(R, t)
        rebuilt = ConvexPolytope("p", P.vertices @ R.T + t)
        assert np.allclose(moved.vertices, rebuilt.vertices)
        for _ in range(10):
            p = random_query_point(rng, rebuilt)
            a, b = point_polytope_distance(p, moved), point_polytope_distance(p, rebuilt)
            assert a.distance == pytest.approx(b.distance, abs=1e-12)
            assert np.allclose(a.closest_point, b.closest_point, atol=1e-9)
            q = p + rng.normal(size=3)
            ca = capsule_polytope_distance(p, q, 0.05, moved)
            cb = capsule_polytope_distance(p, q, 0.05, rebuilt)
            assert ca.distance == pytest.approx(cb.distance, abs=1e-12)


def test_set_transform_and_all_pairs_equal_single_queries() -> None:
    rng = np.random.default_rng(12)
    polys = [
        ConvexPolytope(f"p{i}", random_vertices(rng, k))
        for i, k in enumerate(["solid", "box", "flat", "line", "point", "solid", "box"])
    ]
    R, t = random_rotation(rng), rng.normal(size=3)
    S = PolytopeSet(polys).transformed(R, t)
    moved = [P.transformed(R, t) for P in polys]
    pts = np.array([random_query_point(rng, moved[i % len(moved)]) for i in range(9)])
    ends = pts + rng.normal(size=(9, 3)) * 0.5
    rad = rng.uniform(0, 0.1, size=9)
    pr = points_polytopes_distance(pts, S)
    cr = capsules_polytopes_distance(pts, ends, rad, S)
    assert pr.distance.shape == (9, len(polys)) and cr.normal.shape == (9, len(polys), 3)
    for q in range(9):
        for j, P in enumerate(moved):
            a = point_polytope_distance(pts[q], P)
            assert pr.distance[q, j] == pytest.approx(a.distance, abs=1e-12)
            assert np.allclose(pr.normal[q, j], a.normal, atol=1e-9)
            c = capsule_polytope_distance(pts[q], ends[q], rad[q], P)
            assert cr.distance[q, j] == pytest.approx(c.distance, abs=1e-12)
            assert np.allclose(cr.witness_point[q, j], c.witness_point, atol=1e-9)
    # a sphere is a capsule with a == b
    sp = sphere_polytope_distance(pts[0], 0.1, moved[0])
    cp = capsule_polytope_distance(pts[0], pts[0], 0.1, moved[0])
    assert sp.distance == pytest.approx(cp.distance, abs=1e-12)


def _random_prism(rng: np.random.Generator) -> PrismPolytope:
    from scipy.spatial import ConvexHull

    pts = rng.normal(size=(int(rng.integers(3, 12)), 2)) * rng.uniform(0.2, 2.0, size=2)
    sec = pts[ConvexHull(pts).vertices]
    x0 = float(rng.normal() * 3)
    return PrismPolytope("member", sec, x0, x0 + float(rng.uniform(0.5, 20.0)))


def test_prism_2d_equals_3d() -> None:
    rng = np.random.default_rng(2)
    n_2d_capsules = 0
    for _ in range(150):
        pr = _random_prism(rng)
        for _ in range(10):
            p = random_query_point(rng, pr.polytope)
            a, b = pr.point_distance(p), point_polytope_distance(p, pr.polytope)
            assert a.distance == pytest.approx(b.distance, abs=1e-12)
            assert a.inside == b.inside
            assert (
                np.allclose(a.closest_point, b.closest_point, atol=1e-9)
                or abs(b.distance) < 1e-9
                or b.inside
            )  # ties between equally near facets inside
            assert abs(np.linalg.norm(a.normal) - 1.0) < 1e-12
            # capsules along or across the bridge
            q = p + rng.normal(size=3) * rng.uniform(0.1, 2.0)
            ca = pr.capsule_distance(p, q, 0.05)
            cb = capsule_polytope_distance(p, q, 0.05, pr.polytope)
            assert ca.distance == pytest.approx(cb.distance, abs=1e-12)
            inside_x = pr.x_min <= min(p[0], q[0]) and max(p[0], q[0]) <= pr.x_max
            n_2d_capsules += inside_x and not cb.inside
    assert n_2d_capsules > 100


def test_prism_rejects_bad_sections() -> None:
    with pytest.raises(GeometryError, match="convex"):
        PrismPolytope("m", np.array([[0, 0], [2, 0], [1, 0.1], [2, 2], [0, 2]]), 0, 1)
    with pytest.raises(GeometryError, match="x_min"):
        PrismPolytope("m", np.array([[0, 0], [1, 0], [0, 1]]), 1, 1)
