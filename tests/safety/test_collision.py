"""Collision avoidance (section III.C): distances, the damper rows' sign and Jacobian, the
scenario checks, the record, and the platform drift seen as a moving bridge."""

from __future__ import annotations

import numpy as np
import pytest

from planner.errors import PlannerError, ScenarioError
from planner.geometry.polytope_distance import ConvexPolytope
from planner.robot.frames import IDENTITY_POSE, pose_from_xy_yaw, pose_rotation_translation
from planner.safety.collision import CollisionAvoidance, check_scenario_geometry
from planner.world.bridge import build_bridge
from planner.world.disturbance import make_disturbance
from planner.world.scenario import builtin_scenario_text, load_scenario, parse_scenario

SCENARIOS = ["bridge-i", "bridge-ii"]


def _random_q(sc, rng):  # type: ignore[no-untyped-def]
    lim = sc.limits
    q = rng.uniform(lim.q_min, lim.q_max)
    q[0] *= 0.2
    return q


def _pairs(ca: CollisionAvoidance, model, q, pose):  # type: ignore[no-untyped-def]
    model.kinematics(q)
    return ca.measure(model, pose)


@pytest.mark.parametrize("name", SCENARIOS)
def test_prism_path_equals_the_3d_polytope_distance(name: str) -> None:
    """The 2-D cross-section path (the paper's reduction) is exact: same distance, normal and
    witness as planner.geometry.polytope_distance's 3-D polytope path, penetration included, under
    drift."""
    sc = load_scenario(name)
    model = sc.model()
    fast = CollisionAvoidance(model.collision_shapes, sc.bridge, 0.05, 0.5, 0.5, sc.dt)
    slow = CollisionAvoidance(
        model.collision_shapes, sc.bridge, 0.05, 0.5, 0.5, sc.dt, method="polytope-3d"
    )
    rng = np.random.default_rng(3)
    inside = 0
    for _ in range(400):
        q = _random_q(sc, rng)
        pose = pose_from_xy_yaw(
            rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)
        )
        a, b = _pairs(fast, model, q, pose), _pairs(slow, model, q, pose)
        np.testing.assert_allclose(a.distance, b.distance, atol=1e-9)
        sep = b.distance > 1e-6
        inside += int((~sep).sum())
        np.testing.assert_allclose(a.normal[sep], b.normal[sep], atol=1e-9)
        np.testing.assert_allclose(a.robot_point[sep], b.robot_point[sep], atol=1e-9)
        np.testing.assert_allclose(a.obstacle_point[sep], b.obstacle_point[sep], atol=1e-9)
    assert inside > 50  # penetrating pairs were exercised too


def test_robot_bridge_distances_match_coal() -> None:
    """The same pairs through coal's GJK/EPA (the oracle): capsule vs convex polytope."""
    coal = pytest.importorskip("coal")
    sc = load_scenario("bridge-i")
    model = sc.model()
    ca = CollisionAvoidance(model.collision_shapes, sc.bridge, 0.05, 0.5, 0.5, sc.dt)
    rng = np.random.default_rng(5)
    req = coal.DistanceRequest()
    checked = 0
    for _ in range(40):
        q = _random_q(sc, rng)
        pairs = _pairs(ca, model, q, IDENTITY_POSE)
        A, B = ca.shape_segments(model)
        for i, s in enumerate(ca.shapes):
            for j, m in enumerate(sc.bridge):
                if pairs.distance[i, j] <= 1e-3:
                    continue  # coal's penetration depth is not exact for the oracle role
                u = B[i] - A[i]
                L = float(np.linalg.norm(u))
                if L > 0:
                    geom = coal.Capsule(s.radius, L)
                    z = u / L
                    x = np.cross(z, [1.0, 0.0, 0.0])
                    if np.linalg.norm(x) < 1e-6:
                        x = np.cross(z, [0.0, 1.0, 0.0])
                    x /= np.linalg.norm(x)
                    R = np.column_stack([x, np.cross(z, x), z])
                    T1 = coal.Transform3s(R, 0.5 * (A[i] + B[i]))
                else:
                    geom = coal.Sphere(s.radius)
                    T1 = coal.Transform3s(np.eye(3), A[i])
                verts = ConvexPolytope(m.name, m.vertices).extreme_vertices
                sv = coal.StdVec_Vec3s()
                for v in verts:
                    sv.append(np.asarray(v, dtype=float))
                hull = coal.ConvexBase.convexHull(sv, False, "")
                res = coal.DistanceResult()
                d = coal.distance(geom, T1, hull, coal.Transform3s(), req, res)
                assert d == pytest.approx(pairs.distance[i, j], abs=1e-6)
                checked += 1
    assert checked > 150


