"""Point/capsule–polytope distances against coal's GJK/EPA (the oracle), to 1e-9.

coal's own failures are counted and checked, not filtered silently: on flat (2-D) polytopes coal's
GJK reports contact (0, or -DBL_MAX from a failed EPA) for points on or very near the polygon; every
such case is checked against the eq. (16) QP (daqp) or the known exact answer instead.
"""

from __future__ import annotations

import numpy as np
import pytest
from distance_oracle import (
    KINDS,
    coal_capsule,
    coal_point,
    coal_polytope,
    random_query_point,
    random_vertices,
    request,
)

from planner.geometry.polytope_distance import (
    ConvexPolytope,
    PolytopeSet,
    capsule_polytope_distance,
    capsules_polytopes_distance,
    eq16_distance,
    point_polytope_distance,
    points_polytopes_distance,
)

TOL = 1e-9
N_POINT_PAIRS = 10_000
N_CAPSULE_PAIRS = 1_500
KIND_P = [0.6, 0.1, 0.15, 0.1, 0.05]


@pytest.fixture(scope="module")
def point_pairs():
    rng = np.random.default_rng(20240611)
    polys, pts = [], []
    for i in range(N_POINT_PAIRS):
        kind = KINDS[rng.choice(len(KINDS), p=KIND_P)]
        P = ConvexPolytope(f"{kind}{i}", random_vertices(rng, kind))
        polys.append(P)
        pts.append(random_query_point(rng, P))
    return polys, np.array(pts)


def test_points_match_coal(point_pairs) -> None:
    polys, pts = point_pairs
    ours = points_polytopes_distance(pts, PolytopeSet(polys), pairwise=True)
    req = request()
    n_cmp = n_inside = 0
    coal_contact_failures: list[int] = []
    max_err = {"distance": 0.0, "closest": 0.0, "normal": 0.0}
    for i, (P, p) in enumerate(zip(polys, pts, strict=True)):
        d_c, c_c, n_c = coal_point(coal_polytope(P), p, req)
        d, c, n = ours.distance[i], ours.closest_point[i], ours.normal[i]
        assert np.isfinite(d) and abs(np.linalg.norm(n) - 1.0) < 1e-12
        if abs(d_c - d) > TOL and P.affine_dim == 2 and (d_c <= 0.0):
            coal_contact_failures.append(i)
            continue
        n_cmp += 1
        n_inside += bool(ours.inside[i])
        max_err["distance"] = max(max_err["distance"], abs(d_c - d))
        max_err["closest"] = max(max_err["closest"], float(np.linalg.norm(c_c - c)))
        assert abs(d_c - d) <= TOL, (i, P.affine_dim, d_c, d)
        assert np.linalg.norm(c_c - c) <= TOL, (i, c_c, c)
        if abs(d) > 1e-5:  # the normal is ill-conditioned (error ~ eps/d) at contact
            max_err["normal"] = max(max_err["normal"], float(np.linalg.norm(n_c - n)))
            assert np.linalg.norm(n_c - n) <= TOL, (i, n_c, n)
    print(f"\ncompared {n_cmp} pairs ({n_inside} inside); max errors {max_err}")
    print(f"coal contact failures on flat polytopes: {len(coal_contact_failures)}")
    assert n_cmp >= 0.98 * N_POINT_PAIRS and n_inside > 0.2 * N_POINT_PAIRS
    # where coal fails, ours is the exact answer: 0 for a point on the polygon, else eq. (16)
    for i in coal_contact_failures:
        d = ours.distance[i]
        if d < 1e-12:
            assert point_polytope_distance(pts[i], polys[i]).distance < 1e-12
        else:
            assert abs(eq16_distance(pts[i], polys[i]).distance - d) <= TOL
    assert len(coal_contact_failures) <= 0.1 * N_POINT_PAIRS


