"""Per-solve time of the planner's QP solvers on BIRM-like QPs (n=5, m=3, 0…10 rows of A).

    python tests/benchmarks/bench_solvers.py [--qps 200] [--repeats 20] [--lbfgs-qps 30]

Two workloads:
* cold: independent random QPs, each solver reset before every solve (worst case, first cycle);
* warm: drifting sequences (consecutive control cycles), warm start from the previous cycle.
BLAS threads are set to 1 before numpy loads (see below). Timed with time.perf_counter_ns
around `solver.solve(qp)`; "daqp raw" is the bare `daqp.solve`
call on prebuilt arrays (the floor any Python wrapper pays). Ratios are against "daqp raw".
"""

from __future__ import annotations

# ruff: noqa: E402
import argparse
import os
import sys

# One BLAS thread: at n = 5 a threaded OpenBLAS only adds hand-offs, and on a loaded machine they
# cost milliseconds (measured: ALM cold median 14 ms with default threads vs 0.18 ms with one).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "solvers"))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import daqp
from solver_cases import drifting_sequence, random_feasible_qp

from planner.qp.problem import VelocityQP
from planner.qp.solvers import make_solver


def _daqp_args(qp: VelocityQP) -> tuple:
    n, m, p = qp.n, qp.J.shape[0], qp.A.shape[0]
    sense = np.zeros(n + m + p, dtype=np.intc)
    sense[n : n + m] = 5
    A = np.concatenate((qp.J, qp.A))
    bu = np.concatenate((qp.upper, qp.xdot, qp.b))
    bl = np.concatenate((qp.lower, qp.xdot, np.full(p, -1e30)))
    return (qp.H, qp.linear, A, bu, bl, sense)


def _stats(ns: list[int]) -> tuple[float, float]:
    a = np.asarray(ns) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def bench_cold(qps: list[VelocityQP], repeats: int, names: list[str]) -> dict[str, tuple]:
    out: dict[str, tuple] = {}
    times: list[int] = []
    its: list[int] = []
    for qp in qps:
        args = _daqp_args(qp)
        for _ in range(repeats):
            t0 = time.perf_counter_ns()
            _, _, _flag, info = daqp.solve(*args, primal_tol=1e-9, eq_reduction=1)
            times.append(time.perf_counter_ns() - t0)
        its.append(int(info["iterations"]))
    out["daqp raw"] = (*_stats(times), float(np.mean(its)), 0.0)
    for name in names:
        solver = make_solver(name)
        times, outer, inner = [], [], []
        for qp in qps:
            for _ in range(repeats):
                if hasattr(solver, "reset"):
                    solver.reset()
                t0 = time.perf_counter_ns()
                res = solver.solve(qp)
                times.append(time.perf_counter_ns() - t0)
            outer.append(res.iterations)
            inner.append(res.inner_iterations)
        out[name] = (*_stats(times), float(np.mean(outer)), float(np.mean(inner)))
    return out


def bench_warm(seqs: list[list[VelocityQP]], repeats: int, names: list[str]) -> dict[str, tuple]:
    out: dict[str, tuple] = {}
    times: list[int] = []
    for seq in seqs:
        for qp in seq:
            args = _daqp_args(qp)
            for _ in range(repeats):
                t0 = time.perf_counter_ns()
                daqp.solve(*args, primal_tol=1e-9, eq_reduction=1)
                times.append(time.perf_counter_ns() - t0)
    out["daqp raw"] = (*_stats(times), float("nan"), 0.0)
    for name in names:
        times, outer, inner = [], [], []
        for _ in range(repeats):
            for seq in seqs:
                solver = make_solver(name)
                prev = None
                for k, qp in enumerate(seq):
                    t0 = time.perf_counter_ns()
                    res = solver.solve(qp, warm_start=prev)
                    dt = time.perf_counter_ns() - t0
                    prev = res.dq
                    if k:  # the first cycle of a sequence is cold
                        times.append(dt)
                        outer.append(res.iterations)
                        inner.append(res.inner_iterations)
        out[name] = (*_stats(times), float(np.mean(outer)), float(np.mean(inner)))
    return out


def _print(title: str, rows: dict[str, tuple]) -> None:
    base = rows["daqp raw"][0]
    print(f"\n{title}")
    print(
        f"{'solver':12s} {'median µs':>10s} {'p99 µs':>9s} {'outer':>7s} {'inner':>7s} "
        f"{'×daqp':>7s}"
    )
    for name, (med, p99, outer, inner) in rows.items():
        print(f"{name:12s} {med:10.1f} {p99:9.1f} {outer:7.2f} {inner:7.2f} {med / base:7.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--qps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--lbfgs-qps", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ns = ap.parse_args()
    rng = np.random.default_rng(ns.seed)
    qps = [random_feasible_qp(rng, near_singular=False).qp for _ in range(ns.qps)]
    seqs = [drifting_sequence(rng, 50, drift=1e-3, p=int(rng.integers(0, 11))) for _ in range(4)]
    print(f"{ns.qps} cold QPs × {ns.repeats} repeats; 4 warm sequences of 50 cycles")
    cold = bench_cold(qps, ns.repeats, ["daqp", "alm"])
    cold.update(bench_cold(qps[: ns.lbfgs_qps], max(1, ns.repeats // 10), ["alm-lbfgs"]))
    _print("cold (solver reset before each solve)", cold)
    warm = bench_warm(seqs, max(1, ns.repeats // 4), ["daqp", "alm"])
    warm.update(bench_warm(seqs[:1], 1, ["alm-lbfgs"]))
    _print("warm (consecutive cycles, previous solution and multipliers)", warm)


if __name__ == "__main__":
    main()
