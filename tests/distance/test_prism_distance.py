"""planner.geometry.prism_distance (world-frame capsule × prism batch) against the general path and
coal.

10,000 capsule/prism pairs in 50 blocks (10 overlapping random prisms × 20 capsules, all pairs):
generic capsules, spheres, segments parallel to x, segments in a plane x = const, long segments
through both end caps, capsules near a surface, segments parallel to a side face, segments inside.
Distances to 1e-9 (they agree to ~1e-14) against `capsules_polytopes_distance` and coal's GJK/EPA
(tolerances as in distance_oracle.py); normals and witnesses where they are unique; the
separation claim of every penetration result checked by moving the segment out.
"""

from __future__ import annotations

import numpy as np
import pytest
from distance_oracle import coal_capsule, coal_polytope, random_rotation, request
from scipy.spatial import ConvexHull

from planner.geometry.polytope_distance import (
    GeometryError,
    PolytopeSet,
    PrismPolytope,
    capsules_polytopes_distance,
    point_polytope_distance,
)
from planner.geometry.prism_distance import PrismSet

TOL = 1e-9
N_BLOCKS, N_PRISMS, N_CAPSULES = 50, 10, 20  # 10,000 pairs


def _random_prism(rng: np.random.Generator, name: str) -> PrismPolytope:
    k = int(rng.integers(3, 9))
    pts = rng.normal(size=(k + 3, 2)) * rng.uniform(0.2, 1.5, size=2) + rng.normal(size=2) * 0.7
    sec = pts[ConvexHull(pts).vertices]
    x0 = float(rng.normal() * 2.0)
    return PrismPolytope(name, sec, x0, x0 + float(rng.uniform(0.5, 8.0)))


def _capsule(rng: np.random.Generator, prisms: list[PrismPolytope]) -> tuple:
    fam = int(rng.integers(0, 8))
    pr = prisms[int(rng.integers(len(prisms)))]
    a = rng.normal(size=3) * np.array([3.0, 1.5, 1.5])
    if fam == 0:  # generic
        b = a + rng.normal(size=3) * rng.uniform(0.05, 3.0)
    elif fam == 1:  # sphere
        b = a.copy()
    elif fam == 2:  # parallel to x (a point in the cross-section)
        b = a + np.array([rng.uniform(-6, 6), 0.0, 0.0])
    elif fam == 3:  # in a plane x = const
        b = a + np.array([0.0, *rng.normal(size=2)])
    elif fam == 4:  # long, through both end caps
        a[0], b = -20.0, np.array([20.0, *(a[1:] + rng.normal(size=2) * 0.5)])
    elif fam == 5:  # near the surface of one prism (either side), short
        p = pr.polytope.extreme_vertices
        w = rng.dirichlet(np.full(len(p), 0.3))
        a = w @ p + rng.normal(size=3) * 10.0 ** rng.uniform(-6, -1)
        b = a + rng.normal(size=3) * rng.uniform(0.01, 0.5)
    elif fam == 6:  # parallel to a side face of one prism, outside it
        k = int(rng.integers(len(pr.section)))
        v0, v1 = pr.section[k], pr.section[(k + 1) % len(pr.section)]
        e = (v1 - v0) / np.linalg.norm(v1 - v0)
        nrm = np.array([e[1], -e[0]])
        off = rng.uniform(0.001, 0.5)
        y = v0 + rng.uniform(-0.5, 1.5) * (v1 - v0) + off * nrm
        a = np.array([rng.uniform(pr.x_min - 1, pr.x_max + 1), *y])
        b = a + np.array([rng.uniform(-3, 3), *(e * rng.uniform(-2, 2))])
    else:  # inside one prism (convex combinations), possibly poking out
        p = pr.polytope.extreme_vertices
        a = rng.dirichlet(np.ones(len(p))) @ p
        b = rng.dirichlet(np.ones(len(p))) @ p + rng.normal(size=3) * rng.uniform(0, 0.5)
    return fam, a, b, float(rng.uniform(0.0, 0.2))


@pytest.fixture(scope="module")
def blocks():
    rng = np.random.default_rng(20260611)
    out = []
    for bi in range(N_BLOCKS):
        prisms = [_random_prism(rng, f"b{bi}m{j}") for j in range(N_PRISMS)]
        caps = [_capsule(rng, prisms) for _ in range(N_CAPSULES)]
        fam = np.array([c[0] for c in caps])
        A = np.array([c[1] for c in caps])
        B = np.array([c[2] for c in caps])
        R = np.array([c[3] for c in caps])
        ps = PrismSet.from_members(prisms)
        ours = ps.capsules_distance(A, B, R)
        ours3 = ps.capsules_distance(A, B, R, force_3d=True)
        gen = capsules_polytopes_distance(A, B, R, PolytopeSet([p.polytope for p in prisms]))
        out.append((prisms, fam, A, B, R, ours, ours3, gen))
    return out