@pytest.mark.parametrize("name", SCENARIOS)
def test_damper_row_is_minus_the_distance_rate(name: str) -> None:
    """Sign and Jacobian of the rows by finite differences: for the robot's own motion,
    ḋ = nᵀ J_p q̇ = −G q̇ (so G q̇ ≤ h bounds the approach speed −ḋ by δ (d − d_s))."""
    sc = load_scenario(name)
    model = sc.model()
    ca = CollisionAvoidance(model.collision_shapes, sc.bridge, 0.05, 0.5, 100.0, sc.dt)
    rng = np.random.default_rng(11)
    eps = 1e-6
    checked = 0
    for _ in range(60):
        q = _random_q(sc, rng)
        dq = rng.normal(size=5) * 0.1
        pose = pose_from_xy_yaw(0.0, rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1))
        ca.reset()
        model.kinematics(q)
        rows = ca.rows(model, model.kinematics(q), pose)
        dp = _pairs(ca, model, q + eps * dq, pose).distance.ravel()
        dm = _pairs(ca, model, q - eps * dq, pose).distance.ravel()
        rate = (dp - dm) / (2 * eps)
        ok = np.abs(rows.distances) > 1e-3  # away from contact (the rate is smooth there)
        np.testing.assert_allclose(-(rows.G @ dq)[ok], rate[ok], atol=1e-5, rtol=1e-5)
        np.testing.assert_allclose(rows.h, ca.delta * (rows.distances - ca.d_s), atol=1e-12)
        checked += int(ok.sum())
    assert checked > 200


def test_moving_bridge_is_fed_forward_into_the_bound() -> None:
    """Under platform motion the row's bound loses nᵀ v_obs: the total distance rate along a
    moving pose and a joint motion equals −G q̇ + (h_static − h)."""
    sc = load_scenario("bridge-i")
    model = sc.model()
    ca = CollisionAvoidance(model.collision_shapes, sc.bridge, 0.05, 0.5, 100.0, sc.dt)
    rng = np.random.default_rng(2)
    dt = sc.dt
    for _ in range(20):
        q = _random_q(sc, rng)
        dq = rng.normal(size=5) * 0.05
        y0, psi0 = rng.uniform(-0.2, 0.2), rng.uniform(-0.05, 0.05)
        vy, wpsi = 0.05, 0.01  # m/s, rad/s
        ca.reset()
        kin = model.kinematics(q)
        ca.rows(model, kin, pose_from_xy_yaw(0.0, y0 - vy * dt, psi0 - wpsi * dt))
        rows = ca.rows(model, model.kinematics(q), pose_from_xy_yaw(0.0, y0, psi0))
        static = ca.delta * (rows.distances - ca.d_s)
        h_ff = static - rows.h  # = nᵀ v_obs
        # the distance one period ahead, with the bridge still moving and the joints moving
        ahead = _pairs(
            ca, model, q + dt * dq, pose_from_xy_yaw(0.0, y0 + vy * dt, psi0 + wpsi * dt)
        )
        rate = (ahead.distance.ravel() - rows.distances) / dt
        ok = np.abs(rows.distances) > 0.02
        np.testing.assert_allclose((-(rows.G @ dq) - h_ff)[ok], rate[ok], atol=2e-3)


