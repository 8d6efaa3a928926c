"""ke-plan: the path layer's time per whole-path plan by QP solver, and the cycle layer's
latency while re-plans run beside it (issue 13).

    python tests/benchmarks/bench_ke_plan.py [--cycles N] [--drift M] [--solvers daqp ...]

1. Whole-path plan of Bridge-I from q0 at rest, one per horizon solver
   (planner/qp/horizon.py): wall time, SQP iterations, predicted ∫K, node task error.
2. Bridge-I with platform drift (re-plans from ~5 s on), `--cycles` cycles, for each re-plan
   mode (off, sync, thread, process): the wall time of every `planner.step` (median, p99, max),
   the same over the cycles during which a re-plan was running in the background (`busy`), and
   the re-plans' solve times. The simulator is the same loop as `birm simulate` without a
   recorder; with `--realtime` each cycle starts on a 20 ms clock, as on a controller, so the
   background worker runs between cycles as it would there. The thread and process workers are
   started (and have made one plan) before the timed cycles; in the other modes one cycle is
   run before them (it loads the compiled code). The load average before and after
   each mode is printed: times are whatever the (shared) machine gave; the p99 target is 1 ms
   (issue 13). `cpu_*` is the cycle thread's own CPU time per step (time.thread_time): what
   the cycle computes, without the time it waited for a core or for the interpreter lock.
   With `--realtime`, `response_*` is from the cycle's clock tick to its command: the step plus
   how late the cycle started (the sleep's wake-up, and in `thread` mode the wait for the
   interpreter lock the worker holds, which the step's own time does not see).
   `--paths compiled general` runs each mode on the compiled cycle layer
   (planner/planners/ke_plan_compiled.py, the default) and on the general path it falls back
   to, one after the other (before/after at the same load).
   `--set KEY=VALUE` passes ke-plan settings (cycle_solver=alm: the paper's solver;
   replan_thread_switch_interval_s=0.005: CPython's default switch interval).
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


def _warm_worker(planner: Any, sc: Any) -> None:
    """Starts the thread/process worker and waits for one plan from it (a spawned process
    takes seconds to import and compile), then forgets it: the timed run starts afresh."""
    source = planner.source
    pose = IDENTITY_POSE.copy()
    pose[1] = 0.01
    x_ref, xdot_ref = sc.path.sample(sc.dt)
    planner.reset()
    planner.step(CycleInput(0.0, 0, sc.q0.copy(), np.zeros(5), x_ref, xdot_ref, pose))
    source.wait_for_pending(600.0)


def bench_latency(
    mode: str,
    cycles: int,
    drift_m: float,
    realtime: bool,
    settings: dict[str, Any] | None = None,
    path: str = "compiled",
) -> dict[str, Any]:
    sc = load_scenario("bridge-i")
    planner = make_planner("ke-plan", sc, replan=mode, **(settings or {}))
    planner.compiled_cycle = path == "compiled"  # type: ignore[attr-defined]
    if mode in ("thread", "process"):
        _warm_worker(planner, sc)
    else:  # the first cycle loads (or compiles) the compiled code: not a cycle to time
        x_ref, xdot_ref = sc.path.sample(sc.dt)
        planner.reset()
        planner.step(CycleInput(0.0, 0, sc.q0.copy(), np.zeros(5), x_ref, xdot_ref))
    servo = servo_for(sc, 0)
    drift = disturbance_for(sc, 0, drift_m)
    q, dq = sc.q0.copy(), np.zeros(5)
    planner.reset()
    steps = np.empty(cycles)
    cpu = np.empty(cycles)
    late = np.zeros(cycles)
    busy = np.zeros(cycles, dtype=bool)
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    for k in range(cycles):
        t = k * sc.dt
        x_ref, xdot_ref = sc.path.sample(t + sc.dt)  # the simulator's part, before the tick
        pose = drift.pose(t)
        if realtime:
            wait = start + t - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        inp = CycleInput(t, k, q, dq, x_ref, xdot_ref, pose)
        busy[k] = getattr(planner.source, "_pending", None) is not None
        c0, t0 = time.thread_time(), time.perf_counter()
        if realtime:
            late[k] = t0 - (start + t)
        rec = planner.step(inp)
        steps[k] = time.perf_counter() - t0
        cpu[k] = time.thread_time() - c0
        q, dq = servo.step(q, dq, rec.dq_cmd)
    events = list(planner.source.events)  # type: ignore[attr-defined]
    planner.close()  # type: ignore[attr-defined]
    solve = np.array([e.solve_time_s for e in events if np.isfinite(e.solve_time_s)])
    during = steps[busy]
    response = late + steps  # from the cycle's clock tick to its command
    out = {
        "mode": mode,
        "path": path,
        "settings": settings or {},
        "cycles": cycles,
        "realtime": realtime,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "step_median_us": 1e6 * float(np.median(steps)),
        "step_p99_us": 1e6 * float(np.percentile(steps, 99)),
        "step_max_ms": 1e3 * float(steps.max()),
        "cpu_median_us": 1e6 * float(np.median(cpu)),
        "cpu_p99_us": 1e6 * float(np.percentile(cpu, 99)),
        "busy_cycles": int(busy.sum()),
        "busy_median_us": 1e6 * float(np.median(during)) if during.size else None,
        "busy_p99_us": 1e6 * float(np.percentile(during, 99)) if during.size else None,
        "busy_max_ms": 1e3 * float(during.max()) if during.size else None,
        "response_median_us": 1e6 * float(np.median(response)),
        "response_p99_us": 1e6 * float(np.percentile(response, 99)),
        "busy_response_p99_us": (
            1e6 * float(np.percentile(response[busy], 99)) if during.size else None
        ),
        "replans": len(events),
        "accepted": sum(e.accepted for e in events),
        "replan_median_s": float(np.median(solve)) if solve.size else None,
        "replan_max_s": float(solve.max()) if solve.size else None,
    }
    print(json.dumps(out), flush=True)
    return out


def _setting(text: str) -> tuple[str, Any]:
    key, _, value = text.partition("=")
    try:
        return key, float(value)
    except ValueError:
        return key, value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=3000)
    ap.add_argument("--drift", type=float, default=0.1)
    ap.add_argument("--solvers", nargs="+", default=list(HORIZON_SOLVERS))
    ap.add_argument("--modes", nargs="+", default=["off", "sync", "thread", "process"])
    ap.add_argument(
        "--paths",
        nargs="+",
        default=["compiled"],
        choices=["compiled", "general"],
        help="the cycle layer's path: the compiled cycle (default) and/or the general one",
    )
    ap.add_argument("--json", default=None)
    ap.add_argument("--realtime", action="store_true", help="start each cycle on a 20 ms clock")
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="ke-plan settings, e.g. cycle_solver=alm replan_thread_switch_interval_s=0.005",
    )
    ns = ap.parse_args(argv)
    settings = dict(_setting(kv) for kv in ns.set)
    result = {
        "solvers": bench_solvers(ns.solvers),
        "latency": [
            bench_latency(m, ns.cycles, ns.drift, ns.realtime, settings, path)
            for m in ns.modes
            for path in ns.paths
        ],
    }
    if ns.json:
        Path(ns.json).write_text(json.dumps(result, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
