"""Open-loop replay of a recorded Bridge-I log through `ke-qp`: batched against cycle by cycle,
against pink's `solve_ik` and the direct daqp call on the same states, all in the same run.

Run:  python tests/benchmarks/bench_open_loop.py [--quick] [--cycles N] [--repeats R] [--json OUT]

Method. One closed-loop `ke-qp` simulation of `bridge-i` (its default platform drift) is recorded
to MCAP by the Recorder; its cycles are read back (`read_cycles`) as `birm replay --mode
open-loop` reads them. Contenders, each over every recorded state, run one after the other in
each repeat (so a burst of load on this shared machine hits all of them); best of the repeats:

* ``batched``: `open_loop_records(planner, states)` (planner/planners/open_loop.py): every cycle
  solved, its record made (one object: planner/planners/block_records.py) and dropped, no field
  read (a record's fields are built on the first read);
* ``batched, fields read``: the same, and one field of every record read, which builds all its
  fields (the views of the block's arrays, the names, the active set): what a consumer that uses
  every record (the recorder, a list kept for analysis) pays;
* ``cycle by cycle``: the same with `batched=False` (`planner.step` per cycle: `ke-qp`'s compiled
  cycle, planner/planners/ke_qp_compiled.py);
* ``general path``: cycle by cycle with `compiled_cycle=False` (`KineticEnergyPlanner`'s numpy /
  pinocchio cycle, what `step` was before the compiled cycle);
* ``pink solve_ik``: bench_planner.py's pink cycle (no collision rows) on the same states;
* ``daqp floor``: `daqp.solve` alone on the QPs `ke-qp` builds for those states, arguments
  prepared beforehand (bench_planner.py's floor);
* ``whole replay``: `replay_open_loop(log, "ke-qp", out)` batched and not: read the log, build
  the planner, solve, record the output MCAP (what a user waits for).

Times are per cycle, by the wall clock and by the process's CPU time ("per core": the code is
single-threaded, and on a shared machine the CPU time is the cost a core pays); the target
(≥ 100,000 cycles/s, issue 18) is read on the CPU time. The batched records are also compared
with the cycle-by-cycle ones (to 1e-12; solve times excepted) and with the general path's. The
latency of one cycle (median and p99, each cycle's best over the repeats) is timed for the
cycle-by-cycle contenders; a batched cycle has none of its own (blocks of 512).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_planner import daqp_problems, pink_cycle

from birm_logs.io.log_reader import read_cycles
from birm_logs.runs.recorded_runs import (
    record_simulation,
    recorded_states,
    replay_open_loop,
)
from planner.planners.cycle_record import CycleRecord
from planner.planners.open_loop import RecordedStates, open_loop_records
from planner.planners.registry import make_planner
from planner.world.scenario import Scenario, load_scenario

DEFAULT_CYCLES = 6000
QUICK_CYCLES = 1500
TARGET_CYCLES_PER_S = 100_000.0


def _time(fn: Callable[[], Any]) -> tuple[float, float]:
    """(wall s, CPU s) of one call."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def _drain(planner: Any, states: RecordedStates, batched: bool) -> Callable[[], None]:
    def run() -> None:
        for _ in open_loop_records(planner, states, batched=batched):
            pass

    return run


def _drain_fields(planner: Any, states: RecordedStates) -> Callable[[], None]:
    def run() -> None:
        for r in open_loop_records(planner, states, batched=True):
            r.dq_cmd  # noqa: B018  # builds every field of the record

    return run


def _latencies(planner: Any, states: RecordedStates) -> np.ndarray:
    """ns per cycle of a cycle-by-cycle open-loop run (from one record to the next)."""
    out = np.zeros(len(states), dtype=np.int64)
    clock = time.perf_counter_ns
    t0 = clock()
    for k, _ in enumerate(open_loop_records(planner, states, batched=False)):
        t1 = clock()
        out[k] = t1 - t0
        t0 = t1
    return out


def _pink(scenario: Scenario, states: RecordedStates) -> Callable[[], None]:
    inputs = [states.cycle(k) for k in range(len(states))]

    def run() -> None:
        step = pink_cycle(scenario)
        for inp in inputs:
            step(inp)

    return run


def _daqp(scenario: Scenario, states: RecordedStates) -> Callable[[], None]:
    import daqp

    probs = daqp_problems(scenario, [states.cycle(k) for k in range(len(states))], "rows")
    solve = daqp.solve
    opts = {"primal_tol": 1e-9, "eq_reduction": 1}  # as DaqpSolver passes them

    def run() -> None:
        for args in probs:
            solve(*args, **opts)

    return run