def test_record_holds_every_pair_with_names_aligned_with_rows() -> None:
    sc = load_scenario("bridge-i")
    model = sc.model()
    ca = CollisionAvoidance.from_scenario(sc, model)
    rows = ca.rows(model, model.kinematics(sc.q0), IDENTITY_POSE)
    shapes = [s.name for s in model.collision_shapes]
    capsules = [s.name for s in model.collision_shapes if not np.array_equal(s.a, s.b)]
    features = [c + suffix for suffix in ("@a", "@b", "@edge") for c in capsules]
    n_pairs = len(shapes) * len(sc.bridge)
    # every pair first, in order, then the feature rows within influence
    assert rows.points[:n_pairs] == [s for s in shapes for _ in sc.bridge]
    assert rows.obstacles[:n_pairs] == [m.name for _ in shapes for m in sc.bridge]
    extra = rows.points[n_pairs:]
    assert extra and set(extra) <= set(features)
    assert np.all(rows.distances[n_pairs:] < ca.influence)
    k = len(rows.points)
    assert rows.G.shape == (k, 5) and rows.h.shape == (k,)
    assert len(rows.distances) == len(rows.obstacles) == k
    all_features = ca.measured_names
    assert set(all_features) == set(shapes) | set(features)
    assert set(rows.obstacles) == {m.name for m in sc.bridge}
    assert rows.min_clearance == pytest.approx(rows.distances.min())
    far = rows.distances >= ca.influence
    assert np.all(rows.G[far] == 0.0) and np.all(rows.h[far] > 0.0)  # never binds
    assert np.any(~far)
    assert ca.last is not None
    for i, (pt, ob) in enumerate(zip(rows.points, rows.obstacles, strict=True)):
        want = ca.last.distance[all_features.index(pt), ca.member_names.index(ob)]
        assert rows.distances[i] == want
    lean = CollisionAvoidance(
        model.collision_shapes,
        sc.bridge,
        0.05,
        0.5,
        0.5,
        sc.dt,
        record_all_pairs=False,
        feature_rows=True,
    )
    r2 = lean.rows(model, model.kinematics(sc.q0), IDENTITY_POSE)
    assert lean.last is not None
    assert len(r2.distances) == int((lean.last.distance < 0.5).sum())
    assert r2.min_clearance == rows.min_clearance


# ---------------------------------------------------------------------- scenario checks


def _edit(name: str, old: str, new: str) -> str:
    text = builtin_scenario_text(name)
    assert old in text, old
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    ("name", "old", "new", "key"),
    [
        ("bridge-i", "deck_thickness = 0.3", "deck_thickness = -0.3", "bridge.deck_thickness"),
        ("bridge-i", "depth = 2.0", "depth = 0.0", "bridge.girders[0].depth"),
        ("bridge-i", "y_max = -0.6", "y_max = -1.2", "bridge.girders[0].y_max"),
        ("bridge-i", 'type = "slab-on-girder"', 'type = "arch"', "bridge.type"),
        ("bridge-ii", "box_depth = 1.8", "box_depth = -1.8", "bridge.box_depth"),
        ("bridge-ii", "web_run = 0.5", "web_run = 1.6", "bridge.web_run"),
        (
            "bridge-ii",
            "cantilever_tip_thickness = 0.2",
            "cantilever_tip_thickness = 0.6",
            "bridge.cantilever_tip_thickness",
        ),
    ],
)
def test_bad_bridge_values_name_their_key(name: str, old: str, new: str, key: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_edit(name, old, new))
    assert err.value.key == key


@pytest.mark.parametrize(
    ("member", "key", "match"),
    [
        ("section = [[0, 0], [1, 1], [2, 2]]", "bridge.members[0].section", "degenerate"),
        (
            "section = [[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]]",
            "bridge.members[0].section",
            "not convex",
        ),
        (
            "vertices = [[0,0,0],[1,0,0],[0,1,0],[1,1,0],[0.5,0.5,0]]",
            "bridge.members[0].vertices",
            "coplanar",
        ),
        (
            "vertices = [[0,0,0],[1,0,0],[0,1,0],[0,0,1],[0.1,0.1,0.1]]",
            "bridge.members[0].vertices",
            "not a convex",
        ),
        (
            "section = [[0, 0], [1, 0], [1, 1]]\nvertices = [[0,0,0]]",
            "bridge.members[0]",
            "exactly one",
        ),
        ('section = "square"', "bridge.members[0].section", "numbers"),
    ],
)
def test_bad_explicit_members_name_their_key(member: str, key: str, match: str) -> None:
    text = builtin_scenario_text("bridge-i") + f'\n[[bridge.members]]\nname = "pier"\n{member}\n'
    with pytest.raises(ScenarioError, match=match) as err:
        parse_scenario(text)
    assert err.value.key == key


