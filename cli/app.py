"""The `birm` command line: thin commands over `planner` and `birm_logs`."""

from __future__ import annotations

import contextlib
import json
import os
import sys
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from cli.errors import CliError, handle_errors, usage_error_line
from cli.files import find_log, refuse_overwrite, require_log, scenario_inputs
from cli.importing import import_app
from cli.live import Host as HostOption
from cli.live import Live as LiveOption
from cli.live import LiveWait as LiveWaitOption
from cli.live import Port as PortOption
from cli.live import start_live_view
from cli.options import (
    DEFAULT_COMPRESSION,
    CompressionOption,
    Drift,
    LogPath,
    LogPaths,
    OutDir,
    OutFile,
    PlannerName,
    PlannerNames,
    Scheduler,
    Seed,
    Workers,
)
from cli.options import Foxglove as FoxgloveOption
from cli.progress import prepare_planner_code, progress_bar

if TYPE_CHECKING:
    pass

app = typer.Typer(
    name="birm",
    help="Planner and log tools for the BIRM bridge inspection manipulator. "
    "All quantities are SI: s, m, rad (m for the prismatic joint 3), J.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
scenario_app = typer.Typer(
    help="Built-in scenarios (bridge, path, limits, Δt) as TOML.", no_args_is_help=True
)
app.add_typer(scenario_app, name="scenario")
app.add_typer(import_app, name="import")


def _print_version(value: bool) -> None:
    if value:
        from birm_logs.format.names import SCHEMA_VERSION
        from planner.version import __version__

        typer.echo(f"birm {__version__} (log schema v{SCHEMA_VERSION})")
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_print_version,
            is_eager=True,
            help="Print birm's version (the software_version its logs record) and exit.",
        ),
    ] = False,
) -> None:
    pass


out = Console(soft_wrap=True)


class XAxis(StrEnum):
    time = "time"
    point_index = "index"  # (not `index`: str.index)


class Mode(StrEnum):
    closed_loop = "closed-loop"
    open_loop = "open-loop"


# ------------------------------------------------------------------ planning runs


@app.command()
@handle_errors
def simulate(
    scenario: Annotated[
        str, typer.Argument(help="Built-in scenario (bridge-i, bridge-ii) or a TOML file.")
    ],
    output: OutFile,
    planner: PlannerName = "ke-alm",
    cycles: Annotated[
        int | None, typer.Option(help="Cycles to run (default: the whole path).", min=1)
    ] = None,
    seed: Seed = 0,
    platform_drift: Drift = None,
    collision_rows: Annotated[
        bool,
        typer.Option(help="Give the collision rows to the QP (off: distances are only measured)."),
    ] = True,
    rerun: Annotated[
        bool, typer.Option("--rerun", help="Stream the run live to a Rerun viewer.")
    ] = False,
    live: LiveOption = False,
    host: HostOption = "127.0.0.1",
    port: PortOption = 8765,
    live_wait: LiveWaitOption = 0.0,
    foxglove: FoxgloveOption = True,
    compression: CompressionOption = DEFAULT_COMPRESSION,
) -> None:
    """Closed-loop run of a planner on a scenario, recording every cycle to MCAP."""
    from birm_logs.runs.recorded_runs import TeeSink, record_simulation
    from planner.planners.cycle_record import CycleSink
    from planner.world.scenario import load_scenario
    from planner.world.scenario_schema import check_run_cycles, check_seed

    if cycles is not None:
        check_run_cycles(cycles)
    check_seed(seed)
    refuse_overwrite(scenario_inputs(scenario), [output])
    sc = load_scenario(scenario)
    n = sc.cycles if cycles is None else cycles
    sinks: list[CycleSink] = []
    if rerun:
        from birm_logs.viz.rerun_live import RerunLiveSink

        sinks.append(RerunLiveSink.for_scenario(sc, planner))
    prepare_planner_code()
    with contextlib.ExitStack() as stack:
        if live:
            sinks.append(stack.enter_context(start_live_view(sc, planner, host, port, live_wait)))
        with progress_bar(f"{planner} on {sc.name}", n) as update:
            result = record_simulation(
                sc,
                planner,
                output,
                cycles=n,
                seed=seed,
                platform_drift_m=platform_drift,
                collision=collision_rows,
                progress=update,
                live=TeeSink(*sinks) if len(sinks) > 1 else (sinks[0] if sinks else None),
                foxglove=foxglove,
                compression=compression.value,
            )
    counts = ", ".join(f"{k} {v}" for k, v in sorted(result.status_counts.items()))
    out.print(f"wrote {output} ({result.cycles} cycles: {counts})")


