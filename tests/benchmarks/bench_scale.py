"""Scale: time and peak memory of `birm compare` and `birm report` against log length.

Run:  python tests/benchmarks/bench_scale.py [--quick] [--sizes 10000,100000,1000000] [--json OUT]

The long logs are made without simulating a planner for hours: one short closed-loop run of
`ke-alm` on `bridge-i` (real records: real URDF, scenario, distances and rows) is tiled
forward/backward/forward... (so q stays continuous) with increasing t and index, and written
with `birm_logs.Recorder` exactly as a controller would. They are cached under
$TMPDIR/birm-bench-scale/ keyed by size and a hash of the recorder's sources (`--fresh` rebuilds).

Each measurement runs in a fresh `python` subprocess that imports birm_logs, reads its own
RSS, calls `birm_logs.analysis.metrics.compare_metrics(log)` or
`birm_logs.viz.report.write_report([log],
out)` once, and reports the call's wall time and `getrusage(RUSAGE_SELF).ru_maxrss` (the peak
of that process, imports included) as JSON. Growth ratio = (time per cycle at the largest size)
/ (time per cycle at the smallest): ~1 for linear. The issue's limit: a 1M-cycle log within 2 GB.
With `--trace-memory` the child also runs tracemalloc and prints the allocation sites that
hold the most memory at the traced peak.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

DEFAULT_SIZES = (10_000, 100_000, 1_000_000)
QUICK_SIZES = (2_000, 20_000)
MEMORY_LIMIT_MB = 2048.0
TILE_CYCLES = 1_000
TASKS = ("compare", "report")

_CHILD = r"""
import json, os, resource, sys, time, tracemalloc
task, log, out, trace = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4] == "1"
sys.path.insert(0, sys.argv[5])
def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
import birm_logs, birm_logs.analysis.metrics
if task == "report":
    from birm_logs.viz.report import write_report
base = rss_mb()
if trace:
    tracemalloc.start(12)
t0 = time.perf_counter()
if task == "compare":
    r = birm_logs.analysis.metrics.compare_metrics(log)
    n = int(r.get("cycles") or 0)
else:
    files = write_report([log], out)
    n = len(list(files or []))
dt = time.perf_counter() - t0
res = {"seconds": dt, "base_rss_mb": base,
       "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
       "result_size": n}
if trace:
    cur, peak = tracemalloc.get_traced_memory()
    snap = tracemalloc.take_snapshot()
    res["traced_peak_mb"] = peak / 2**20
    res["top_at_end"] = [str(s) for s in snap.statistics("traceback")[:8]]