def test_explicit_members_build_and_duplicate_names_are_refused() -> None:
    members = build_bridge(
        {
            "type": "members",
            "length": 10.0,
            "members": [
                {"name": "pier", "section": [[3, -6], [4, -6], [4, -3], [3, -3]]},
                {
                    "name": "box",
                    "vertices": [[x, y, z] for x in (0, 1) for y in (5, 6) for z in (0, 1)],
                },
            ],
        }
    )
    assert [m.name for m in members] == ["pier", "box"]
    assert members[0].section is not None and members[1].section is None
    with pytest.raises(ScenarioError, match="used twice"):
        parse_scenario(
            builtin_scenario_text("bridge-i")
            + '\n[[bridge.members]]\nname = "deck"\nsection = [[9, 9], [10, 9], [10, 10]]\n'
        )


def test_path_through_or_near_a_solid_names_the_waypoint() -> None:
    inside = parse_scenario(
        _edit("bridge-i", "[0.0, 1.5185, -1.343],", "[0.0, -0.8, -2.0],")  # inside main_girder
    )
    with pytest.raises(ScenarioError, match="inside bridge member 'main_girder'") as err:
        check_scenario_geometry(inside)
    assert err.value.key == "path.waypoints[3]"
    near = parse_scenario(_edit("bridge-i", "[0.0, 1.5185, -1.343],", "[0.0, 1.5185, -1.0],"))
    with pytest.raises(ScenarioError, match="from bridge member 'deck'") as err:
        check_scenario_geometry(near)
    assert err.value.key == "path.waypoints[3]"


def test_planner_construction_runs_the_geometry_check() -> None:
    from planner.planners.registry import make_planner

    bad = parse_scenario(_edit("bridge-i", "[0.0, 1.5185, -1.343],", "[0.0, -0.8, -2.0],"))
    with pytest.raises(ScenarioError):
        make_planner("ke-qp", bad)


@pytest.mark.parametrize("name", SCENARIOS)
def test_builtin_scenarios_pass_the_geometry_check(name: str) -> None:
    check_scenario_geometry(load_scenario(name))


# ---------------------------------------------------------------------- drift


def test_drift_is_seeded_smooth_starts_at_rest_and_hits_its_magnitude() -> None:
    a = make_disturbance(4, 120.0, 0.3, 0.02, period_s=60.0)
    b = make_disturbance(4, 120.0, 0.3, 0.02, period_s=60.0)
    c = make_disturbance(5, 120.0, 0.3, 0.02, period_s=60.0)
    ts = np.linspace(0.0, 120.0, 2401)
    ya = np.array([a.lateral(t) for t in ts])
    assert np.array_equal(ya, [b.lateral(t) for t in ts])
    assert not np.allclose(ya, [c.lateral(t) for t in ts])
    assert ya[0] == 0.0 and np.max(np.abs(ya)) == pytest.approx(0.3, rel=1e-3)
    psi = np.array([a.heading(t) for t in ts])
    assert np.max(np.abs(psi)) == pytest.approx(0.02, rel=1e-3)
    assert np.allclose(a.pose(0.0), IDENTITY_POSE)
    acc = np.abs(np.diff(ya, 2)) / (ts[1] - ts[0]) ** 2
    assert acc.max() < 0.01  # a slowly wandering platform (m/s²)


