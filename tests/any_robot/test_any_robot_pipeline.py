"""3- and 7-joint robots (not the BIRM) recorded by their own loop, through compare, report and
export; time-true metrics on jittered stamps; runs at different rates side by side; the
dataset's SQL agrees with compare and carries units and joint names."""

from __future__ import annotations

import json
import math
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from own_loop import motion, record, stamps, urdf_text
from typer.testing import CliRunner

import birm_logs
from birm_logs.viz.by_time import align_by_time
from birm_logs.viz.figures import fig8b
from birm_logs.viz.log_summary import summarize_log
from cli.app import app
from planner.robot.model import RobotModel, urdf_joints


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("any_robot")
    return {
        "arm3": record(d / "arm3.mcap", 3, cycles=300, dt=0.01, jitter_s=0.002),
        "arm7": record(d / "arm7.mcap", 7, cycles=150, dt=0.02),
        "arm3_50hz": record(d / "arm3_50hz.mcap", 3, cycles=150, dt=0.02),
        "arm3_noref": record(d / "arm3_noref.mcap", 3, cycles=50, reference=False),
    }


def _compare(log: Path) -> dict[str, object]:
    result = CliRunner().invoke(app, ["compare", str(log), "--json"])
    assert result.exit_code == 0, result.output
    (row,) = json.loads(result.stdout)
    return dict(row)


@pytest.mark.parametrize(("name", "n"), [("arm3", 3), ("arm7", 7)])
def test_compare_of_any_robot_integrates_over_the_logged_stamps(
    logs: dict[str, Path], name: str, n: int
) -> None:
    row = _compare(logs[name])
    assert row == {**birm_logs.compare(logs[name]), "log": str(logs[name])}
    dt, cycles = (0.01, 300) if n == 3 else (0.02, 150)
    t = stamps(cycles, dt, 0.002 if n == 3 else 0.0)
    q, dq = motion(n, t)
    model = RobotModel(urdf_text(n))
    ke = np.array([model.kinetic_energy(a, b) for a, b in zip(q, dq, strict=True)])
    hold = np.append(np.diff(t), dt)  # each value holds until the next stamp, Δt at the end
    assert row["kinetic_energy_integral"] == pytest.approx(float(ke @ hold), rel=1e-9)
    assert row["kinetic_energy_mean"] == pytest.approx(float(ke.mean()), rel=1e-9)
    assert [k for k in row if k.startswith("position_violations_")] == [
        f"position_violations_{j}" for j in range(n)
    ]
    assert row["tracking_error_rms"] is not None and row["tracking_error_reason"] is None
    assert row["nan_cycles"] == 0 and row["iterations_mean"] is None  # no solver ran
    if n == 3:  # jitter ±2 ms on 10 ms: no gap, and not Σ K Δt
        assert row["gaps"] == 0
        assert not math.isclose(float(ke.sum() * dt), float(row["kinetic_energy_integral"]))


def test_no_reference_gives_a_null_tracking_error_with_a_reason(logs: dict[str, Path]) -> None:
    row = _compare(logs["arm3_noref"])
    assert row["tracking_error_rms"] is None and row["tracking_error_max"] is None
    assert "no reference" in str(row["tracking_error_reason"])
    assert row["nan_cycles"] == 0 and row["kinetic_energy_mean"] > 0
    df = birm_logs.read_cycles(logs["arm3_noref"])
    assert df["tracking_error"].isna().all() and (df["kinetic_energy"] > 0).all()


