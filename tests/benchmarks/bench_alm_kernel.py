"""The PHR-ALM solve alone, compiled (planner/qp/solvers/alm_kernel.py, as ke-alm's compiled cycle
calls it) against the Python `ALMSolver` (the general path's), on the QPs of a recorded run.

Run:  python tests/benchmarks/bench_alm_kernel.py [--log sample_logs/bridge-i.ke-alm.mcap]
      [--repeats R] [--json OUT]

Method. QP (21) of every cycle of the log (M and J from the model at the recorded q; task
velocity, bounds and damper rows as logged), solved in order with the warm start of the run: the
Python solver's memory before each solve is kept, and the compiled one is timed from that same
memory. Per QP the best of the repeats (preemption filtered out), then median and p99 over the
QPs. The compiled solve is timed through numba's dispatcher (which types its 16 arguments) and
through the overload's entry point (what a caller that keeps it pays: unboxing the arguments);
both are calls from Python, so upper bounds on the solve inside the compiled cycle (whose
records' solve_time shows it). The outer/inner iteration counts are compared as they are timed.
"""

from __future__ import annotations

# ruff: noqa: E402
import argparse
import json
import os
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "solvers"))

from test_alm_kernel import _recorded_qps

from planner.qp.problem import VelocityQP
from planner.qp.solvers.alm import ALMSolver
from planner.qp.solvers.alm_kernel import alm_solve, settings_tuple


def _args(solver: ALMSolver, qp: VelocityQP) -> tuple[Any, ...]:
    """`alm_solve`'s arguments for qp from the solver's memory (as tests/solvers/
    test_alm_kernel.py builds them)."""
    n = qp.n
    k = qp.J.shape[0] + 2 * n + qp.A.shape[0]
    return (
        qp.H,
        qp.linear,
        qp.J,
        qp.xdot,
        qp.lower,
        qp.upper,
        qp.A,
        qp.b,
        settings_tuple(solver),
        np.zeros(0) if solver._y is None else solver._y,
        (-1, -1, -1) if solver._shape is None else solver._shape,
        float(solver._rho),
        np.zeros(0) if solver._x is None else solver._x,
        np.empty(n),
        np.empty(n),
        np.empty(k),
    )


def run(log: str, repeats: int) -> dict[str, Any]:
    qps = _recorded_qps(log)
    memories = []
    solver = ALMSolver()
    for qp in qps:  # the run's warm start: the memory before each solve
        memories.append((solver._shape, solver._y, solver._rho, solver._x))
        solver.solve(qp)
    args = []
    for i, qp in enumerate(qps):
        solver._shape, solver._y, solver._rho, solver._x = memories[i]
        args.append(_args(solver, qp))
    py, disp, entry_ns = (np.full(len(qps), np.iinfo(np.int64).max) for _ in range(3))
    same = 0
    clock = time.perf_counter_ns
    alm_solve(*args[0])  # compiled (or loaded from the cache) before timing
    dispatcher: Any = alm_solve
    overloads = getattr(dispatcher, "overloads", None)
    entry = alm_solve
    if overloads is not None:  # the overload itself, as the compiled cycle's caller keeps it
        entry = overloads[tuple(dispatcher.typeof_pyval(a) for a in args[0])].entry_point
    for _ in range(repeats):
        for i, qp in enumerate(qps):
            solver._shape, solver._y, solver._rho, solver._x = memories[i]
            a = args[i]
            t0 = clock()
            _, outer, inner, *_ = alm_solve(*a)
            t1 = clock()
            entry(*a)
            t2 = clock()
            res = solver.solve(qp)
            t3 = clock()
            disp[i] = min(disp[i], t1 - t0)
            entry_ns[i] = min(entry_ns[i], t2 - t1)
            py[i] = min(py[i], t3 - t2)
            same += outer == res.iterations and inner == res.inner_iterations
    rows = []
    for name, ns in (
        ("alm python (ALMSolver.solve)", py),
        ("alm compiled (alm_solve dispatcher)", disp),
        ("alm compiled (its overload's entry)", entry_ns),
    ):
        us = ns / 1e3
        rows.append(
            {
                "name": name,
                "median_us": float(np.median(us)),
                "p99_us": float(np.percentile(us, 99)),
                "qps": len(qps),
            }
        )
    ratio = rows[0]["median_us"] / rows[2]["median_us"]
    return {
        "bench": "alm_kernel",
        "config": {"log": log, "repeats": repeats, "same_counts": same / (repeats * len(qps))},
        "rows": rows,
        "ratios": [
            {
                "name": "alm python / alm compiled (entry), per solve",
                "value": ratio,
                "baseline": "alm compiled (its overload's entry)",
                "goal": None,
                "met": None,
            }
        ],
        "targets": [],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", default="bridge-i.ke-alm.mcap", help="a ke-alm log in sample_logs/")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    res = run(args.log, args.repeats)
    for r in res["rows"]:
        print(f"{r['name']:38s} median {r['median_us']:8.1f} µs  p99 {r['p99_us']:8.1f} µs")
    for r in res["ratios"]:
        print(f"{r['name']}: {r['value']:.1f}×")
    print(f"outer and inner iterations equal on {res['config']['same_counts']:.1%} of the solves")
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