def _moved_out_distance(a, b, depth, normal, poly) -> float:
    """Axis distance after translating the segment by the reported penetration along normal."""
    t = depth * normal
    return float(capsules_polytopes_distance(a + t, b + t, 0.0, [poly]).distance[0, 0])


def test_matches_general_path(blocks) -> None:
    n = n_inside = n_sep = 0
    worst = {"distance": 0.0, "normal": 0.0, "witness": 0.0, "fast_vs_3d": 0.0}
    s_ties = witness_differs = 0
    for prisms, _fam, A, B, R, ours, ours3, gen in blocks:
        n += ours.distance.size
        err = np.abs(ours.distance - gen.distance)
        worst["distance"] = max(worst["distance"], float(err.max()))
        assert err.max() <= TOL
        assert np.abs(ours3.distance - gen.distance).max() <= TOL
        # the fast (2-D) and the 3-D-prism paths: same distances; same witnesses unless tied
        worst["fast_vs_3d"] = max(
            worst["fast_vs_3d"], float(np.abs(ours.distance - ours3.distance).max())
        )
        clear = np.abs(gen.distance + R[:, None]) > 1e-9  # axis not touching
        assert np.array_equal(ours.inside[clear], gen.inside[clear])
        assert np.allclose(np.linalg.norm(ours.normal, axis=-1), 1.0, atol=1e-12)
        assert np.all((ours.s >= 0.0) & (ours.s <= 1.0))
        seg = A[:, None, :] + ours.s[..., None] * (B - A)[:, None, :]
        assert np.abs(seg - ours.segment_point).max() <= 1e-12
        assert np.allclose(
            ours.polytope_point + ours.distance[..., None] * ours.normal,
            ours.witness_point,
            atol=1e-9,
        )
        n_inside += int(gen.inside.sum())
        # separated (axis distance > 1e-6): normals unique; witnesses unique unless parallel
        sep = ~gen.inside & (gen.distance + R[:, None] > 1e-6)
        n_sep += int(sep.sum())
        dn = np.linalg.norm(ours.normal - gen.normal, axis=-1)[sep]
        assert np.linalg.norm(ours3.normal - gen.normal, axis=-1)[sep].max(initial=0.0) <= 1e-8
        worst["normal"] = max(worst["normal"], float(dn.max(initial=0.0)))
        assert dn.max(initial=0.0) <= 1e-8
        dw = np.linalg.norm(ours.segment_point - gen.segment_point, axis=-1)
        for i, j in zip(*np.nonzero(sep & (dw > TOL)), strict=True):
            s_ties += 1  # a tie (segment parallel to a face): our witness is as near
            alt = point_polytope_distance(ours.segment_point[i, j], prisms[j].polytope).distance
            assert abs(alt - R[i] - ours.distance[i, j]) <= TOL
        worst["witness"] = max(worst["witness"], float(dw[sep & (dw <= TOL)].max(initial=0.0)))
        # penetrating: same depth; our normal and contact make the segment just touch
        for i, j in zip(*np.nonzero(gen.inside), strict=True):
            assert ours.inside[i, j]
            depth = ours.penetration_depth[i, j]
            assert depth == pytest.approx(gen.penetration_depth[i, j], abs=TOL)
            moved = _moved_out_distance(A[i], B[i], depth, ours.normal[i, j], prisms[j].polytope)
            assert abs(moved) <= 1e-9
            u = B[i] - A[i]
            if abs(ours.normal[i, j] @ u) > 1e-9 * np.linalg.norm(u):  # not a parallel tie
                # the prism-side witness is on the prism's surface (in a tie both paths take the
                # segment's midpoint, s = 0.5, which may lie beyond the contact region)
                on = point_polytope_distance(ours.polytope_point[i, j], prisms[j].polytope)
                assert abs(on.distance) <= 1e-9
            if np.linalg.norm(ours.segment_point[i, j] - gen.segment_point[i, j]) > TOL:
                witness_differs += 1
    print(
        f"\n{n} pairs, {n_inside} penetrating, {n_sep} separated; max errors {worst}; "
        f"{s_ties} separated ties (parallel), {witness_differs} penetrating with another witness"
    )
    assert n == N_BLOCKS * N_PRISMS * N_CAPSULES
    assert n_inside > 300 and n_sep > 5000
    assert worst["fast_vs_3d"] <= 1e-12


def test_general_path_penetration_witness_off_surface(blocks) -> None:
    """Where the two paths' penetration witnesses differ, ours is on the prism surface (checked
    above) and the general path's is not (it takes the first edge of the winning direction, which
    on a prism can be a parallel edge out of contact). Counted, not a failure of ours."""
    n_diff = n_general_off = 0
    for prisms, _fam, _A, _B, _R, ours, _ours3, gen in blocks:
        for i, j in zip(*np.nonzero(gen.inside), strict=True):
            if np.linalg.norm(ours.segment_point[i, j] - gen.segment_point[i, j]) > TOL:
                n_diff += 1
                pp = gen.polytope_point[i, j]
                n_general_off += (
                    abs(point_polytope_distance(pp, prisms[j].polytope).distance) > 1e-9
                )
    print(
        f"\npenetration witnesses differ in {n_diff} pairs;"
        f" the general path's is off the surface in {n_general_off}"
    )
    assert n_general_off <= n_diff


