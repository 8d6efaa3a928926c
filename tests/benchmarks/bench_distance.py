"""Distance queries: ours vs coal on the same pairs, per query (median / p99), and batched.

Run:  python tests/benchmarks/bench_distance.py
coal objects are built once (as a controller would) and only the query is timed; coal's tolerances
are its defaults (1e-6) and, for the accuracy comparison, the tightened ones of the tests.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import coal
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from planner.geometry.polytope_distance import (
    ConvexPolytope,
    PolytopeSet,
    PrismPolytope,
    capsule_polytope_distance,
    capsules_polytopes_distance,
    point_polytope_distance,
)
from planner.robot.frames import pose_from_xy_yaw, pose_rotation_translation
from planner.safety.collision import CollisionAvoidance
from planner.world.scenario import load_scenario


def _coal_convex(P: ConvexPolytope) -> coal.ConvexBase:
    sv = coal.StdVec_Vec3s()
    for v in P.vertices:
        sv.append(np.asarray(v, dtype=float))
    return coal.ConvexBase.convexHull(sv, False, "")


def _rot_z_to(d: np.ndarray) -> np.ndarray:
    z = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _stats(ts: list[float]) -> tuple[float, float]:
    a = np.array(ts) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99))


def _bridge_like(rng: np.random.Generator) -> list[ConvexPolytope]:
    """Eight boxes/prisms of bridge-member size (deck, parapets, girders), 4–8 sided sections."""
    out = []
    for i in range(8):
        k = int(rng.integers(4, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        sec = np.column_stack([np.cos(ang), np.sin(ang)]) * rng.uniform(0.1, 0.6, 2)
        sec += rng.normal(size=2)
        out.append(PrismPolytope(f"m{i}", sec, -10.0, 10.0).polytope)
    return out


def main() -> None:
    rng = np.random.default_rng(0)
    polys = _bridge_like(rng)
    coal_polys = [_coal_convex(P) for P in polys]
    req = coal.DistanceRequest()  # coal defaults
    req_tight = coal.DistanceRequest()
    req_tight.gjk_tolerance = 1e-12  # 1e-14 gives false contacts (0) near prism facets
    req_tight.epa_tolerance = 1e-14
    req_tight.gjk_max_iterations = 1000
    req_tight.epa_max_iterations = 1000
    ident = coal.Transform3s()
    n = 2000
    pts = rng.normal(size=(n, 3)) * 1.2
    pts[:, 0] = rng.uniform(-9, 9, n)
    ends = pts + rng.normal(size=(n, 3)) * 0.3
    rad = 0.05
    which = rng.integers(0, len(polys), n)

    sphere = coal.Sphere(0.0)
    T = [coal.Transform3s() for _ in range(n)]
    for t, p in zip(T, pts, strict=True):
        t.setTranslation(p)
    caps = [coal.Capsule(rad, float(np.linalg.norm(b - a))) for a, b in zip(pts, ends, strict=True)]
    Tc = [coal.Transform3s(_rot_z_to(b - a), (a + b) / 2) for a, b in zip(pts, ends, strict=True)]

    rows = []
    # --- points, one query at a time
    ours_t, coal_t, err, err_def = [], [], 0.0, 0.0
    for i in range(n):
        P = polys[which[i]]
        t0 = time.perf_counter()
        r = point_polytope_distance(pts[i], P)
        t1 = time.perf_counter()
        res = coal.DistanceResult()
        d = coal.distance(coal_polys[which[i]], ident, sphere, T[i], req, res)
        t2 = time.perf_counter()
        ours_t.append(t1 - t0)
        coal_t.append(t2 - t1)
        res2 = coal.DistanceResult()
        d2 = coal.distance(coal_polys[which[i]], ident, sphere, T[i], req_tight, res2)
        err = max(err, abs(d2 - r.distance))
        err_def = max(err_def, abs(d - r.distance))
    rows.append(("point, single query", *_stats(ours_t), *_stats(coal_t), err))
    print(f"points: max |d - d_coal| with coal's default tolerances: {err_def:.2e}")

    # --- capsules, one query at a time
    ours_t, coal_t, err, err_def = [], [], 0.0, 0.0
    for i in range(n):
        P = polys[which[i]]
        t0 = time.perf_counter()
        r = capsule_polytope_distance(pts[i], ends[i], rad, P)
        t1 = time.perf_counter()
        res = coal.DistanceResult()
        d = coal.distance(coal_polys[which[i]], ident, caps[i], Tc[i], req, res)
        t2 = time.perf_counter()
        err_def = max(err_def, abs(d - r.distance))
        ours_t.append(t1 - t0)
        coal_t.append(t2 - t1)
        res2 = coal.DistanceResult()
        d2 = coal.distance(coal_polys[which[i]], ident, caps[i], Tc[i], req_tight, res2)
        err = max(err, abs(d2 - r.distance))
    rows.append(("capsule, single query", *_stats(ours_t), *_stats(coal_t), err))
    print(f"capsules: max |d - d_coal| with coal's default tolerances: {err_def:.2e}")

    # --- one planner cycle: 6 capsules x 8 polytopes, obstacles moved into the base frame first
    S = PolytopeSet(polys)
    q = 6
    ours_t, coal_t, move_t = [], [], []
    R = np.eye(3)
    for k in range(300):
        idx = rng.integers(0, n, q)
        yaw = 0.01 * np.sin(k)
        R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        p = np.array([0.0, 0.05 * np.sin(k), 0.0])
        t0 = time.perf_counter()
        Sk = S.transformed_features_only(R, p)
        t1 = time.perf_counter()
        capsules_polytopes_distance(pts[idx], ends[idx], np.full(q, rad), Sk)
        t2 = time.perf_counter()
        Tk = coal.Transform3s(R, p)
        for i in idx:
            for cp in coal_polys:
                res = coal.DistanceResult()
                coal.distance(cp, Tk, caps[i], Tc[i], req, res)
        t3 = time.perf_counter()
        move_t.append((t1 - t0) / (q * len(polys)))
        ours_t.append((t2 - t1) / (q * len(polys)))
        coal_t.append((t3 - t2) / (q * len(polys)))
    rows.append(("capsule, batched 6x8/cycle", *_stats(ours_t), *_stats(coal_t), float("nan")))
    print(
        f"moving 8 polytopes into the base frame: {np.median(move_t) * q * len(polys) * 1e6:.1f} µs"
    )

    rows.append(_planner_cycle(req, req_tight))

    print(
        f"{'case':30s} {'ours med':>9s} {'ours p99':>9s} {'coal med':>9s} {'coal p99':>9s}"
        f" {'ratio':>6s} {'max |d-d_coal|':>15s}"
    )
    for name, om, op, cm, cp_, e in rows:
        print(f"{name:30s} {om:8.1f}µ {op:8.1f}µ {cm:8.1f}µ {cp_:8.1f}µ {om / cm:6.1f} {e:15.2e}")
    print("µs per (geometry, polytope) query; ratio = ours median / coal median")


def _planner_cycle(
    req: coal.DistanceRequest, req_tight: coal.DistanceRequest
) -> tuple[str, float, float, float, float, float]:
    """What a `ke-*` cycle runs on bridge-i: every robot capsule against every member by the
    compiled path (planner/safety/collision_kernel.py: frames, distances, witness points *and* the
    damper
    rows), per pair, against coal's capsule/convex distance on the same pairs (geometry built
    once, one transform per capsule per cycle). Configurations from a uniform draw in the joint
    limits, kept when no capsule touches the bridge (the cycle's normal case)."""
    sc = load_scenario("bridge-i")
    model = sc.model()
    ca = CollisionAvoidance.from_scenario(sc, model)
    pose = pose_from_xy_yaw(0.0, 0.1, 0.01)
    R, p = pose_rotation_translation(pose)
    lim = model.limits(np.ones(model.n))
    rng = np.random.default_rng(1)
    hulls = [_coal_convex(ConvexPolytope(m.name, m.vertices)) for m in sc.bridge]
    Tw = coal.Transform3s(R.T, -(R.T @ p))  # the bridge in the base frame
    pairs = len(ca.shapes) * len(hulls)
    ours_t, coal_t, err = [], [], 0.0
    n_rows: list[int] = []
    while len(ours_t) < 500:
        q = rng.uniform(lim.q_min, lim.q_max)
        kin = model.kinematics(q)
        if ca._compiled_rows(model, q, pose) is None:
            continue  # a capsule meets the bridge: not a cycle a controller would run
        t0 = time.perf_counter()
        rows = ca.rows(model, kin, pose)
        t1 = time.perf_counter()
        n_rows.append(len(rows.h))
        A, B = ca.shape_segments(model)
        Tc = []
        geoms = []
        for i, s in enumerate(ca.shapes):
            u = B[i] - A[i]
            L = float(np.linalg.norm(u))
            geoms.append(coal.Capsule(s.radius, L) if L > 0 else coal.Sphere(s.radius))
            Tc.append(
                coal.Transform3s(_rot_z_to(u), 0.5 * (A[i] + B[i]))
                if L > 0
                else coal.Transform3s(np.eye(3), A[i])
            )
        t2 = time.perf_counter()
        for g, T in zip(geoms, Tc, strict=True):
            for h in hulls:
                res = coal.DistanceResult()
                coal.distance(g, T, h, Tw, req, res)
        t3 = time.perf_counter()
        ours_t.append((t1 - t0) / pairs)
        coal_t.append((t3 - t2) / pairs)
        assert ca.last is not None
        for i, (g, T) in enumerate(zip(geoms, Tc, strict=True)):
            for j, h in enumerate(hulls):
                res = coal.DistanceResult()
                d = coal.distance(g, T, h, Tw, req_tight, res)
                err = max(err, abs(d - float(ca.last.distance[i, j])))
    print(
        f"planner cycle on bridge-i: {len(ca.shapes)} capsules x {len(hulls)} members"
        f" = {pairs} pairs; rows per cycle {min(n_rows)}–{max(n_rows)} (mean"
        f" {sum(n_rows) / len(n_rows):.1f}: the pairs plus the feature rows within influence;"
        " ours per pair includes the features)"
    )
    return ("capsule-prism, planner cycle", *_stats(ours_t), *_stats(coal_t), err)


if __name__ == "__main__":
    main()
