"""The Parquet dataset of many runs: layout, plain types, DuckDB/pandas/pyarrow without birm,
appending without rewriting, re-exporting one log in place."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pds
import pyarrow.parquet as pq
import pytest

from birm_logs import read_cycles, read_run
from birm_logs.analysis.metrics import compare_metrics
from birm_logs.runs.dataset import (
    RUNS_SCHEMA,
    cycles_path,
    export_dataset,
    partition_value,
    run_id,
    runs_path,
)
from birm_logs.runs.task_executor import FleetError

KE_QUERY = """
SELECT c.planner, c.scenario, avg(c.kinetic_energy) AS ke_mean, count(*) AS cycles
FROM read_parquet('{root}/cycles/**/*.parquet', hive_partitioning = true) AS c
GROUP BY ALL ORDER BY ALL
"""


def _sql(query: str) -> duckdb.DuckDBPyRelation:
    rel = duckdb.sql(query)
    assert rel is not None
    return rel


def _files(root: Path) -> dict[Path, tuple[int, int]]:
    """Every file of the dataset with its (inode, mtime_ns)."""
    return {
        p.relative_to(root): (p.stat().st_ino, p.stat().st_mtime_ns)
        for p in root.rglob("*")
        if p.is_file()
    }


@pytest.fixture(scope="module")
def dataset(fleet_logs: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ds") / "fleet"
    export_dataset(fleet_logs[:2], root)
    return root


def test_layout_and_plain_types(dataset: Path, fleet_logs: list[Path]) -> None:
    for log in fleet_logs[:2]:
        info = read_run(log)
        rid = run_id(log)
        assert cycles_path(dataset, info.scenario, rid, info.planner).is_file()
        assert runs_path(dataset, rid).is_file()
        assert f"scenario={partition_value(info.scenario)}" in str(
            cycles_path(dataset, info.scenario, rid, info.planner)
        )
    assert rid.startswith("r") and len(rid) == 17
    for f in dataset.rglob("*.parquet"):
        schema = pq.read_schema(f)
        for field in schema:
            assert not isinstance(field.type, pa.ExtensionType), (f, field)
        assert not any(k.startswith(b"ARROW:extension") for k in (schema.metadata or {}))
        if f.parent.parent.name != "runs" and "cycles" in f.parts:
            # issue 16: status dictionary-encoded, units per field, joint names, no local path
            assert pa.types.is_dictionary(schema.field("status").type), f
            assert schema.field("kinetic_energy").metadata == {b"unit": b"J"}, f
            assert schema.field("q_2").metadata == {b"unit": b"m"}, f  # the prismatic joint 3
            assert b"birm.joint_names" in schema.metadata and b"birm.source" not in schema.metadata
        assert not {"scenario", "run", "planner"} & set(schema.names) or f.parent.name == "runs"
    assert pq.read_schema(next((dataset / "runs").glob("*.parquet"))).equals(RUNS_SCHEMA)


def test_duckdb_mean_kinetic_energy_per_planner_and_bridge(
    dataset: Path, fleet_logs: list[Path]
) -> None:
    got = _sql(KE_QUERY.format(root=dataset)).df()
    frames = [read_cycles(p).assign(scenario=read_run(p).scenario) for p in fleet_logs[:2]]
    want = pd.concat(frames).groupby("scenario").kinetic_energy.agg(["mean", "size"])
    assert list(got.planner) == ["ke-alm"] * len(want)
    assert list(got.scenario) == list(want.index)
    np.testing.assert_allclose(got.ke_mean, want["mean"], rtol=1e-12)
    assert list(got.cycles) == list(want["size"])


def test_runs_table_holds_metrics_and_description(dataset: Path, fleet_logs: list[Path]) -> None:
    runs = _sql(f"SELECT * FROM read_parquet('{dataset}/runs/*.parquet') ORDER BY log").df()
    assert len(runs) == 2
    for log, row in zip(sorted(fleet_logs[:2]), runs.itertuples(), strict=True):
        metrics = compare_metrics(log.absolute())
        assert row.run == run_id(log) and row.log == str(log.absolute())
        assert row.planner == metrics["planner"] and row.cycles == metrics["cycles"]
        assert row.kinetic_energy_mean == metrics["kinetic_energy_mean"]
        assert row.seed == read_run(log).settings["seed"]
        assert row.software_version == read_run(log).software_version
        assert json.loads(row.metrics_json)["tracking_error_rms"] == metrics["tracking_error_rms"]
        assert row.start_time.year >= 2024
    joined = _sql(
        f"""SELECT r.log_name, count(*) AS n
        FROM read_parquet('{dataset}/cycles/**/*.parquet', hive_partitioning = true) c
        JOIN read_parquet('{dataset}/runs/*.parquet') r USING (run)
        GROUP BY ALL ORDER BY ALL"""
    ).fetchall()
    assert [n for _, n in joined] == [250, 250]


def test_pandas_and_pyarrow_read_it(dataset: Path) -> None:
    frame = pd.read_parquet(dataset / "cycles")
    assert len(frame) == 500 and {"scenario", "run", "planner", "q_0", "t"} <= set(frame.columns)
    table = pds.dataset(dataset / "cycles", format="parquet", partitioning="hive").to_table()
    assert table.num_rows == 500 and table.schema.field("run").type == pa.string()
    assert pds.dataset(dataset / "runs", format="parquet").to_table().num_rows == 2


def test_readable_without_birm(dataset: Path) -> None:
    """A fresh interpreter in which importing birm fails reads the dataset (no birm types)."""
    code = textwrap.dedent(
        """
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("birm_logs", "planner", "cli", "birm"):
                    raise ImportError("birm is not installed here")
        sys.meta_path.insert(0, Block())
        import duckdb, pandas, pyarrow.dataset as ds
        query, root = sys.argv[1:]
        n = duckdb.sql(query).fetchall()
        t = ds.dataset(root + "/cycles", partitioning="hive").to_table()
        r = pandas.read_parquet(root + "/runs")
        assert "birm_logs" not in sys.modules
        print(len(n), t.num_rows, len(r))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code, KE_QUERY.format(root=dataset), str(dataset)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[1:] == ["500", "2"]