@app.command()
@handle_errors
def replay(
    logs: LogPaths,
    planner: PlannerNames,
    output: OutDir,
    mode: Annotated[
        Mode,
        typer.Option(
            help="closed-loop: re-run the scenario and recorded disturbance; "
            "open-loop: re-solve each recorded state."
        ),
    ] = Mode.closed_loop,
    workers: Workers = 1,
    scheduler: Scheduler = None,
    foxglove: FoxgloveOption = True,
    compression: CompressionOption = DEFAULT_COMPRESSION,
) -> None:
    """Re-run logs through other planners; one MCAP per log and planner in the output directory."""
    _check_many(logs, workers, scheduler)
    from birm_logs.runs.fleet import plan_replays, run_replays
    from planner.errors import UnknownPlannerError
    from planner.planners.registry import planner_names

    known = planner_names()
    for name in planner:
        if name not in known:
            raise UnknownPlannerError(name, known)
    tasks = plan_replays(
        logs, planner, output, mode.value, foxglove=foxglove, compression=compression.value
    )
    refuse_overwrite(logs, [t.out for t in tasks])
    output.mkdir(parents=True, exist_ok=True)
    prepare_planner_code()
    with progress_bar(f"{mode.value} replay", len(tasks)) as update:
        results = run_replays(tasks, workers=workers, scheduler=scheduler, progress=update)
    for r in results:
        out.print(f"wrote {r.task.out} ({r.cycles} cycles)")


def _check_many(logs: list[Path], workers: int, scheduler: str | None) -> None:
    """Every log exists and is MCAP, and at most one parallel backend is asked for."""
    for log in logs:
        require_log(log)
    if scheduler is not None and workers != 1:
        raise CliError("--workers and --scheduler exclude each other")


# ------------------------------------------------------------------ scenarios and planners


@scenario_app.command("show")
@handle_errors
def scenario_show(name: Annotated[str, typer.Argument(help="Built-in scenario name.")]) -> None:
    """Print a built-in scenario as TOML, to copy and edit."""
    from planner.world.scenario import builtin_scenario_text

    sys.stdout.write(builtin_scenario_text(name))


@scenario_app.command("list")
@handle_errors
def scenario_list() -> None:
    """List the built-in scenarios."""
    from planner.world.scenario import builtin_scenario_names, load_scenario

    names = builtin_scenario_names()
    width = max(len(n) for n in names)
    for name in names:
        typer.echo(f"{name:<{width}}  {load_scenario(name).description}")


@app.command()
@handle_errors
def planners() -> None:
    """List the planner names."""
    from planner.planners.registry import planner_specs

    specs = planner_specs()
    width = max(len(s.name) for s in specs)
    for spec in specs:
        typer.echo(f"{spec.name:<{width}}  {spec.description}")


# ------------------------------------------------------------------ logs


@app.command()
@handle_errors
def info(log: LogPath) -> None:
    """Duration, cycles, channels, scenario, planner and integrity of a log."""
    from cli.log_info import info_rows

    rows = info_rows(find_log(log))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        typer.echo(f"{key:<{width}}  {value}")


@app.command()
@handle_errors
def check(log: LogPath) -> None:
    """Validate a log (CRCs, schema, monotonic time, gaps, NaN); exit 0 only when clean."""
    log = find_log(log)
    from birm_logs.io.integrity import check as check_log

    report = check_log(log)
    typer.echo(report.summary())
    if not report.ok:
        raise typer.Exit(1)


@app.command()
@handle_errors
def recover(
    log: LogPath, output: OutFile, compression: CompressionOption = DEFAULT_COMPRESSION
) -> None:
    """Salvage every complete cycle of a truncated or damaged log into a valid file."""
    log = find_log(log)
    refuse_overwrite([log], [output])
    from birm_logs.io.recovery import recover as recover_log

    typer.echo(recover_log(log, output, compression=compression.value).summary())