def test_drift_second_derivative_is_exact() -> None:
    d = make_disturbance(7, 120.0, 0.3, 0.015, period_s=60.0)
    ts = np.linspace(0.0, 120.0, 120001)  # 1 ms: central differences to ~1e-7 m/s²
    for sig in (d.lateral, d.heading):
        y = np.array([sig(float(t)) for t in ts])
        value, acc = sig.derivatives(ts)
        np.testing.assert_allclose(value, y, rtol=0, atol=1e-15)
        fd = (y[2:] - 2 * y[1:-1] + y[:-2]) / (ts[1] - ts[0]) ** 2
        ramp_end = np.abs(ts[1:-1] - sig.ramp_s) < 2e-3  # the ramp's second derivative jumps
        np.testing.assert_allclose(
            fd[~ramp_end], acc[1:-1][~ramp_end], rtol=0, atol=1e-6 * sig.scale + 1e-9
        )


@pytest.mark.parametrize(("seed", "lateral_m"), [(13, 0.3), (5, 0.3), (16, 0.2), (0, 0.1)])
def test_bounded_drift_keeps_its_magnitude_and_stays_within_the_acceleration_bound(
    seed: int, lateral_m: float
) -> None:
    duration, bound = 124.0, 0.003
    free = make_disturbance(seed, duration, lateral_m, 0.05 * lateral_m, period_s=60.0)
    slow = make_disturbance(seed, duration, lateral_m, 0.05 * lateral_m, 0.0, 60.0, bound)
    ts = np.arange(0.0, duration + 1e-9, 0.02)
    y = np.array([slow.lateral(float(t)) for t in ts])
    psi = np.array([slow.heading(float(t)) for t in ts])
    assert y[0] == 0.0 and psi[0] == 0.0
    assert np.max(np.abs(y)) == pytest.approx(lateral_m, rel=1e-3)  # the user's magnitude
    assert np.max(np.abs(psi)) == pytest.approx(0.05 * lateral_m, rel=1e-3)
    # finite differences of the played signal, independent of DriftSignal.derivatives
    a_lat = np.abs(np.diff(y, 2)).max() / 0.02**2
    a_head = np.abs(np.diff(psi, 2)).max() / 0.02**2
    assert a_lat + 2.5 * a_head <= bound * (1 + 1e-3)
    if free.peak_accel_mps2(duration) > bound:  # a faster draw was played slower, not cut
        assert slow.lateral.periods[0] > free.lateral.periods[0]
        assert np.array_equal(slow.lateral.phases, free.lateral.phases)
    else:
        assert np.array_equal(slow.lateral.periods, free.lateral.periods)
        assert slow.lateral.scale == free.lateral.scale


def test_drift_bound_from_the_scenario_and_its_bad_values() -> None:
    sc = load_scenario("bridge-i")
    assert sc.drift.accel_max_mps2 == pytest.approx(0.003)
    text = _edit("bridge-i", "drift_accel_max_mps2 = 0.003", "drift_accel_max_mps2 = -1.0")
    with pytest.raises(ScenarioError, match=r"platform\.drift_accel_max_mps2"):
        parse_scenario(text)
    free = parse_scenario(_edit("bridge-i", "drift_accel_max_mps2 = 0.003", ""))
    assert free.drift.accel_max_mps2 is None
    with pytest.raises(PlannerError, match="accel_max_mps2 must be > 0"):
        make_disturbance(1, 100.0, 0.3, accel_max_mps2=0.0)
    # 0.3 m within 124 s needs ≥ 2 M / T² = 4e-5 m/s² however slowly it is played: refused, not
    # a wander that silently stops short of its magnitude
    with pytest.raises(PlannerError, match="too low"):
        make_disturbance(1, 124.0, 0.3, accel_max_mps2=1e-5)
    slow = make_disturbance(1, 124.0, 0.3, accel_max_mps2=3e-4)
    ts = np.arange(0.0, 124.0, 0.02)
    assert np.max(np.abs([slow.lateral(float(t)) for t in ts])) == pytest.approx(0.3, rel=1e-3)


# ---------------------------------------------------------------------- rows per feature


def _point_segment_2d(v, a, b):  # type: ignore[no-untyped-def]
    """Distance from 2-D points v (K, 2) to the segment a→b, by projection (the oracle)."""
    u = b - a
    uu = float(u @ u)
    s = np.clip(((v - a) @ u) / uu, 0.0, 1.0) if uu > 0 else np.zeros(len(v))
    return np.linalg.norm(v - (a + s[:, None] * u), axis=1)


