"""Benchmark of the collision part of a cycle (plain script, not a test):

1. distance queries per cycle (robot shapes × bridge members) and their cost: the planner's 2-D
   prism path (planner/safety/collision.py), planner.geometry.polytope_distance's 3-D polytope
   path, and coal's GJK on the
   same pairs (one coal.distance call per pair, geometry built once, transforms updated);
2. the damper rows on top of the distances (`CollisionAvoidance.rows`);
3. the full ke-alm cycle (model update + bounds + distances + rows + QP) on bridge-i with the
   collision rows, next to the same planner with rows removed and with no collision part at all.

    /tmp/venv/bin/python tests/benchmarks/bench_collision.py [--cycles 1500] [--repeat 2000]

Times are per call, median and p99, µs, on whatever this machine is doing at the time (the
numbers of a loaded machine are not the planner's).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner.planners.cycle_record import CycleRecord
from planner.planners.registry import make_planner
from planner.robot.frames import pose_from_xy_yaw, pose_rotation_translation
from planner.safety.collision import CollisionAvoidance
from planner.sim.simulator import simulate
from planner.world.scenario import load_scenario


def _stats(ts: list[float]) -> str:
    a = np.array(ts) * 1e6
    return f"median {np.median(a):8.1f} µs   p99 {np.percentile(a, 99):8.1f} µs"


def _time(fn, repeat: int) -> list[float]:  # type: ignore[no-untyped-def]
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def bench_distances(repeat: int) -> None:
    sc = load_scenario("bridge-i")
    model = sc.model()
    fast = CollisionAvoidance.from_scenario(sc, model)
    slow = CollisionAvoidance(
        model.collision_shapes,
        sc.bridge,
        sc.safety.d_s,
        sc.safety.delta,
        sc.safety.influence,
        sc.dt,
        method="polytope-3d",
    )
    kin = model.kinematics(sc.q0)
    pose = pose_from_xy_yaw(0.0, 0.12, 0.01)
    S, P = len(fast.shapes), len(fast.member_names)
    n_rows = len(fast.rows(model, kin, pose).h)
    print(
        f"bridge-i: {S} robot shapes × {P} members = {S * P} distance queries per cycle, plus"
        f" the features (end spheres, nearest edge) of the pairs within influence: {n_rows} rows"
        " at this pose"
    )
    print(f"  prism 2-D (planner)      {_stats(_time(lambda: fast.measure(model, pose), repeat))}")
    print(f"  polytope 3-D (distance)  {_stats(_time(lambda: slow.measure(model, pose), repeat))}")
    print(
        f"  rows (distances + J_p)   {_stats(_time(lambda: fast.rows(model, kin, pose), repeat))}"
    )
    try:
        import coal
    except ImportError:  # pragma: no cover
        print("  coal not installed")
        return
    from planner.geometry.polytope_distance import ConvexPolytope

    hulls = []
    for m in sc.bridge:
        sv = coal.StdVec_Vec3s()
        for v in ConvexPolytope(m.name, m.vertices).extreme_vertices:
            sv.append(np.asarray(v, dtype=float))
        hulls.append(coal.ConvexBase.convexHull(sv, False, ""))
    geoms = []
    for s in fast.shapes:
        L = float(np.linalg.norm(s.b - s.a))
        geoms.append(coal.Capsule(s.radius, L) if L > 0 else coal.Sphere(s.radius))
    req = coal.DistanceRequest()
    res = coal.DistanceResult()
    R, p = pose_rotation_translation(pose)
    Tb = coal.Transform3s(R.T, -(R.T @ p))  # the bridge in the base frame

    def coal_cycle() -> None:
        A, B = fast.shape_segments(model)
        for i, g in enumerate(geoms):
            u = B[i] - A[i]
            L = float(np.linalg.norm(u))
            if L > 0:
                z = u / L
                x = np.cross(z, [1.0, 0.0, 0.0])
                x /= np.linalg.norm(x)
                T = coal.Transform3s(np.column_stack([x, np.cross(z, x), z]), 0.5 * (A[i] + B[i]))
            else:
                T = coal.Transform3s(np.eye(3), A[i])
            for h in hulls:
                res.clear()
                coal.distance(g, T, h, Tb, req, res)

    print(f"  coal GJK, same pairs     {_stats(_time(coal_cycle, repeat))}")


class _TimingSink:
    def __init__(self) -> None:
        self.t_last = time.perf_counter()
        self.cycle: list[float] = []
        self.solve: list[float] = []
        self.status: dict[str, int] = {}

    def write(self, r: CycleRecord) -> None:
        now = time.perf_counter()
        self.cycle.append(now - self.t_last)
        self.t_last = now
        self.solve.append(r.solve_time)
        self.status[r.status] = self.status.get(r.status, 0) + 1


def bench_cycles(cycles: int) -> None:
    sc = load_scenario("bridge-i")
    print(f"\nke-alm on bridge-i, {cycles} cycles (drift 0.1 m), time per planner.step:")
    for label, settings in (("collision rows", {}), ("rows removed", {"collision": False})):
        planner = make_planner("ke-alm", sc, **settings)
        steps: list[float] = []
        step = planner.step

        def timed(inp, _step=step, _steps=steps):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            rec = _step(inp)
            _steps.append(time.perf_counter() - t0)
            return rec

        planner.step = timed  # type: ignore[method-assign]
        sink = _TimingSink()
        simulate(sc, planner, sink, cycles=cycles, seed=0, platform_drift_m=0.1)
        print(f"  {label:15s} cycle {_stats(steps)}   solve {_stats(sink.solve)}  {sink.status}")
    import planner.planners.builtin as builtin

    saved = builtin.scenario_constraints
    builtin.scenario_constraints = lambda _s, _m: []
    try:
        planner = make_planner("ke-alm", sc)
        steps = []
        step = planner.step

        def timed0(inp, _step=step):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            rec = _step(inp)
            steps.append(time.perf_counter() - t0)
            return rec

        planner.step = timed0  # type: ignore[method-assign]
        simulate(sc, planner, _TimingSink(), cycles=cycles, seed=0, platform_drift_m=0.1)
        print(f"  {'no collision':15s} cycle {_stats(steps)}")
    finally:
        builtin.scenario_constraints = saved


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=1500)
    ap.add_argument("--repeat", type=int, default=2000)
    ns = ap.parse_args()
    bench_distances(ns.repeat)
    bench_cycles(ns.cycles)


if __name__ == "__main__":
    main()