def max_difference(ref: Sequence[CycleRecord], got: Sequence[CycleRecord]) -> float:
    """Largest |difference| over the numeric fields (inf when anything else differs)."""
    if len(ref) != len(got):
        return float("inf")
    worst = 0.0
    for a, b in zip(ref, got, strict=True):
        for f in dataclasses.fields(CycleRecord):
            if f.name == "solve_time":
                continue
            va, vb = getattr(a, f.name), getattr(b, f.name)
            if isinstance(va, np.ndarray):
                if va.shape != vb.shape:
                    return float("inf")
                if va.size:
                    d = np.abs(va - vb)
                    same_inf = np.isinf(va) & (va == vb)
                    worst = max(worst, float(np.max(np.where(same_inf, 0.0, d))))
            elif isinstance(va, float):
                worst = max(worst, 0.0 if va == vb else abs(va - vb))
            elif va != vb:
                return float("inf")
    return worst


def run(cycles: int, repeats: int) -> dict[str, Any]:
    scenario = load_scenario("bridge-i")
    with tempfile.TemporaryDirectory(prefix="bench-open-loop-") as tmp:
        log = Path(tmp) / "bridge-i.ke-qp.mcap"
        t0 = time.perf_counter()
        record_simulation(scenario, "ke-qp", log, cycles=cycles)
        record_s = time.perf_counter() - t0
        states = recorded_states(read_cycles(log))
        n = len(states)
        planner_b = make_planner("ke-qp", scenario)
        planner_c = make_planner("ke-qp", scenario)
        planner_g = make_planner("ke-qp", scenario)
        planner_g.compiled_cycle = False  # type: ignore[attr-defined]
        ref = list(open_loop_records(planner_c, states, batched=False))
        got = list(open_loop_records(planner_b, states, batched=True))
        general = list(open_loop_records(planner_g, states, batched=False))
        diff = max_difference(ref, got)
        diff_general = max_difference(general, got)
        statuses = {s: sum(r.status == s for r in got) for s in sorted({r.status for r in got})}
        contenders: dict[str, Callable[[], Any]] = {
            "batched": _drain(planner_b, states, True),
            "batched, fields read": _drain_fields(planner_b, states),
            "cycle by cycle": _drain(planner_c, states, False),
            "general path, cycle by cycle": _drain(planner_g, states, False),
            "pink solve_ik (no rows)": _pink(scenario, states),
            "daqp floor (rows)": _daqp(scenario, states),
            "whole replay, batched": lambda: replay_open_loop(
                log, "ke-qp", Path(tmp) / "b.mcap", batched=True
            ),
            "whole replay, cycle by cycle": lambda: replay_open_loop(
                log, "ke-qp", Path(tmp) / "c.mcap", batched=False
            ),
        }
        for fn in contenders.values():  # warm-up: compiled code loaded, pink's first call
            fn()
        times: dict[str, list[tuple[float, float]]] = {k: [] for k in contenders}
        load = [os.getloadavg()[0]]
        latency: dict[str, list[np.ndarray]] = {"cycle by cycle": [], "general path": []}
        for _ in range(repeats):
            for name, fn in contenders.items():
                times[name].append(_time(fn))
            latency["cycle by cycle"].append(_latencies(planner_c, states))
            latency["general path"].append(_latencies(planner_g, states))
        load.append(os.getloadavg()[0])
    rows: list[dict[str, Any]] = []
    for name, ts in times.items():
        wall = min(t[0] for t in ts)
        cpu = min(t[1] for t in ts)
        rows.append(
            {
                "name": name,
                "wall_us": wall / n * 1e6,
                "cpu_us": cpu / n * 1e6,
                "cycles_per_s_wall": n / wall,
                "cycles_per_s_cpu": n / cpu if cpu > 0 else float("inf"),
            }
        )
    for name, samples in latency.items():
        best = np.stack(samples).min(axis=0) / 1e3
        row = by_name(rows, "general path, cycle by cycle" if name == "general path" else name)
        row["latency_median_us"] = float(np.median(best))
        row["latency_p99_us"] = float(np.percentile(best, 99))
    by = {r["name"]: r for r in rows}

    def ratio(num: str, den: str, goal: float | None = None) -> dict[str, Any]:
        value = by[num]["cpu_us"] / by[den]["cpu_us"]
        return {
            "name": f"open loop: {num} / {den} (CPU time per cycle)",
            "value": value,
            "baseline": f"{den} ({by[den]['cpu_us']:.3g} µs/cycle)",
            "goal": None if goal is None else f"<= {goal:g}",
            "met": None if goal is None else bool(value <= goal),
        }

    ratios = [
        ratio("batched", "cycle by cycle"),
        ratio("batched, fields read", "cycle by cycle"),
        ratio("batched", "general path, cycle by cycle"),
        ratio("cycle by cycle", "general path, cycle by cycle"),
        ratio("batched", "pink solve_ik (no rows)"),
        ratio("batched", "daqp floor (rows)"),
        ratio("cycle by cycle", "pink solve_ik (no rows)"),
        ratio("cycle by cycle", "daqp floor (rows)"),
        ratio("whole replay, batched", "whole replay, cycle by cycle"),
    ]
    targets = [
        {
            "name": "open loop ke-qp batched, µs/cycle (CPU) [issue 18: >= 100k cycles/s]",
            "value": by["batched"]["cpu_us"],
            "limit": 1e6 / TARGET_CYCLES_PER_S,
            "met": bool(by["batched"]["cpu_us"] <= 1e6 / TARGET_CYCLES_PER_S),
        },
        {
            "name": "open loop ke-qp batched, fields read, µs/cycle (CPU) [issue 18: >= 100k/s]",
            "value": by["batched, fields read"]["cpu_us"],
            "limit": 1e6 / TARGET_CYCLES_PER_S,
            "met": bool(by["batched, fields read"]["cpu_us"] <= 1e6 / TARGET_CYCLES_PER_S),
        },
        {
            "name": "open loop batched records == cycle by cycle (1e-12)",
            "value": bool(diff <= 1e-12),
            "limit": True,
            "met": bool(diff <= 1e-12),
        },
        {
            "name": "open loop batched records == general path (1e-10)",
            "value": bool(diff_general <= 1e-10),
            "limit": True,
            "met": bool(diff_general <= 1e-10),
        },
    ]
    return {
        "bench": "open_loop",
        "config": {
            "scenario": "bridge-i",
            "cycles": n,
            "repeats": repeats,
            "record_s": record_s,
            "load_average": load,
            "max_difference": diff,
            "max_difference_general": diff_general,
            "statuses": statuses,
        },
        "rows": rows,
        "ratios": ratios,
        "targets": targets,
    }


