"""`birm demo`: Bridge-I through every planner, then compare, report and a Rerun recording."""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console

from cli.progress import prepare_planner_code, progress_bar


def run_demo(output: Path, cycles: int | None, console: Console) -> None:
    from birm_logs.analysis.metrics import compare_metrics
    from birm_logs.io.outputs import atomic_output
    from birm_logs.runs.recorded_runs import record_simulation
    from birm_logs.viz.report import write_report
    from birm_logs.viz.rerun_view import log_to_rerun
    from planner.planners.registry import planner_names
    from planner.world.scenario import load_scenario

    scenario = load_scenario("bridge-i")
    logs_dir = output / "logs"
    logs_dir.mkdir(parents=True, exist_ok=True)
    n = scenario.cycles if cycles is None else cycles
    logs: list[Path] = []
    prepare_planner_code()
    for name in planner_names():
        path = logs_dir / f"bridge-i.{name}.mcap"
        with progress_bar(f"simulate {name}", n) as update:
            result = record_simulation(scenario, name, path, cycles=n, progress=update)
        counts = ", ".join(f"{k} {v}" for k, v in sorted(result.status_counts.items()))
        console.print(f"log      {path}  ({result.cycles} cycles: {counts})")
        logs.append(path)
    with progress_bar("compare", len(logs)) as update:
        rows = []
        for i, p in enumerate(logs):
            rows.append(compare_metrics(p))
            update(i + 1, len(logs))
    compare_path = output / "compare.json"
    with atomic_output(compare_path) as tmp:
        tmp.write_text(json.dumps(rows, indent=2) + "\n")
    console.print(f"compare  {compare_path}")
    for r in rows:
        console.print(
            f"         {r['planner']:>7}: KE mean {r['kinetic_energy_mean']:.4g} J, "
            f"tracking RMS {r['tracking_error_rms']:.3g} m, "
            f"min clearance {r['min_clearance']:.3g} m, "
            f"collision cycles {r['collision_cycles']}, "
            f"acceleration violations {r['acceleration_violations']}"
        )
    with progress_bar("report", 1) as update:
        files = write_report(logs, output / "report")
        update(1, 1)
    console.print(f"report   {output / 'report'}  ({len(files)} files)")
    rrd = output / "bridge-i.ke-alm.rrd"
    with atomic_output(rrd) as tmp:
        log_to_rerun(logs_dir / "bridge-i.ke-alm.mcap", save=tmp)
    console.print(f"rerun    {rrd}  (open with: rerun {rrd})")
