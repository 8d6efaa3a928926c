"""`birm import ros2`: a bag written here by rosbags (sqlite3 and MCAP storage; joints named and
out of URDF order; ~100 Hz with ±2 ms stamp jitter) becomes a field log that check, compare,
report, export and replay take."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from typer.testing import CliRunner

import birm_logs
from birm_logs.format.names import LogSource, RunKey
from birm_logs.io.log_file import LogFile
from cli.app import app
from planner.robot.model import default_urdf_text
from tests.ingest.bags import JOINTS, SECONDS, motion, stamps_ns, write_bag

STORAGES = ("sqlite3", "mcap")


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    return CliRunner()


def _imported(d: Path, storage: str) -> Path:
    """The test bag in ``storage``, imported on bridge-i's robot."""
    bag = write_bag(d / "bag", storage)
    out = d / "field.mcap"
    result = CliRunner().invoke(
        app, ["import", "ros2", str(bag), "-o", str(out), "--scenario", "bridge-i"]
    )
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module", params=STORAGES)
def field_log(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The test bag imported, once per storage."""
    return _imported(tmp_path_factory.mktemp(f"ros2-{request.param}"), request.param)


def _birm(runner: CliRunner, *args: str) -> str:
    result = runner.invoke(app, list(args))
    assert result.exit_code == 0, (result.stdout, result.stderr)
    return result.stdout


def test_check_is_clean(runner: CliRunner, field_log: Path) -> None:
    assert "clean" in _birm(runner, "check", str(field_log))


def test_the_log_keeps_what_was_measured_and_only_that(field_log: Path) -> None:
    table = birm_logs.read_cycles_arrow(field_log)
    df = table.to_pandas()
    q_cols = [f"q_{i}" for i in range(5)]
    dq_cols = [f"dq_{i}" for i in range(5)]
    derived = ["kinetic_energy", "tracking_error", "clearance"]  # computed on reading
    # what was measured, and no planner column at all (not NaN: absent)
    assert list(df.columns) == ["t", "timestamp", "index", *q_cols, *dq_cols, *derived]
    assert table.column("tracking_error").null_count == len(df)  # no reference was recorded
    stamps = stamps_ns()
    with LogFile(field_log) as log:
        meta, _ = log.run_records(attachments=False)
    assert meta is not None
    start = int(meta[RunKey.START_TIME_NS])
    assert start == stamps[0]
    # the original header stamps, exactly (to the nanosecond)
    t_ns = np.round(df["t"].to_numpy() * 1e9).astype(np.int64)
    np.testing.assert_array_equal(t_ns + start, stamps)
    np.testing.assert_array_equal(table.column("timestamp").cast("int64").to_numpy(), stamps)
    q, dq = motion((stamps - stamps[0]) / 1e9)
    # the bag's joint order (joint4, joint1, ...) is undone: URDF order
    np.testing.assert_allclose(df[q_cols].to_numpy(), q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(df[dq_cols].to_numpy(), dq, rtol=0, atol=1e-15)
    run = birm_logs.read_run(field_log)
    assert run.source == LogSource.FIELD
    assert run.settings["velocity"] == "measured"
    assert run.settings["joint_names"] == JOINTS
    assert 0.0099 < run.dt < 0.0101  # median of the jittered steps


def _ke_integral_pinocchio() -> float:
    """∫ ½ q̇ᵀ M(q) q̇ dt of the test motion over [0, SECONDS], straight from pinocchio on a
    grid 20x finer than the bag (trapezoid)."""
    model = pin.buildModelFromXML(default_urdf_text())
    data = model.createData()
    t = np.linspace(0.0, SECONDS, 6001)
    q, dq = motion(t)
    ke = np.empty(t.size)
    for i in range(t.size):
        M = pin.crba(model, data, q[i])
        M = np.triu(M) + np.triu(M, 1).T
        ke[i] = 0.5 * dq[i] @ M @ dq[i]
    return float(np.trapezoid(ke, t))


def test_compare_kinetic_energy_matches_pinocchio(runner: CliRunner, field_log: Path) -> None:
    (row,) = json.loads(_birm(runner, "compare", "--json", str(field_log)))
    expected = _ke_integral_pinocchio()
    assert expected > 0.01
    assert row["cycles"] == stamps_ns().size
    assert abs(row["kinetic_energy_integral"] - expected) <= 1e-3 * expected, (row, expected)
    # no solver ran: its statistics are null and no cycle counts as solved
    for key in ("solve_time_p50", "solve_time_p99", "iterations_mean", "iterations_max"):
        assert row[key] is None, (key, row[key])
    assert row["ok_cycles"] == 0


def test_replay_open_loop_with_ke_qp(runner: CliRunner, field_log: Path, tmp_path: Path) -> None:
    _birm(
        runner, "replay", str(field_log), "-p", "ke-qp", "--mode", "open-loop", "-o", str(tmp_path)
    )
    (out,) = tmp_path.glob("*.mcap")
    assert "clean" in _birm(runner, "check", str(out))
    measured = birm_logs.read_cycles(field_log)
    replayed = birm_logs.read_cycles(out)
    # every measured state re-solved, at its own stamp, with the planner's fields present
    assert len(replayed) == len(measured)
    np.testing.assert_array_equal(replayed["t"].to_numpy(), measured["t"].to_numpy())
    np.testing.assert_array_equal(replayed["q_3"].to_numpy(), measured["q_3"].to_numpy())
    assert np.isfinite(replayed[[f"dq_cmd_{i}" for i in range(5)]].to_numpy()).all()
    run = birm_logs.read_run(out)
    assert run.source == LogSource.PLANNER and run.planner == "ke-qp"


def test_replay_closed_loop_starts_from_the_first_measured_state(
    runner: CliRunner, field_log: Path, tmp_path: Path
) -> None:
    _birm(runner, "replay", str(field_log), "-p", "ke-qp", "-o", str(tmp_path))
    (out,) = tmp_path.glob("*.mcap")
    first = birm_logs.read_cycles(field_log).iloc[0]
    replayed = birm_logs.read_cycles(out)
    q_cols = [f"q_{i}" for i in range(5)]
    np.testing.assert_array_equal(replayed[q_cols].iloc[0].to_numpy(), first[q_cols].to_numpy())
    assert len(replayed) == stamps_ns().size


def test_export_parquet(runner: CliRunner, field_log: Path, tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    out = tmp_path / "field.parquet"
    _birm(runner, "export", str(field_log), "-o", str(out))
    table = pq.read_table(out)
    assert table.num_rows == stamps_ns().size
    assert "dq_cmd_0" not in table.column_names
    assert table.schema.metadata[b"birm.run.source"] == b"field"


def test_report_draws_the_field_log_against_time_in_seconds(
    runner: CliRunner, tmp_path: Path
) -> None:
    """Once (the figures cost ~10 s; the storage only matters to the import, tested above)."""
    from birm_logs.viz.figures import fig8b
    from birm_logs.viz.log_summary import summarize_log

    field_log = _imported(tmp_path, "mcap")
    _birm(runner, "report", str(field_log), "-o", str(tmp_path))
    assert (tmp_path / "fig8b_kinetic_energy.png").stat().st_size > 0
    ax = fig8b([summarize_log(field_log)]).axes[0]
    assert "(s)" in ax.get_xlabel()
    (line,) = ax.get_lines()
    x = np.asarray(line.get_xdata(), dtype=float)
    # the stamps' own time (0 .. 3 s), not the cycle index (0 .. 300)
    assert x.min() == 0.0 and abs(x.max() - SECONDS) < 1e-9