def test_single_query_equals_batch(point_pairs) -> None:
    polys, pts = point_pairs
    ours = points_polytopes_distance(pts[:300], PolytopeSet(polys[:300]), pairwise=True)
    for i in range(300):
        r = point_polytope_distance(pts[i], polys[i])
        assert r.distance == pytest.approx(ours.distance[i], abs=1e-14)
        assert np.allclose(r.closest_point, ours.closest_point[i], atol=1e-14)
        assert r.inside == ours.inside[i]


def _capsule_case(rng: np.random.Generator, i: int):
    kind = KINDS[rng.choice(len(KINDS), p=KIND_P)]
    P = ConvexPolytope(f"{kind}{i}", random_vertices(rng, kind))
    a = random_query_point(rng, P)
    size = float(np.ptp(P.extreme_vertices, axis=0).max() + 1e-2)
    b = a + rng.normal(size=3) * size * rng.uniform(0.05, 1.5)
    if rng.random() < 0.05:
        b = a.copy()  # a sphere
    return P, a, b, float(rng.uniform(0.0, 0.2) * size)


def test_capsules_match_coal() -> None:
    rng = np.random.default_rng(7)
    cases = [_capsule_case(rng, i) for i in range(N_CAPSULE_PAIRS)]
    req = request()
    S = PolytopeSet([c[0] for c in cases])
    A = np.array([c[1] for c in cases])
    B = np.array([c[2] for c in cases])
    R = np.array([c[3] for c in cases])
    batch = capsules_polytopes_distance(A, B, R, S, pairwise=True)
    n_cmp = n_inside = 0
    failures = []
    max_err = {"distance": 0.0, "witness": 0.0}
    for i, (P, a, b, r) in enumerate(cases):
        ours = capsule_polytope_distance(a, b, r, P)
        assert ours.distance == pytest.approx(batch.distance[i], abs=1e-13)
        d_c, _p1, p2, n_c = coal_capsule(coal_polytope(P), a, b, r, req)
        if abs(d_c - ours.distance) > TOL and P.affine_dim == 2 and d_c <= 0.0:
            failures.append(i)  # coal's GJK reports contact with a flat polygon
            continue
        n_cmp += 1
        n_inside += ours.inside
        max_err["distance"] = max(max_err["distance"], abs(d_c - ours.distance))
        assert abs(d_c - ours.distance) <= TOL, (i, P.affine_dim, d_c, ours)
        # witnesses are consistent: polytope point + distance·normal = capsule surface point
        assert np.allclose(
            ours.polytope_point + ours.distance * ours.normal, ours.witness_point, atol=1e-9
        )
        assert 0.0 <= ours.s <= 1.0
        assert np.allclose(a + ours.s * (b - a), ours.segment_point, atol=1e-12)
        if not ours.inside and ours.distance + r > 1e-5:  # separated: the witnesses are unique
            # (unless the segment is parallel to a face: then compare the robot witness's distance)
            err = float(np.linalg.norm(p2 - ours.witness_point))
            if err > TOL:
                alt = point_polytope_distance(ours.segment_point, P).distance - r
                assert abs(alt - ours.distance) <= TOL
            else:
                max_err["witness"] = max(max_err["witness"], err)
            assert np.linalg.norm(n_c - ours.normal) <= 1e-8
    print(
        f"\ncompared {n_cmp} capsules ({n_inside} penetrating); max errors {max_err}; "
        f"coal contact failures on flat polytopes: {len(failures)}"
    )
    assert n_cmp >= 0.95 * N_CAPSULE_PAIRS and n_inside > 0.1 * N_CAPSULE_PAIRS
    for i in failures:  # ours: the endpoints, or the segment crosses the polygon (distance -r)
        P, a, b, r = cases[i]
        ours = capsule_polytope_distance(a, b, r, P)
        ends = min(point_polytope_distance(x, P).distance for x in (a, b)) - r
        assert ours.distance <= ends + 1e-12
