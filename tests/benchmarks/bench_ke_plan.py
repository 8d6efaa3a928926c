"""ke-plan: the path layer's time per whole-path plan by QP solver, and the cycle layer's
latency while re-plans run beside it (issue 13).

    python tests/benchmarks/bench_ke_plan.py [--cycles N] [--drift M] [--solvers daqp ...]

1. Whole-path plan of Bridge-I from q0 at rest, one per horizon solver
   (planner/qp/horizon.py): wall time, SQP iterations, predicted ∫K, node task error.
2. Bridge-I with platform drift (re-plans from ~5 s on), `--cycles` cycles, for each re-plan
   mode (off, sync, thread, process): the wall time of every `planner.step` (median, p99, max)
   and the re-plans' solve times. The simulator is the same loop as `birm simulate` without a
   recorder. Times are whatever the (shared) machine gave; the p99 target is 1 ms (issue 13).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from planner.planners.base import CycleInput
from planner.planners.path_plan import PathPlanner, PathPlanSettings
from planner.planners.registry import make_planner
from planner.qp.horizon import HORIZON_SOLVERS
from planner.robot.frames import IDENTITY_POSE
from planner.sim.simulator import disturbance_for, servo_for
from planner.world.scenario import load_scenario


def bench_solvers(solvers: list[str]) -> list[dict[str, Any]]:
    sc = load_scenario("bridge-i")
    rows = []
    for name in solvers:
        planner = PathPlanner.from_scenario(sc, PathPlanSettings(qp_solver=name))
        t0 = time.perf_counter()
        plan = planner.plan(0.0, sc.q0, np.zeros(5), IDENTITY_POSE)
        rows.append(
            {
                "solver": name,
                "seconds": time.perf_counter() - t0,
                "iterations": plan.iterations,
                "converged": plan.converged,
                "kinetic_energy_integral": plan.kinetic_energy_integral,
                "task_error_max_m": plan.task_error_max_m,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def bench_latency(mode: str, cycles: int, drift_m: float) -> dict[str, Any]:
    sc = load_scenario("bridge-i")
    planner = make_planner("ke-plan", sc, replan=mode)
    servo = servo_for(sc, 0)
    drift = disturbance_for(sc, 0, drift_m)
    q, dq = sc.q0.copy(), np.zeros(5)
    planner.reset()
    steps = np.empty(cycles)
    for k in range(cycles):
        t = k * sc.dt
        x_ref, xdot_ref = sc.path.sample(t + sc.dt)
        inp = CycleInput(t, k, q, dq, x_ref, xdot_ref, drift.pose(t))
        t0 = time.perf_counter()
        rec = planner.step(inp)
        steps[k] = time.perf_counter() - t0
        q, dq = servo.step(q, dq, rec.dq_cmd)
    events = list(planner.source.events)  # type: ignore[attr-defined]
    planner.close()  # type: ignore[attr-defined]
    solve = np.array([e.solve_time_s for e in events if np.isfinite(e.solve_time_s)])
    out = {
        "mode": mode,
        "cycles": cycles,
        "step_median_us": 1e6 * float(np.median(steps)),
        "step_p99_us": 1e6 * float(np.percentile(steps, 99)),
        "step_max_ms": 1e3 * float(steps.max()),
        "replans": len(events),
        "accepted": sum(e.accepted for e in events),
        "replan_median_s": float(np.median(solve)) if solve.size else None,
        "replan_max_s": float(solve.max()) if solve.size else None,
    }
    print(json.dumps(out), flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=3000)
    ap.add_argument("--drift", type=float, default=0.1)
    ap.add_argument("--solvers", nargs="+", default=list(HORIZON_SOLVERS))
    ap.add_argument("--modes", nargs="+", default=["off", "sync", "thread", "process"])
    ap.add_argument("--json", default=None)
    ns = ap.parse_args(argv)
    result = {
        "solvers": bench_solvers(ns.solvers),
        "latency": [bench_latency(m, ns.cycles, ns.drift) for m in ns.modes],
    }
    if ns.json:
        Path(ns.json).write_text(json.dumps(result, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