def by_name(rows: list[dict[str, Any]], name: str) -> dict[str, Any]:
    return next(r for r in rows if r["name"] == name)


def print_report(res: dict[str, Any]) -> None:
    cfg = res["config"]
    print(
        f"open-loop replay of a recorded bridge-i ke-qp log: {cfg['cycles']} cycles, best of "
        f"{cfg['repeats']}; load average {cfg['load_average'][0]:.2f} -> "
        f"{cfg['load_average'][1]:.2f} (2 cores shared)"
    )
    print(
        f"batched vs cycle by cycle: max |difference| {cfg['max_difference']:.3g}; "
        f"vs the general path {cfg['max_difference_general']:.3g}; statuses {cfg['statuses']}"
    )
    print()
    print(f"{'contender':32} {'µs/cycle':>10} {'cycles/s':>12} {'µs/cycle':>10} {'cycles/s':>12}")
    print(f"{'':32} {'(CPU)':>10} {'(CPU)':>12} {'(wall)':>10} {'(wall)':>12}")
    for r in res["rows"]:
        print(
            f"{r['name']:32} {r['cpu_us']:10.2f} {r['cycles_per_s_cpu']:12,.0f} "
            f"{r['wall_us']:10.2f} {r['cycles_per_s_wall']:12,.0f}"
        )
    for r in res["rows"]:
        if "latency_p99_us" in r:
            print(
                f"latency of one cycle, {r['name']}: median {r['latency_median_us']:.2f} µs, "
                f"p99 {r['latency_p99_us']:.2f} µs"
            )
    print()
    for q in res["ratios"]:
        print(f"{q['name']}: {q['value']:.3g}")


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_CYCLES} cycles")
    ap.add_argument("--cycles", type=int, default=None, help=f"default {DEFAULT_CYCLES}")
    ap.add_argument("--repeats", type=int, default=None, help="default 3 (quick: 2)")
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    args = ap.parse_args(argv)
    cycles = args.cycles or (QUICK_CYCLES if args.quick else DEFAULT_CYCLES)
    repeats = args.repeats or (2 if args.quick else 3)
    res = run(cycles, repeats)
    print_report(res)
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=1), encoding="utf-8")
    return res


if __name__ == "__main__":
    main()
