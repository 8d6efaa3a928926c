"""Fleet replay throughput: serial, local processes, and a Dask cluster on loopback.

    python tests/benchmarks/bench_fleet.py [--quick] [--logs N] [--cycles N] [--json PATH]

Makes N simulated Bridge-I logs, then replays every one (closed loop, planner ke-qp) through
`birm_logs.runs.fleet.run_replays` on each backend and prints cycles/s and the ratio to the serial
run. Backends: serial (in this process, ``workers=1``); a local process pool of 1 worker (the
pool's own overhead) and of 2 workers (``workers=2``); a Dask cluster of a scheduler and 1 or 2
workers started as subprocesses on 127.0.0.1. Times are wall clock from submit to the last
output on disk, pool/cluster start-up excluded for Dask (a cluster outlives one command) and
included for the local pool (a pool lives for one command). Every output is checked against
the serial one (decoded cycles, measured solve_time aside). The machine's load average is
printed: on a shared machine the ratios are only as good as the free cores.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # as the CLI does (cli/__init__.py), before numpy loads

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "fleet"))  # fleet_cluster: the test suite's Dask launcher

from fleet_cluster import DaskCluster, make_logs  # noqa: E402

from birm_logs.runs import fleet, task_executor  # noqa: E402
from birm_logs.runs.fleet import plan_replays, run_replays  # noqa: E402
from birm_logs.runs.log_diff import cycle_differences  # noqa: E402

PLANNER = "ke-qp"


def _time(label: str, fn: Any, cycles: int) -> dict[str, Any]:
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    results = fn()
    seconds = time.perf_counter() - t0
    return {
        "backend": label,
        "seconds": seconds,
        "cycles_per_s": cycles / seconds,
        "task_seconds_mean": sum(r.seconds for r in results) / len(results),
        "task_cpu_seconds_mean": sum(r.cpu_seconds for r in results) / len(results),
        "workers_used": len({r.worker for r in results}),
        "load_before": load0,
        "results": results,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="4 logs of 300 cycles")
    ap.add_argument("--logs", type=int, default=None, help="number of logs (default 8)")
    ap.add_argument(
        "--cycles",
        type=int,
        default=None,
        help="cycles per log (default 6200, one whole Bridge-I run: since the cycle is compiled a"
        " 1000-cycle replay takes ~0.15 s, less than a worker's start-up)",
    )
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask cluster")
    ap.add_argument("--json", type=Path, default=None, help="write rows and ratios here")
    args = ap.parse_args(argv)
    n_logs = args.logs or (4 if args.quick else 8)
    n_cycles = args.cycles or (300 if args.quick else 6200)

    with tempfile.TemporaryDirectory(prefix="bench-fleet-") as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        logs = make_logs(
            root / "logs", [("bridge-i", "ke-alm", s) for s in range(n_logs)], cycles=n_cycles
        )
        print(f"made {n_logs} logs of {n_cycles} cycles in {time.perf_counter() - t0:.1f} s")
        total = n_logs * n_cycles

        def tasks(name: str) -> list[fleet.ReplayTask]:
            return plan_replays(logs, [PLANNER], root / name)

        rows = [
            _time("serial (1 worker, in-process)", lambda: run_replays(tasks("serial")), total),
            _time(
                "local pool, 1 process",
                lambda: _pool(tasks("pool1"), 1),
                total,
            ),
            _time(
                "local pool, 2 processes (--workers 2)",
                lambda: run_replays(tasks("pool2"), workers=2),
                total,
            ),
        ]
        if not args.no_dask:
            for n in (1, 2):
                with DaskCluster(root / f"cluster{n}") as cluster:
                    cluster.start(n)
                    from distributed import Client

                    with Client(cluster.address, set_as_default=False) as client:
                        rows.append(
                            _time(
                                f"Dask on loopback, {n} worker{'s' * (n > 1)} (--scheduler)",
                                lambda c=client, n=n: run_replays(tasks(f"dask{n}"), scheduler=c),
                                total,
                            )
                        )
        serial = rows[0]
        for row in rows:
            bad = [
                r.task.out.name
                for r, ref in zip(row["results"], serial["results"], strict=True)
                if cycle_differences(r.task.out, ref.task.out)
            ]
            row["identical_to_serial"] = not bad
            row["ratio_vs_serial"] = row["cycles_per_s"] / serial["cycles_per_s"]
        for row in rows:
            del row["results"]

    print(f"\n{n_logs} logs x {n_cycles} cycles, closed-loop replay through {PLANNER}; ")
    print(f"{os.cpu_count()} CPUs, load average now {os.getloadavg()[0]:.2f}\n")
    print(
        f"{'backend':44s} {'s':>7s} {'cycles/s':>9s} {'x serial':>8s} {'task s':>7s}"
        f" {'task cpu':>8s} same"
    )
    for r in rows:
        print(
            f"{r['backend']:44s} {r['seconds']:7.2f} {r['cycles_per_s']:9.0f} "
            f"{r['ratio_vs_serial']:8.2f} {r['task_seconds_mean']:7.3f} "
            f"{r['task_cpu_seconds_mean']:8.3f} {'yes' if r['identical_to_serial'] else 'NO'}"
        )
    print(
        "\ntask s: wall clock per replay on its worker; task cpu: CPU time of that process"
        " meanwhile (task s > task cpu: the worker waited for a core)"
    )
    if args.json is not None:
        ratios = [
            {
                "name": f"replay throughput: {r['backend']} / serial",
                "value": r["ratio_vs_serial"],
                "baseline": f"serial ({serial['cycles_per_s']:.0f} cycles/s)",
                "goal": None,
                "met": None,
            }
            for r in rows[1:]
        ]
        targets = [
            {
                "name": f"{r['backend']}: outputs identical to serial",
                "value": r["identical_to_serial"],
                "limit": True,
                "met": r["identical_to_serial"],
            }
            for r in rows
        ]
        args.json.write_text(json.dumps({"rows": rows, "ratios": ratios, "targets": targets}))
    return 0 if all(r["identical_to_serial"] for r in rows) else 1


def _pool(tasks: list[fleet.ReplayTask], n: int) -> list[fleet.ReplayResult]:
    """A process pool of ``n`` workers even for n = 1 (`run_replays` runs 1 worker in-process)."""
    tasks[0].out.parent.mkdir(parents=True, exist_ok=True)
    outcomes = task_executor._run_pool(
        fleet.replay_task, tasks, n, None, task_executor.DEFAULT_RESTARTS
    )
    return [o.value for o in outcomes if o.value is not None]


if __name__ == "__main__":
    sys.exit(main())