def test_append_touches_no_existing_file(fleet_logs: list[Path], tmp_path: Path) -> None:
    root = tmp_path / "ds"
    export_dataset(fleet_logs[:2], root)
    before = _files(root)
    export_dataset(fleet_logs[2:], root)
    after = _files(root)
    assert {k: after[k] for k in before} == before  # same inode and mtime: not rewritten
    assert len(after) == len(before) + 2
    assert _sql(f"SELECT count(*) FROM '{root}/runs/*.parquet'").fetchall() == [(3,)]

    # re-exporting one log replaces its two files (new inodes), and only those
    export_dataset(fleet_logs[:1], root)
    again = _files(root)
    rid = run_id(fleet_logs[0])
    mine = {k for k in again if rid in str(k)}
    assert len(mine) == 2 and set(again) == set(after)
    assert all(again[k][0] != after[k][0] for k in mine)
    assert {k: again[k] for k in again if k not in mine} == {
        k: after[k] for k in after if k not in mine
    }
    assert not list(root.rglob(".*partial*"))


def test_parallel_export_equals_serial(fleet_logs: list[Path], tmp_path: Path) -> None:
    export_dataset(fleet_logs, tmp_path / "serial")
    export_dataset(fleet_logs, tmp_path / "pool", workers=2)
    a, b = _files(tmp_path / "serial"), _files(tmp_path / "pool")
    assert set(a) == set(b)
    for rel in a:
        ta, tb = pq.read_table(tmp_path / "serial" / rel), pq.read_table(tmp_path / "pool" / rel)
        assert ta.equals(tb), rel  # nothing in a dataset is measured at export time


def test_bad_log_fails_alone(fleet_logs: list[Path], tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n garbage")
    with pytest.raises(FleetError, match="1 of 2 tasks failed"):
        export_dataset([bad, fleet_logs[0]], tmp_path / "ds")
    assert _sql(f"SELECT count(*) FROM '{tmp_path}/ds/runs/*.parquet'").fetchall() == [(1,)]
