"""The whole closed loop (issue 18): what a user of `birm simulate` / closed-loop `birm replay`
waits for, per cycle, against pink's `solve_ik` and a direct daqp call measured in the same run.

Run:  python tests/benchmarks/bench_loop.py [--quick] [--cycles N] [--repeats R] [--json OUT]

Method. `planner.sim.simulator.simulate` on `bridge-i` (collision rows on), the whole loop:
reference sampling, platform pose, the planner's `step`, the sink, the servo. Each planner runs

* ``drop``  into a sink that keeps nothing (the loop without logging);
* ``log``   into the MCAP `Recorder` behind the CLI's `InterruptibleSink`, as `birm simulate` does.

A timing sink in front of the real one stamps `perf_counter_ns` after every `write`: the gap between
two stamps is one whole cycle (path → step → sink → servo), and the time inside the recorder's
`write` is its own cost in the loop. `ke-qp`'s and `ke-alm`'s compiled blocks reach the Recorder
whole (`Recorder.write_block`, no record per cycle): the timing sink stamps the block's end for all
its cycles and gives each cycle the block's time in the recorder over its cycles (the
"Recorder.write in the loop" figure is then that share; the dropping sink, which has no
`write_block`, still gets a record per cycle). Per cycle, the best of the repeats (preemption by
other jobs filtered out); the mean of that (what the targets and ratios take: `ke-qp` and `ke-alm`
run in compiled blocks of 256 cycles, and the gap before a block's first record holds the whole
block, so the median gap understates a cycle, and the p99 reaches a block only when blocks are ≥ 1 %
of the gaps), its median and p99, and the raw p99 of all samples; cycles/s is 1 / mean (one core),
`wall_cycles_per_s` in the JSON the wall rate of the best run, `cpu_us` the process CPU time per
cycle of the best run (the recorder's I/O thread included; preemption excluded, so it holds under
load where a 4 ms block is rarely left alone). `ke-qp cycle by cycle` and `ke-alm cycle by cycle`
are the loops before the blocks (one compiled cycle call per cycle from Python; their p99 is the
latency a controller calling the cycle sees), `ke-qp general path` and `ke-alm general path` the
numpy/pinocchio cycles. Closed-loop replay (`birm_logs.runs.recorded_runs.replay_closed_loop` of a
recorded `ke-qp` log) is stamped the same way (its `simulate` is handed the timing sink), and also
timed as a whole command the way the issue did: the marginal wall cost per cycle between a short and
a long log.

Baselines, interleaved with the loops in every repeat: pink's `solve_ik` on the same URDF and the
states of the recorded `ke-qp` run (bench_planner.pink_cycle), and `daqp.solve` alone on the QPs
`ke-qp` builds for those states (bench_planner.daqp_problems): the floor of a Python cycle.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_planner import (
    daqp_contender,
    pink_contender,
    ratio,
    recorded_inputs,
    target,
)

from birm_logs.io.recorder import Recorder
from birm_logs.runs.interrupts import InterruptibleSink
from birm_logs.runs.recorded_runs import record_simulation, replay_closed_loop
from planner.planners.cycle_block import CycleBlock
from planner.planners.cycle_record import CycleRecord, CycleSink
from planner.planners.registry import make_planner
from planner.sim.run_info import run_info_for
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario, load_scenario

GENERAL = "ke-qp general path"
"""`ke-qp` with `compiled_cycle=False`: the numpy/pinocchio cycle (what `step` was before the
compiled cycle, planner/planners/ke_qp_compiled.py), for a before/after in the same run."""
ALM_GENERAL = "ke-alm general path"
"""`ke-alm` with `compiled_cycle=False`: the numpy/pinocchio cycle and the Python PHR-ALM (what
`step` was before ke-alm's compiled cycle, planner/planners/ke_alm_compiled.py)."""
PER_CYCLE = "ke-qp cycle by cycle"
"""`ke-qp` with `simulate(compiled_blocks=False)`: its compiled cycle called once per cycle from
the Python loop (`simulate` before the compiled blocks, planner/sim/closed_loop_block.py)."""
ALM_PER_CYCLE = "ke-alm cycle by cycle"
"""`ke-alm` with `simulate(compiled_blocks=False)`: its compiled cycle called once per cycle from
Python (the loop before its blocks, planner/sim/closed_loop_block.py `KeAlmBlocks`)."""
PLANNERS = ("ke-qp", PER_CYCLE, GENERAL, "ke-alm", ALM_PER_CYCLE, ALM_GENERAL, "wpinv", "pnn")
_BASE_OF = {GENERAL: "ke-qp", PER_CYCLE: "ke-qp", ALM_GENERAL: "ke-alm", ALM_PER_CYCLE: "ke-alm"}
DEFAULT_CYCLES = 3000
QUICK_CYCLES = 300
LOOP_TARGET_US = 40.0
"""≤ 40 µs per cycle (≥ 25,000 cycles/s) for ke-qp with rows and logging (issue 18)."""
RECORDER_TARGET_US = 10.0


class _Drop:
    def write(self, record: CycleRecord) -> None:
        pass


class TimingSink:
    """Stamps the end of every cycle and the time spent in the wrapped sink's `write`."""

    def __init__(self, sink: CycleSink, n: int) -> None:
        self.sink = sink
        self.ends = np.zeros(n + 1, dtype=np.int64)
        self.inside = np.zeros(n, dtype=np.int64)
        self.k = 0

    def write(self, record: CycleRecord) -> None:
        clock = time.perf_counter_ns
        t0 = clock()
        self.sink.write(record)
        t1 = clock()
        k = self.k
        self.inside[k] = t1 - t0
        self.ends[k + 1] = t1
        self.k = k + 1

    def write_block(self, block: CycleBlock) -> None:
        """A block whole to a sink that takes one (the Recorder behind `InterruptibleSink`), else
        record by record through `write`. Whole, the block's cycles end together: the first
        one's gap holds the block, the others' are 0, and each cycle's time in the sink is the
        block's `write_block` time over its cycles."""
        inner = getattr(self.sink, "write_block", None)
        if inner is None:
            for record in block.records():
                self.write(record)
            return
        clock = time.perf_counter_ns
        t0 = clock()
        inner(block)
        t1 = clock()
        k, n = self.k, block.count
        self.inside[k : k + n] = (t1 - t0) // n
        self.ends[k + 1 : k + n + 1] = t1
        self.k = k + n


def loop_once(scenario: Scenario, name: str, n: int, log: bool, tmp: Path) -> dict[str, Any]:
    """One closed-loop run of `n` cycles; per-cycle ns (cycle, inside the sink) and wall s."""
    planner = make_planner(_BASE_OF.get(name, name), scenario, collision=True)
    if name in (GENERAL, ALM_GENERAL):
        planner.compiled_cycle = False  # type: ignore[attr-defined]
    blocks = name not in (PER_CYCLE, ALM_PER_CYCLE)
    simulate(scenario, planner, _Drop(), cycles=5)  # compiled paths loaded, caches warm
    if log:
        info = run_info_for(scenario, planner, {"seed": 0, "mode": "simulate"})
        rec = Recorder(tmp / f"{name}.mcap", info)
        inner: CycleSink = InterruptibleSink(rec)
    else:
        inner = _Drop()
    sink = TimingSink(inner, n)
    cpu = time.process_time()
    t0 = time.perf_counter_ns()
    sink.ends[0] = t0
    simulate(scenario, planner, sink, cycles=n, compiled_blocks=blocks)
    wall = (time.perf_counter_ns() - t0) / 1e9
    cpu = time.process_time() - cpu
    if log:
        rec.close()
    return {"cycle_ns": np.diff(sink.ends), "sink_ns": sink.inside, "wall_s": wall, "cpu_s": cpu}


def _stats(samples: Sequence[np.ndarray]) -> dict[str, float]:
    """Per cycle over the repeats, each cycle's best (preemption filtered out: the runs are
    deterministic, so a block starts at the same cycle in every repeat): its mean (with compiled
    blocks the gap before a block's first record holds the whole block, so the median gap is not a
    cycle's cost, the mean is), median and p99, and the raw p99 of all samples."""
    a = np.stack(samples)
    best = a.min(axis=0).astype(float) / 1e3
    raw = a.astype(float).ravel() / 1e3
    return {
        "mean_us": float(best.mean()),
        "median_us": float(np.median(best)),
        "p99_us": float(np.percentile(best, 99)),
        "raw_p99_us": float(np.percentile(raw, 99)),
    }


def baseline_once(make: Callable[[], Callable[[Any], Any]], items: Sequence[Any]) -> np.ndarray:
    fn = make()
    for it in items[:20]:
        fn(it)
    fn = make()
    out = np.zeros(len(items), dtype=np.int64)
    clock = time.perf_counter_ns
    for k, it in enumerate(items):
        t0 = clock()
        fn(it)
        out[k] = clock() - t0
    return out


def replay_once(log: Path, name: str, out: Path) -> dict[str, Any]:
    """`replay_closed_loop` of `log` with per-cycle stamps: the replay's own `simulate` call is
    handed a TimingSink in front of its Recorder (the module attribute is swapped for the call)."""
    import birm_logs.runs.recorded_runs as rr

    real = rr.simulate
    sinks: list[TimingSink] = []

    cpus: list[float] = []

    def timed(scenario: Scenario, planner: Any, sink: CycleSink, **kw: Any) -> Any:
        ts = TimingSink(sink, int(kw["cycles"]))
        sinks.append(ts)
        cpu = time.process_time()
        ts.ends[0] = time.perf_counter_ns()
        got = real(scenario, planner, ts, **kw)
        cpus.append(time.process_time() - cpu)
        return got

    rr.simulate = timed  # type: ignore[assignment]
    try:
        t0 = time.perf_counter()
        replay_closed_loop(log, name, out)
        wall = time.perf_counter() - t0
    finally:
        rr.simulate = real
    (ts,) = sinks
    return {
        "cycle_ns": np.diff(ts.ends[: ts.k + 1]),
        "sink_ns": ts.inside[: ts.k],
        "wall_s": wall,
        "cpu_s": cpus[0],
    }


def replay_marginal_us(logs: dict[int, Path], name: str, tmp: Path) -> float:
    """Wall µs per cycle of a whole `replay_closed_loop` (read, re-simulate, record) between a
    short and a long log, as a user would time it: its fixed setup cancels."""
    (short, a), (long, b) = sorted(logs.items())
    cost = {}
    for n, log in ((short, a), (long, b)):
        best = float("inf")
        for _ in range(2):
            t0 = time.perf_counter()
            replay_closed_loop(log, name, tmp / f"marginal-{name}-{n}.mcap")
            best = min(best, time.perf_counter() - t0)
        cost[n] = best
    return (cost[long] - cost[short]) / (long - short) * 1e6


def run(
    quick: bool = False,
    cycles: int | None = None,
    repeats: int | None = None,
    planners: Sequence[str] = PLANNERS,
    scenario_name: str = "bridge-i",
) -> dict[str, Any]:
    n = cycles if cycles is not None else (QUICK_CYCLES if quick else DEFAULT_CYCLES)
    reps = repeats if repeats is not None else (2 if quick else 3)
    scenario = load_scenario(scenario_name)
    inputs = recorded_inputs(scenario, n)
    pink = pink_contender(scenario, inputs)
    floor = daqp_contender(scenario, inputs, "rows")
    samples: dict[str, dict[str, list[np.ndarray]]] = {}
    walls: dict[str, list[float]] = {}
    cpus: dict[str, list[float]] = {}

    def add(key: str, r: dict[str, Any]) -> None:
        s = samples.setdefault(key, {"cycle": [], "sink": []})
        s["cycle"].append(r["cycle_ns"])
        s["sink"].append(r["sink_ns"])
        walls.setdefault(key, []).append(r["wall_s"])
        cpus.setdefault(key, []).append(r["cpu_s"])

    replay_key = "ke-qp closed-loop replay (log)"
    with tempfile.TemporaryDirectory(prefix="birm-bench-loop-") as d:
        tmp = Path(d)
        short = 50 if quick else 500
        logs = {k: tmp / f"src-{k}.mcap" for k in (short, short + n)}
        for k, path in logs.items():
            record_simulation(scenario, "ke-qp", path, cycles=k)
        for _ in range(reps):
            for name in planners:
                for log in (False, True):
                    r = loop_once(scenario, name, n, log, tmp)
                    add(f"{name} ({'log' if log else 'drop'})", r)
            if "ke-qp" in planners:
                add(replay_key, replay_once(logs[short + n], "ke-qp", tmp / "replay.mcap"))
            for c in (pink, floor):
                samples.setdefault(c.name, {"cycle": []})["cycle"].append(
                    baseline_once(c.make, c.items)
                )
        replay_us = replay_marginal_us(logs, "ke-qp", tmp) if "ke-qp" in planners else math.nan
    rows = []
    by: dict[str, dict[str, Any]] = {}
    for key, s in samples.items():
        r = {"name": key, **_stats(s["cycle"])}
        r["cycles_per_s"] = 1e6 / r["mean_us"]
        if key in walls:
            r["wall_cycles_per_s"] = n / min(walls[key])
            r["cpu_us"] = min(cpus[key]) / n * 1e6
        if s.get("sink") and "log" in key:
            r["recorder"] = _stats(s["sink"])
        rows.append(r)
        by[key] = r
    marginal = "ke-qp closed-loop replay, whole command (wall, marginal)"
    rows.append(
        {
            "name": marginal,
            "mean_us": replay_us,
            "median_us": replay_us,
            "cycles_per_s": 1e6 / replay_us,
        }
    )

    def med(key: str) -> float:
        """The per-cycle cost the ratios and targets take: the mean (see `_stats`)."""
        return float(by[key]["mean_us"]) if key in by else float("nan")

    p, f = med(pink.name), med(floor.name)
    ratios = []
    for name in planners:
        for mode in ("drop", "log"):
            key = f"{name} ({mode})"
            ratios.append(ratio(f"pink / {key} whole loop", p, med(key), "pink solve_ik"))
            ratios[-1]["goal"] = ">= 2" if key == "ke-qp (log)" else None
            ratios[-1]["met"] = bool(ratios[-1]["value"] >= 2) if key == "ke-qp (log)" else None
            ratios.append(ratio(f"{key} whole loop / daqp floor", med(key), f, "daqp floor"))
    ratios.append(
        ratio(
            "ke-alm (log) / ke-qp (log) whole loop",
            med("ke-alm (log)"),
            med("ke-qp (log)"),
            "ke-qp",
            2.5,
        )
    )
    if ALM_GENERAL in planners and "ke-alm" in planners:
        ratios.append(
            ratio(
                "ke-alm general path (log) / ke-alm (log) whole loop",
                med(f"{ALM_GENERAL} (log)"),
                med("ke-alm (log)"),
                "ke-alm (compiled blocks)",
            )
        )
    ratios.append(ratio(f"pink / {replay_key}", p, med(replay_key), "pink solve_ik"))
    ratios.append(ratio(f"{replay_key} / daqp floor", med(replay_key), f, "daqp floor"))
    ratios.append(ratio(f"pink / {marginal}", p, replay_us, "pink solve_ik"))
    if "ke-qp (log)" in by and pink.name in by:
        ratios.append(
            ratio(
                "pink / ke-qp (log) whole loop, p99",
                by[pink.name]["p99_us"],
                by["ke-qp (log)"]["p99_us"],
                "pink solve_ik p99",
            )
        )
    ratios = [q for q in ratios if np.isfinite(q["value"])]
    targets = [
        target("ke-qp (log) whole loop mean µs", med("ke-qp (log)"), LOOP_TARGET_US),
        target(f"{replay_key} mean µs", med(replay_key), LOOP_TARGET_US),
    ]
    if "ke-qp (log)" in by:
        targets.append(
            target(
                "Recorder.write in the loop median µs",
                by["ke-qp (log)"]["recorder"]["median_us"],
                RECORDER_TARGET_US,
            )
        )
    return {
        "bench": "loop",
        "config": {"scenario": scenario_name, "cycles": n, "repeats": reps, "dt": scenario.dt},
        "rows": rows,
        "ratios": ratios,
        "targets": [t for t in targets if np.isfinite(t["value"])],
    }


def print_report(res: dict[str, Any], out: Any = None) -> None:
    out = out or sys.stdout
    cfg = res["config"]
    print(
        f"whole closed loop, {cfg['cycles']} cycles on {cfg['scenario']}, best of "
        f"{cfg['repeats']} per cycle",
        file=out,
    )
    print(
        f"{'':58s} {'mean µs':>10s} {'median µs':>10s} {'p99 µs':>10s} {'raw p99':>10s}"
        f" {'cycles/s':>10s} {'CPU µs':>8s} {'recorder med/p99 µs':>20s}",
        file=out,
    )
    for r in res["rows"]:
        rate = f"{r['cycles_per_s']:10,.0f}"
        rec = r.get("recorder")
        rec_s = f"{rec['median_us']:9.2f}/{rec['p99_us']:<9.2f}" if rec else ""
        print(
            f"{r['name']:58s} {r['mean_us']:10.2f} {r['median_us']:10.2f}"
            f" {r.get('p99_us', float('nan')):10.2f} "
            f"{r.get('raw_p99_us', float('nan')):10.2f} {rate}"
            f" {r.get('cpu_us', float('nan')):8.2f} {rec_s:>20s}",
            file=out,
        )
    for q in res["ratios"]:
        print(f"  {q['name']}: {q['value']:.3g} (goal {q['goal'] or '-'})", file=out)
    for t in res["targets"]:
        status = "met" if t["met"] else "MISSED"
        print(f"  {t['name']}: {t['value']:.2f} (<= {t['limit']}) {status}", file=out)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_CYCLES} cycles")
    ap.add_argument("--cycles", type=int, default=None, help=f"default {DEFAULT_CYCLES}")
    ap.add_argument("--repeats", type=int, default=None, help="default 3 (quick: 2)")
    ap.add_argument("--planners", default=",".join(PLANNERS))
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    args = ap.parse_args(argv)
    res = run(args.quick, args.cycles, args.repeats, args.planners.split(","))
    print_report(res)
    if args.json:
        args.json.write_text(json.dumps(res, indent=1, default=str), encoding="utf-8")
    return res


if __name__ == "__main__":
    main()