print("BENCH_SCALE_JSON " + json.dumps(res))
"""


# ---------------------------------------------------------------------------- the logs
def _source_key() -> str:
    h = hashlib.sha256()
    for name in ("recorder.py", "_encode.py", "_mcap_writer.py", "well_known.py"):
        p = ROOT / "birm_logs" / name
        if p.exists():
            h.update(p.read_bytes())
    return h.hexdigest()[:12]


def cache_dir() -> Path:
    d = Path(os.environ.get("BIRM_BENCH_CACHE", Path(tempfile.gettempdir()) / "birm-bench-scale"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def base_run(tile: int = TILE_CYCLES, planner: str = "ke-alm") -> tuple[Any, list[Any]]:
    """(RunInfo, records) of a short real closed-loop run."""
    from planner.planners.cycle_record import ListSink
    from planner.planners.registry import make_planner
    from planner.sim.run_info import run_info_for
    from planner.sim.simulator import simulate
    from planner.world.scenario import load_scenario

    scenario = load_scenario("bridge-i")
    pl = make_planner(planner, scenario)
    info = run_info_for(scenario, pl, {"seed": 0, "mode": "simulate", "bench": "tiled"})
    sink = ListSink()
    simulate(scenario, pl, sink, cycles=tile)
    return info, sink.records


def tiled(records: Sequence[Any], n: int, dt: float) -> Iterator[Any]:
    """n records: the run played forward, backward, forward, ... with t = k Δt, index = k."""
    m = len(records)
    replace = dataclasses.replace
    for k in range(n):
        lap, i = divmod(k, m)
        rec = records[i if lap % 2 == 0 else m - 1 - i]
        yield replace(rec, t=k * dt, index=k)


def make_log(n: int, fresh: bool = False, tile: int = TILE_CYCLES) -> tuple[Path, float]:
    """A cached n-cycle log; returns (path, seconds spent writing it, 0 when cached)."""
    path = cache_dir() / f"tiled-{n}-{tile}-{_source_key()}.mcap"
    if path.exists() and not fresh:
        return path, 0.0
    from birm_logs import Recorder

    info, records = base_run(tile)
    tmp = path.with_suffix(".partial")
    t0 = time.perf_counter()
    with Recorder(tmp, info, flush_interval_s=float("inf")) as rec:
        for r in tiled(records, n, info.dt):
            rec.write(r)
    os.replace(tmp, path)
    return path, time.perf_counter() - t0


# ---------------------------------------------------------------------------- measuring
def run_child(
    task: str,
    log: Path,
    trace: bool = False,
    timeout: float = 3600.0,
) -> dict[str, Any]:
    out = Path(tempfile.mkdtemp(prefix=f"bench-scale-{task}-"))
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, task, str(log), str(out), "1" if trace else "0", str(ROOT)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    wall = time.perf_counter() - t0
    for line in proc.stdout.splitlines():
        if line.startswith("BENCH_SCALE_JSON "):
            res: dict[str, Any] = json.loads(line.split(" ", 1)[1])
            res["process_s"] = wall
            res["ok"] = True
            return res
    err = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    return {"ok": False, "error": err, "returncode": proc.returncode, "process_s": wall}


def run(
    quick: bool = False,
    sizes: Sequence[int] | None = None,
    tasks: Sequence[str] = TASKS,
    fresh: bool = False,
    trace_memory: bool = False,
) -> dict[str, Any]:
    """{'bench', 'config', 'rows', 'ratios', 'targets'}; rows: one per (task, size)."""
    sizes = sorted(sizes or (QUICK_SIZES if quick else DEFAULT_SIZES))
    logs: dict[int, dict[str, Any]] = {}
    for n in sizes:
        path, write_s = make_log(n, fresh)
        logs[n] = {"path": str(path), "write_s": write_s, "size_mb": path.stat().st_size / 2**20}
    rows: list[dict[str, Any]] = []
    for task in tasks:
        for n in sizes:
            r = run_child(task, Path(logs[n]["path"]), trace_memory)
            r.update(task=task, cycles=n, log_mb=logs[n]["size_mb"])
            if r["ok"]:
                r["us_per_cycle"] = r["seconds"] / n * 1e6
                r["name"] = f"{task} {n:,} cycles"
            else:
                r["name"] = f"{task} {n:,} cycles (failed)"
            rows.append(r)
    ratios: list[dict[str, Any]] = []
    targets: list[dict[str, Any]] = []
    lo, hi = min(sizes), max(sizes)
    for task in tasks:
        ok = {r["cycles"]: r for r in rows if r["task"] == task and r["ok"]}
        pairs = [(lo, hi)] + [(a, b) for a, b in itertools.pairwise(sizes) if (a, b) != (lo, hi)]
        for a, b in pairs:
            if a in ok and b in ok and b > a:
                g = ok[b]["us_per_cycle"] / ok[a]["us_per_cycle"]
                ratios.append(
                    {
                        "name": f"{task}: time/cycle {b:,} vs {a:,}",
                        "value": g,
                        "baseline": f"{task} at {a:,} cycles",
                        "goal": "~1 (linear; <= 1.5)",
                        "met": bool(g <= 1.5),
                    }
                )
        if lo in ok and hi in ok and hi > lo:
            m = ok[hi]["peak_rss_mb"] - ok[hi]["base_rss_mb"]
            m_lo = ok[lo]["peak_rss_mb"] - ok[lo]["base_rss_mb"]
            ratios.append(
                {
                    "name": f"{task}: memory above imports {hi:,} vs {lo:,}",
                    "value": m / m_lo if m_lo > 0 else float("nan"),
                    "baseline": f"{task} at {lo:,} cycles",
                    "goal": None,
                    "met": None,
                }
            )
        if hi in ok:
            targets.append(
                {
                    "name": f"{task} {hi:,} cycles peak RSS MB",
                    "value": ok[hi]["peak_rss_mb"],
                    "limit": MEMORY_LIMIT_MB,
                    "met": bool(ok[hi]["peak_rss_mb"] <= MEMORY_LIMIT_MB),
                }
            )
    return {
        "bench": "scale",
        "config": {"sizes": sizes, "tile_cycles": TILE_CYCLES, "logs": logs},
        "rows": rows,
        "ratios": ratios,
        "targets": targets,
    }


def print_report(res: dict[str, Any], out: Any = None) -> None:
    out = out or sys.stdout
    print("scale: compare / report on tiled real logs, each in a fresh process", file=out)
    for n, lg in res["config"]["logs"].items():
        made = f"written in {lg['write_s']:.1f} s" if lg["write_s"] else "cached"
        print(f"  log {int(n):>9,} cycles: {lg['size_mb']:8.1f} MB ({made})", file=out)
    print(
        f"  {'task':28s} {'seconds':>9s} {'µs/cycle':>9s} {'peak MB':>9s} {'imports MB':>10s}",
        file=out,
    )
    for r in res["rows"]:
        if not r["ok"]:
            print(f"  {r['name']:28s} failed: {r['error']}", file=out)
            continue
        print(
            f"  {r['name']:28s} {r['seconds']:9.2f} {r['us_per_cycle']:9.2f} "
            f"{r['peak_rss_mb']:9.0f} {r['base_rss_mb']:10.0f}",
            file=out,
        )
        for line in r.get("top_at_end", []):
            print(f"      {line}", file=out)
    for q in res["ratios"]:
        met = "" if q["met"] is None else ("  met" if q["met"] else "  MISSED")
        print(f"  {q['name']:44s} {q['value']:7.2f}{met}", file=out)
    for t in res["targets"]:
        print(
            f"  {t['name']:44s} {t['value']:7.0f} <= {t['limit']:.0f}  "
            f"{'met' if t['met'] else 'MISSED'}",
            file=out,
        )


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"sizes {QUICK_SIZES}")
    ap.add_argument("--sizes", default=None, help="comma-separated cycle counts")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--fresh", action="store_true", help="rebuild the cached logs")
    ap.add_argument("--trace-memory", action="store_true", help="tracemalloc in the children")
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")] if args.sizes else None
    res = run(args.quick, sizes, args.tasks.split(","), args.fresh, args.trace_memory)
    print_report(res)
    if args.json:
        args.json.write_text(json.dumps(res, indent=1, default=str), encoding="utf-8")
    return res


if __name__ == "__main__":
    main()