def test_report_of_any_robots_and_time_axis(logs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "report"
    result = CliRunner().invoke(
        app,
        ["report", str(logs["arm3"]), str(logs["arm7"]), str(logs["arm3_noref"]), "-o", str(out)],
    )
    assert result.exit_code == 0, result.output
    assert (out / "fig7_joints.pdf").stat().st_size > 0
    table = pd.read_csv(out / "metrics.csv")
    assert list(table["cycles"]) == [300, 150, 50]
    # the time series are against seconds by default, the paper's index with --x-axis index
    summaries = [summarize_log(logs["arm3"]), summarize_log(logs["arm3_50hz"])]
    for axis, label, end in (
        ("time", "t − t₀ (s)", 2.99),
        ("index", "discrete point index k", 299),
    ):
        ax = fig8b(summaries, axis).axes[0]
        assert ax.get_xlabel() == label
        assert ax.lines[0].get_xdata().max() == pytest.approx(end, abs=0.005)


def test_runs_at_different_rates_line_up_by_time(logs: dict[str, Path]) -> None:
    """The same motion at 100 Hz (jittered) and 50 Hz: matched by time, their kinetic energies
    agree; matched by index, they would not."""
    fast, slow = summarize_log(logs["arm3"]), summarize_log(logs["arm3_50hz"])
    fast.label, slow.label = "fast", "slow"
    aligned = align_by_time([fast, slow])
    both = aligned.dropna(subset=["slow:kinetic_energy"])
    assert len(both) > 250  # every 100 Hz cycle within 2 s has a 50 Hz one within 10 ms
    gap = np.abs(both["fast:kinetic_energy"] - both["slow:kinetic_energy"])
    by_index = np.abs(fast.col("kinetic_energy")[:150] - slow.col("kinetic_energy"))
    assert gap.mean() < 0.2 * by_index.mean()
    assert aligned["t_elapsed"].iloc[-1] == pytest.approx(2.99, abs=0.003)


@pytest.mark.parametrize(("name", "n"), [("arm3", 3), ("arm7", 7)])
def test_export_carries_units_joint_names_and_measured_energy(
    logs: dict[str, Path], tmp_path: Path, name: str, n: int
) -> None:
    out = tmp_path / f"{name}.parquet"
    result = CliRunner().invoke(app, ["export", str(logs[name]), "-o", str(out)])
    assert result.exit_code == 0, result.output
    schema = pq.read_schema(out)
    names = json.loads(schema.metadata[b"birm.joint_names"])
    assert names == [j for j, _ in urdf_joints(urdf_text(n))]
    assert schema.field(f"q_{n - 1}").metadata == {b"unit": b"rad"}
    assert schema.field("kinetic_energy").metadata == {b"unit": b"J"}
    assert str(schema.field("timestamp").type) == "timestamp[ns, tz=UTC]"
    if n == 3:
        assert schema.field("q_1").metadata == {b"unit": b"m"}  # the prismatic lift
        assert schema.field("dq_1").metadata == {b"unit": b"m/s"}
    table = pq.read_table(out)
    assert table.column("ke_command").to_pylist() == [0.0] * table.num_rows  # never logged
    assert table.column("tracking_error").null_count == 1  # the first cycle only


def test_duckdb_on_the_dataset_agrees_with_compare(logs: dict[str, Path], tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    result = CliRunner().invoke(
        app, ["export", str(logs["arm3"]), str(logs["arm7"]), "--dataset", "-o", str(ds)]
    )
    assert result.exit_code == 0, result.output
    got = duckdb.sql(
        f"SELECT run, avg(kinetic_energy) AS ke, count(*) AS n, any_value(status) AS status "
        f"FROM read_parquet('{ds}/cycles/**/*.parquet', hive_partitioning = true, "
        f"union_by_name = true) GROUP BY run ORDER BY n DESC"
    ).df()
    for (_, row), name in zip(got.iterrows(), ("arm3", "arm7"), strict=True):
        m = birm_logs.compare(logs[name])
        assert row.n == m["cycles"]
        assert abs(row.ke - m["kinetic_energy_mean"]) <= 1e-9 * abs(m["kinetic_energy_mean"])
        assert row.status == "unspecified"  # measured-only: no solver status
    for f in (ds / "cycles").rglob("*.parquet"):
        schema = pq.read_schema(f)
        assert str(schema.field("status").type).startswith("dictionary")
        assert schema.field("tracking_error").metadata == {b"unit": b"m"}
        assert len(json.loads(schema.metadata[b"birm.joint_names"])) in (3, 7)