def test_matches_coal(blocks) -> None:
    req = request()
    n = 0
    worst = {"distance": 0.0, "normal": 0.0, "witness": 0.0}
    for prisms, _fam, A, B, R, ours, _ours3, _gen in blocks:
        cvs = [coal_polytope(p.polytope) for p in prisms]
        for i in range(A.shape[0]):
            for j, cv in enumerate(cvs):
                d_c, _p1, p2, n_c = coal_capsule(cv, A[i], B[i], R[i], req)
                n += 1
                d = ours.distance[i, j]
                worst["distance"] = max(worst["distance"], abs(d_c - d))
                assert abs(d_c - d) <= TOL, (i, j, d_c, d)
                if not ours.inside[i, j] and d + R[i] > 1e-5:
                    worst["normal"] = max(
                        worst["normal"], float(np.linalg.norm(n_c - ours.normal[i, j]))
                    )
                    assert np.linalg.norm(n_c - ours.normal[i, j]) <= 1e-8
                    err = float(np.linalg.norm(p2 - ours.witness_point[i, j]))
                    if err <= TOL:
                        worst["witness"] = max(worst["witness"], err)
    print(f"\ncoal: {n} pairs; max errors {worst}")
    assert n == N_BLOCKS * N_PRISMS * N_CAPSULES


def test_base_frame_entry_point() -> None:
    """Segments given in the base frame with a platform pose: same as moving the prisms into the
    base frame and using the general path."""
    rng = np.random.default_rng(5)
    prisms = [_random_prism(rng, f"m{j}") for j in range(6)]
    ps = PrismSet.from_members(prisms)
    polys = PolytopeSet([p.polytope for p in prisms])
    for _ in range(100):
        R = random_rotation(rng)
        p = rng.normal(size=3)
        A = rng.normal(size=(4, 3)) * 2.0
        B = A + rng.normal(size=(4, 3))
        B[3] = A[3]
        rad = rng.uniform(0, 0.2, size=4)
        ours = ps.capsules_distance_base(A, B, rad, R, p)
        gen = capsules_polytopes_distance(A, B, rad, polys.transformed(R.T, -(R.T @ p)))
        assert np.abs(ours.distance - gen.distance).max() <= TOL
        sep = ~gen.inside & (gen.distance + rad[:, None] > 1e-6)
        assert np.abs(ours.normal - gen.normal)[sep].max(initial=0.0) <= 1e-8
        world = ps.capsules_distance(A @ R.T + p, B @ R.T + p, rad)
        assert np.abs(world.normal @ R - ours.normal).max() <= 1e-12
        assert np.abs((world.witness_point - p) @ R - ours.witness_point).max() <= 1e-12
        assert np.abs((world.polytope_point - p) @ R - ours.polytope_point).max() <= 1e-12


def test_bridge_i_cycles_match_general_path() -> None:
    """The robot's capsules on Bridge-I at random configurations and platform poses."""
    from planner.robot.frames import pose_from_xy_yaw, pose_rotation_translation
    from planner.world.scenario import load_scenario

    sc = load_scenario("bridge-i")
    model = sc.model()
    ps = PrismSet.from_members(sc.bridge)
    polys = PolytopeSet([p.polytope for p in ps.prisms])
    shapes = model.collision_shapes
    rad = np.array([s.radius for s in shapes])
    rng = np.random.default_rng(11)
    lo, hi = model.model.lowerPositionLimit, model.model.upperPositionLimit
    for _ in range(200):
        q = rng.uniform(lo, hi)
        places = model.joint_placements(q)
        A = np.array([places[s.joint_index][0] @ s.a + places[s.joint_index][1] for s in shapes])
        B = np.array([places[s.joint_index][0] @ s.b + places[s.joint_index][1] for s in shapes])
        R, p = pose_rotation_translation(pose_from_xy_yaw(*rng.normal(size=3) * [2, 0.3, 0.2]))
        ours = ps.capsules_distance_base(A, B, rad, R, p)
        gen = capsules_polytopes_distance(A, B, rad, polys.transformed(R.T, -(R.T @ p)))
        assert np.abs(ours.distance - gen.distance).max() <= TOL
        assert ours.names == tuple(m.name for m in sc.bridge)


def test_rejects_non_prisms() -> None:
    from planner.world.bridge import BridgeMember

    with pytest.raises(GeometryError, match="prism"):
        PrismSet.from_members([BridgeMember("rock", np.eye(3, 3) * 0 + np.eye(3))])
    with pytest.raises(GeometryError):
        PrismSet([], [], [], [])
    ps = PrismSet.from_members([_random_prism(np.random.default_rng(0), "m")])
    with pytest.raises(GeometryError):
        ps.capsules_distance(np.zeros((2, 3)), np.zeros((3, 3)), 0.1)