@app.command()
@handle_errors
def export(
    logs: LogPaths,
    output: Annotated[
        Path,
        typer.Option(
            "--output",
            "-o",
            help="Parquet file; with --dataset the dataset directory (created or appended to).",
        ),
    ],
    dataset: Annotated[
        bool,
        typer.Option(
            "--dataset",
            help="Hive-partitioned dataset (cycles/scenario=…/run=…/planner=…, runs/); "
            "adds new logs, leaves existing files untouched.",
        ),
    ] = False,
    workers: Workers = 1,
    scheduler: Scheduler = None,
) -> None:
    """One Parquet row per cycle: a file for one log, or a dataset of many (--dataset)."""
    _check_many(logs, workers, scheduler)
    refuse_overwrite(logs, [output])
    if not dataset:
        if len(logs) != 1:
            raise CliError("several logs need --dataset (a Parquet file holds one log)")
        from birm_logs import export_parquet

        export_parquet(logs[0], output)
        out.print(f"wrote {output}")
        return
    from birm_logs.runs.dataset import export_dataset

    with progress_bar("export", len(logs)) as update:
        runs = export_dataset(logs, output, workers=workers, scheduler=scheduler, progress=update)
    out.print(f"wrote {len(runs)} run(s) into the dataset {output}")


# ------------------------------------------------------------------ analysis


@app.command()
@handle_errors
def compare(
    logs: LogPaths,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON list, one object per log.")
    ] = False,
    workers: Workers = 1,
    scheduler: Scheduler = None,
) -> None:
    """Kinetic energy, tracking error, energy, limits, clearance, solver stats: a row per log."""
    _check_many(logs, workers, scheduler)
    from birm_logs.runs.fleet import compare_logs

    with progress_bar("compare", len(logs)) as update:
        rows = compare_logs(logs, workers=workers, scheduler=scheduler, progress=update)
    if as_json:
        sys.stdout.write(json.dumps(rows, indent=2) + "\n")
        return
    table = Table("metric", *[str(r["planner"]) for r in rows])
    keys = dict.fromkeys(k for r in rows for k in r)  # a ke-plan log adds its plan keys
    for key in keys:
        if key in ("planner",):
            continue
        table.add_row(key, *[_fmt(r.get(key)) for r in rows])
    out.print(table)


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


@app.command()
@handle_errors
def report(
    logs: LogPaths,
    output: OutDir,
    x_axis: Annotated[
        XAxis,
        typer.Option(
            "--x-axis",
            help="Time series against time since each log's first cycle (s), or the paper's "
            "discrete point index k.",
        ),
    ] = XAxis.time,
) -> None:
    """Fig. 6(b), 7, 8(b), 8(c) as PNG and PDF, the metrics table (Markdown, CSV) and the
    series of every log matched by time (series_by_time.csv)."""
    for log in logs:
        require_log(log)
    from birm_logs.viz.report import report_files, write_report

    refuse_overwrite(logs, report_files(output))

    with progress_bar("report", 1) as update:
        files = write_report(logs, output, x_axis=x_axis.value)
        update(1, 1)
    for f in files:
        out.print(f"wrote {f}")


@app.command()
@handle_errors
def view(
    log: LogPath,
    save: Annotated[
        Path | None, typer.Option(help="Write an .rrd file instead of opening a viewer.")
    ] = None,
) -> None:
    """Stream a log to a Rerun viewer, or write an .rrd when headless (--save)."""
    require_log(log)
    if save is not None:
        refuse_overwrite([log], [save])
    from birm_logs.viz.rerun_view import log_to_rerun

    if save is None and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise CliError("no display to open a Rerun viewer on; use --save OUT.rrd")
    if save is None:
        log_to_rerun(log, spawn=True)
        return
    from birm_logs.io.outputs import atomic_output

    with atomic_output(save) as tmp:
        log_to_rerun(log, save=tmp)
    out.print(f"wrote {save}")


# ------------------------------------------------------------------ the main job


@app.command()
@handle_errors
def demo(
    output: Annotated[
        Path, typer.Option("--output", "-o", help="Directory for every output.")
    ] = Path("birm-demo"),
    cycles: Annotated[
        int | None, typer.Option(help="Cycles per run (default: the whole path).", min=1)
    ] = None,
) -> None:
    """The main job: Bridge-I through all planners, then logs, compare, report and a .rrd."""
    from cli.demo import run_demo

    run_demo(output, cycles, out)


def main() -> None:
    from birm_logs.runs.interrupts import install_handlers

    install_handlers()
    try:
        # not standalone: click would draw usage errors as a multi-line box
        exit_code = app(standalone_mode=False)
    except typer.TyperException as exc:
        print(f"birm: error: {usage_error_line(exc)}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except typer.Abort:
        print("birm: error: aborted", file=sys.stderr)
        sys.exit(1)
    sys.exit(exit_code if isinstance(exit_code, int) else 0)


if __name__ == "__main__":
    main()
