"""Each command's ordinary use through CliRunner."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from typer.testing import CliRunner

import birm_logs
from cli.app import app


def test_planners_lists_the_four(runner: CliRunner) -> None:
    result = runner.invoke(app, ["planners"])
    assert result.exit_code == 0
    names = [line.split()[0] for line in result.stdout.splitlines() if line.strip()]
    assert {"ke-alm", "ke-qp", "wpinv", "pnn"} <= set(names)


def test_scenario_show_prints_loadable_toml(runner: CliRunner) -> None:
    result = runner.invoke(app, ["scenario", "show", "bridge-i"])
    assert result.exit_code == 0
    data = tomllib.loads(result.stdout)
    assert data["name"] == "bridge-i"
    assert "ASSUMPTION" in result.stdout


def test_simulate_writes_a_log_of_the_requested_cycles(short_log: Path) -> None:
    frame = birm_logs.read_cycles(short_log)
    assert len(frame) == 300
    run = birm_logs.read_run(short_log)
    assert run.planner == "ke-qp" and run.scenario == "bridge-i"


def test_replay_open_and_closed_loop(runner: CliRunner, short_log: Path, tmp_path: Path) -> None:
    for mode in ["open-loop", "closed-loop"]:
        result = runner.invoke(
            app,
            [
                "replay",
                str(short_log),
                "-p",
                "ke-alm",
                "-p",
                "wpinv",
                "--mode",
                mode,
                "-o",
                str(tmp_path),
            ],
        )
        assert result.exit_code == 0, result.output
        for name in ["ke-alm", "wpinv"]:
            out = tmp_path / f"{short_log.stem}.{name}.{mode}.mcap"
            frame = birm_logs.read_cycles(out)
            assert len(frame) == 300
            assert birm_logs.read_run(out).planner == name


def test_open_loop_replay_by_same_planner_reproduces_commands(
    runner: CliRunner, short_log: Path, tmp_path: Path
) -> None:
    result = runner.invoke(
        app, ["replay", str(short_log), "-p", "ke-qp", "--mode", "open-loop", "-o", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    a = birm_logs.read_cycles(short_log)
    b = birm_logs.read_cycles(tmp_path / f"{short_log.stem}.ke-qp.open-loop.mcap")
    cmd = [f"dq_cmd_{i}" for i in range(5)]
    assert abs(a[cmd].to_numpy() - b[cmd].to_numpy()).max() < 1e-9


def test_compare_json_has_the_design_keys(runner: CliRunner, short_log: Path) -> None:
    result = runner.invoke(app, ["compare", str(short_log), "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    keys = {
        "log", "planner", "cycles", "kinetic_energy_mean", "kinetic_energy_max",
        "kinetic_energy_integral", "mechanical_energy", "tracking_error_rms",
        "tracking_error_max", "min_clearance", "collision_cycles", "position_violations",
        "velocity_violations", "acceleration_violations", "infeasible_cycles",
        "solve_time_p50", "solve_time_p99", "iterations_mean", "iterations_max",
    }  # fmt: skip
    assert keys <= set(rows[0])
    assert rows[0]["cycles"] == 300 and rows[0]["planner"] == "ke-qp"


def test_export_parquet(runner: CliRunner, short_log: Path, tmp_path: Path) -> None:
    import pandas as pd

    out = tmp_path / "x.parquet"
    result = runner.invoke(app, ["export", str(short_log), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert len(pd.read_parquet(out)) == 300


def test_info_and_check_on_a_clean_log(runner: CliRunner, short_log: Path) -> None:
    result = runner.invoke(app, ["info", str(short_log)])
    assert result.exit_code == 0, result.output
    assert "300" in result.stdout and "ke-qp" in result.stdout
    result = runner.invoke(app, ["check", str(short_log)])
    assert result.exit_code == 0, result.output


def test_check_fails_and_recover_salvages_a_truncated_log(
    runner: CliRunner, tmp_path: Path
) -> None:
    log = tmp_path / "long.mcap"
    result = runner.invoke(
        app, ["simulate", "bridge-i", "-p", "ke-qp", "-o", str(log), "--cycles", "3000"]
    )
    assert result.exit_code == 0, result.output
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    result = runner.invoke(app, ["check", str(cut)])
    assert result.exit_code != 0
    fixed = tmp_path / "fixed.mcap"
    result = runner.invoke(app, ["recover", str(cut), "-o", str(fixed)])
    assert result.exit_code == 0, result.output
    frame = birm_logs.read_cycles(fixed)
    assert 0 < len(frame) < 3000
    assert list(frame["index"]) == list(range(len(frame)))
    assert runner.invoke(app, ["check", str(fixed)]).exit_code == 0


def test_report_and_view(runner: CliRunner, short_log: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["report", str(short_log), "-o", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    assert list((tmp_path / "rep").glob("*.png")) and list((tmp_path / "rep").glob("*.pdf"))
    rrd = tmp_path / "x.rrd"
    result = runner.invoke(app, ["view", str(short_log), "--save", str(rrd)])
    assert result.exit_code == 0, result.output
    assert rrd.stat().st_size > 0


def _chunk_compressions(log: Path) -> set[str]:
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return {ci.compression for ci in summary.chunk_indexes}


def test_compression_lz4_by_default_zstd_on_request(
    runner: CliRunner, short_log: Path, tmp_path: Path
) -> None:
    assert _chunk_compressions(short_log) == {"lz4"}
    replay = ["replay", str(short_log), "-p", "ke-qp", "--mode", "open-loop", "-o"]
    result = runner.invoke(app, [*replay, str(tmp_path / "z"), "--compression", "zstd"])
    assert result.exit_code == 0, result.output
    replayed = tmp_path / "z" / f"{short_log.stem}.ke-qp.open-loop.mcap"
    assert _chunk_compressions(replayed) == {"zstd"}
    for how in ("zstd", "lz4"):
        out = tmp_path / f"recovered-{how}.mcap"
        result = runner.invoke(
            app, ["recover", str(replayed), "-o", str(out), "--compression", how]
        )
        assert result.exit_code == 0, result.output
        assert _chunk_compressions(out) == {how}
        assert len(birm_logs.read_cycles(out)) == 300
    result = runner.invoke(
        app, ["recover", str(short_log), "-o", str(tmp_path / "x.mcap"), "--compression", "gzip"]
    )
    assert result.exit_code != 0 and not (tmp_path / "x.mcap").exists()