def _point_polygon_2d(x, poly):  # type: ignore[no-untyped-def]
    """Distance from a 2-D point outside a convex polygon (K, 2) to it: its nearest edge."""
    return min(
        float(_point_segment_2d(x[None], poly[k], poly[(k + 1) % len(poly)])[0])
        for k in range(len(poly))
    )


@pytest.mark.parametrize("name", SCENARIOS)
def test_feature_rows_end_spheres_and_nearest_edge_hold_the_pair_distance(name: str) -> None:
    # Each capsule/member pair also gets rows at the capsule's end spheres and at the member's
    # edge (along x) nearest the capsule's axis. Their least is the pair's distance, and each is
    # the distance its definition says, by projections in the cross-section (the oracle).
    sc = load_scenario(name)
    model = sc.model()
    ca = CollisionAvoidance.from_scenario(sc, model)
    plain = CollisionAvoidance(
        model.collision_shapes,
        sc.bridge,
        sc.safety.d_s,
        sc.safety.delta,
        sc.safety.influence,
        sc.dt,
    )
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(600):
        q = _random_q(sc, rng)
        pose = pose_from_xy_yaw(0.0, rng.uniform(-0.3, 0.3), rng.uniform(-0.02, 0.02))
        full = _pairs(ca, model, q, pose)
        ref = _pairs(plain, model, q, pose)
        if np.any(ref.distance <= 0.0):
            continue  # penetration: every feature takes the full (signed) distance there
        A, B = plain.shape_segments(model)
        Rw, pw = pose_rotation_translation(pose)
        for i, s in enumerate(plain.shapes):
            if np.array_equal(s.a, s.b):
                continue
            ia, ib, ie = (full.shape_names.index(s.name + f) for f in ("@a", "@b", "@edge"))
            np.testing.assert_array_equal(full.distance[i], ref.distance[i])
            near = ref.distance[i] < ca.influence  # features of far pairs are not measured
            feats = full.distance[[ia, ib, ie]]  # (3, P)
            assert np.all(np.isinf(feats[:, ~near]))
            # near: the feature holding the pair's minimum is left out (and any tied with it at
            # the same point), the others kept
            assert np.all(np.isinf(feats[:, near]).sum(axis=0) >= 1)
            assert np.all(feats[:, near] >= ref.distance[i, near] - 1e-12)
            aw, bw = Rw @ A[i] + pw, Rw @ B[i] + pw
            for j, m in enumerate(sc.bridge):
                if m.section is None or min(aw[0], bw[0]) < m.x_min or max(aw[0], bw[0]) > m.x_max:
                    continue
                if not near[j]:
                    continue
                sec = np.asarray(m.section)
                want = [
                    _point_polygon_2d(aw[1:], sec) - s.radius,
                    _point_polygon_2d(bw[1:], sec) - s.radius,
                    _point_segment_2d(sec, aw[1:], bw[1:]).min() - s.radius,
                ]
                assert min(want) == pytest.approx(ref.distance[i, j], abs=1e-12)
                for row, w in zip((ia, ib, ie), want, strict=True):
                    if np.isinf(full.distance[row, j]):  # left out: the pair's own minimum
                        assert w == pytest.approx(ref.distance[i, j], abs=1e-12)
                    else:
                        assert full.distance[row, j] == pytest.approx(w, abs=1e-12)
                checked += 1
    assert checked > 500


def test_feature_rows_key_is_a_flag_named_on_error() -> None:
    sc = parse_scenario(_edit("bridge-ii", "feature_rows = true", "feature_rows = 1"))
    with pytest.raises(ScenarioError, match=r"safety\.feature_rows"):
        CollisionAvoidance.from_scenario(sc, sc.model())
    off = parse_scenario(_edit("bridge-ii", "feature_rows = true", "feature_rows = false"))
    ca = CollisionAvoidance.from_scenario(off, off.model())
    assert ca.measured_names == tuple(s.name for s in off.model().collision_shapes)
