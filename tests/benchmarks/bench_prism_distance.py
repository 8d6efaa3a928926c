"""All capsule × bridge-member pairs of one control cycle: planner.geometry.prism_distance (world
frame, 2-D
fast path) vs the general path (planner.geometry.polytope_distance, members moved into the base
frame) vs coal.

Run:  python tests/benchmarks/bench_prism_distance.py [--calls N]

Pairs: the BIRM's 4 collision shapes (URDF capsules and the platform sphere) against Bridge-I's
members (4 prisms), and against Bridge-I plus 4 extra prisms (8 members, the size the safety issue
plans for). Configurations: random joint positions within the limits and a random platform pose
(lateral drift, heading), the same for every method. Timed per call with time.perf_counter_ns;
"ours" includes the pose transform of the segments into the world and of the results back to the
base frame. coal: the prisms are built once as convex hulls (as a controller would), each cycle
sets the capsules' placements from the world segments and runs one GJK query per pair, with
coal's default tolerances and with the tightened ones of the tests. The machine is shared: the
load average is printed next to the numbers.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import coal
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from planner.geometry.polytope_distance import PolytopeSet, capsules_polytopes_distance
from planner.geometry.prism_distance import PrismSet
from planner.robot.frames import pose_from_xy_yaw, pose_rotation_translation
from planner.world.bridge import prism
from planner.world.scenario import load_scenario


def _rot_z_to(d: np.ndarray) -> np.ndarray:
    z = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _stats(ns: list[int]) -> tuple[float, float]:
    a = np.asarray(ns, dtype=float) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def _cases(n: int, seed: int = 0, penetrating: bool = False):
    """n configurations where no capsule axis meets a member (the operating case), or where at
    least one does (a collision: the penetration branch runs)."""
    sc = load_scenario("bridge-i")
    model = sc.model()
    shapes = model.collision_shapes
    rng = np.random.default_rng(seed)
    lo, hi = model.model.lowerPositionLimit, model.model.upperPositionLimit
    ps = PrismSet.from_members(list(sc.bridge) + _extra_members())
    out = []
    while len(out) < n:
        q = rng.uniform(lo, hi)
        pl = model.joint_placements(q)
        A = np.array([pl[s.joint_index][0] @ s.a + pl[s.joint_index][1] for s in shapes])
        B = np.array([pl[s.joint_index][0] @ s.b + pl[s.joint_index][1] for s in shapes])
        x, y, yaw = rng.normal(size=3) * [1.0, 0.3, 0.05]
        R, p = pose_rotation_translation(pose_from_xy_yaw(x, y, yaw))
        if ps.capsules_distance_base(A, B, 0.0, R, p).inside.any() == penetrating:
            out.append((A, B, R, p))
    return sc, np.array([s.radius for s in shapes]), out


def _extra_members():
    return [
        prism("pier_cap", [(0.5, -4.0), (1.5, -4.0), (1.5, -3.4), (0.5, -3.4)], 30.0),
        prism("bearing", [(1.6, -3.3), (2.0, -3.3), (2.0, -3.1), (1.6, -3.1)], 30.0),
        prism("drain", [(2.2, -1.2), (2.5, -1.35), (2.6, -1.0), (2.3, -0.9)], 30.0),
        prism("cross_beam", [(-1.5, -2.6), (-0.5, -2.6), (-0.5, -2.2), (-1.5, -2.2)], 30.0),
    ]


def _time(fn, cases, calls: int) -> list[int]:
    for c in cases[:50]:
        fn(*c)
    ts = []
    n = len(cases)
    for k in range(calls):
        c = cases[k % n]
        t0 = time.perf_counter_ns()
        fn(*c)
        ts.append(time.perf_counter_ns() - t0)
    return ts


def run(members, rad, cases, calls: int, label: str) -> None:
    ps = PrismSet.from_members(members)
    polys = PolytopeSet([p.polytope for p in ps.prisms])
    S, P = len(rad), len(members)

    def ours(A, B, R, p):
        return ps.capsules_distance_base(A, B, rad, R, p)

    def general(A, B, R, p):
        moved = polys.transformed_features_only(R.T, -(R.T @ p))
        return capsules_polytopes_distance(A, B, rad, moved)

    hulls = []
    for pr in ps.prisms:
        sv = coal.StdVec_Vec3s()
        for v in pr.polytope.vertices:
            sv.append(np.asarray(v, dtype=float))
        hulls.append(coal.ConvexBase.convexHull(sv, False, ""))
    ident = coal.Transform3s()
    res = coal.DistanceResult()

    def make_coal(req):
        def run_coal(A, B, R, p):
            Aw, Bw = A @ R.T + p, B @ R.T + p
            out = np.empty((S, P))
            for i in range(S):
                L = float(np.linalg.norm(Bw[i] - Aw[i]))
                if L == 0.0:
                    g = coal.Sphere(float(rad[i]))
                    T = coal.Transform3s()
                    T.setTranslation(Aw[i])
                else:
                    g = coal.Capsule(float(rad[i]), L)
                    T = coal.Transform3s(_rot_z_to(Bw[i] - Aw[i]), 0.5 * (Aw[i] + Bw[i]))
                for j, h in enumerate(hulls):
                    res.clear()
                    out[i, j] = coal.distance(h, ident, g, T, req, res)
            return out

        return run_coal

    req_def = coal.DistanceRequest()
    req_tight = coal.DistanceRequest()
    req_tight.gjk_tolerance = 1e-12
    req_tight.epa_tolerance = 1e-14
    req_tight.gjk_max_iterations = 1000
    req_tight.epa_max_iterations = 1000
    coal_def, coal_tight = make_coal(req_def), make_coal(req_tight)

    # accuracy on these pairs
    err_g = err_c = 0.0
    for c in cases:
        o = ours(*c).distance
        err_g = max(err_g, float(np.abs(o - general(*c).distance).max()))
        err_c = max(err_c, float(np.abs(o - coal_tight(*c)).max()))
    rows = {
        "ours (prism_distance, base frame in/out)": _time(ours, cases, calls),
        "general (planner.geometry.polytope_distance, moved polytopes)": _time(
            general, cases, calls // 4
        ),
        "coal GJK, default tolerances": _time(coal_def, cases, calls // 4),
        "coal GJK, tolerances of the tests": _time(coal_tight, cases, calls // 4),
    }
    print(f"\n{label}: {S} shapes × {P} members = {S * P} pairs per cycle")
    print(f"  max |ours − general| = {err_g:.1e} m, max |ours − coal (tight)| = {err_c:.1e} m")
    base = _stats(rows["ours (prism_distance, base frame in/out)"])[0]
    print(f"  {'method':46s} {'median µs':>10s} {'p99 µs':>9s} {'× ours':>8s}")
    for name, ts in rows.items():
        med, p99 = _stats(ts)
        print(f"  {name:46s} {med:10.1f} {p99:9.1f} {med / base:8.1f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=20000)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (shared machine)")
    sc, rad, cases = _cases(500)
    run(list(sc.bridge), rad, cases, args.calls, "Bridge-I, no axis penetrating")
    run(list(sc.bridge) + _extra_members(), rad, cases, args.calls, "Bridge-I + 4 prisms, ditto")
    _, _, hits = _cases(200, seed=1, penetrating=True)
    run(list(sc.bridge) + _extra_members(), rad, hits, args.calls // 4, "8 members, ≥ 1 axis in")
    print(f"\nload average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
