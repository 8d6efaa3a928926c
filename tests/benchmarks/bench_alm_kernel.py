"""The PHR-ALM solve alone, compiled (planner/qp/solvers/alm_kernel.py, as ke-alm's compiled cycle
calls it) against the Python `ALMSolver` (the general path's), on the QPs of a recorded run.

Run:  python tests/benchmarks/bench_alm_kernel.py [--log sample_logs/bridge-i.ke-alm.mcap]
      [--repeats R] [--json OUT]

Method. QP (21) of every cycle of the log (M and J from the model at the recorded q; task
velocity, bounds and damper rows as logged), solved in order with the warm start of the run: the
Python solver's memory before each solve is kept, and the compiled one is timed from that same
memory. Per QP the best of the repeats (preemption filtered out), then median and p99 over the
QPs. The compiled figure is a call from Python (`alm_solve`'s dispatcher typing its arguments, a
few µs) and so an upper bound on the solve inside the compiled cycle (whose records' solve_time
shows it). The outer/inner iteration counts of the two are compared as they are timed.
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

from test_alm_kernel import _compiled, _recorded_qps

from planner.qp.solvers.alm import ALMSolver


def run(log: str, repeats: int) -> dict[str, Any]:
    qps = _recorded_qps(log)
    memories = []
    solver = ALMSolver()
    for qp in qps:  # the run's warm start: the memory before each solve
        memories.append((solver._shape, solver._y, solver._rho, solver._x))
        solver.solve(qp)
    py = np.full(len(qps), np.iinfo(np.int64).max)
    jit = np.full(len(qps), np.iinfo(np.int64).max)
    same = 0
    clock = time.perf_counter_ns
    _compiled(ALMSolver(), qps[0])  # compiled (or loaded from the cache) before timing
    for _ in range(repeats):
        for i, qp in enumerate(qps):
            solver._shape, solver._y, solver._rho, solver._x = memories[i]
            t0 = clock()
            _, outer, inner, _ = _compiled(solver, qp)
            t1 = clock()
            res = solver.solve(qp)
            t2 = clock()
            jit[i] = min(jit[i], t1 - t0)
            py[i] = min(py[i], t2 - t1)
            same += outer == res.iterations and inner == res.inner_iterations
    rows = []
    for name, ns in (("alm python (ALMSolver.solve)", py), ("alm compiled (alm_solve)", jit)):
        us = ns / 1e3
        rows.append(
            {
                "name": name,
                "median_us": float(np.median(us)),
                "p99_us": float(np.percentile(us, 99)),
                "qps": len(qps),
            }
        )
    ratio = rows[0]["median_us"] / rows[1]["median_us"]
    return {
        "bench": "alm_kernel",
        "config": {"log": log, "repeats": repeats, "same_counts": same / (repeats * len(qps))},
        "rows": rows,
        "ratios": [
            {
                "name": "alm python / alm compiled, per solve",
                "value": ratio,
                "baseline": "alm compiled",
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
        print(f"{r['name']:34s} median {r['median_us']:8.1f} µs  p99 {r['p99_us']:8.1f} µs")
    for r in res["ratios"]:
        print(f"{r['name']}: {r['value']:.1f}×")
    print(f"outer and inner iterations equal on {res['config']['same_counts']:.1%} of the solves")
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
