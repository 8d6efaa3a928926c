"""A fleet of logs as one Parquet dataset, queryable by DuckDB, pandas, pyarrow or Spark.

Layout of ``DIR`` (hive partitioning, plain Arrow types, no birm extension types)::

    DIR/cycles/scenario=<scenario>/run=<run id>/planner=<planner>/part-0.parquet
        one row per cycle: the columns of `birm_logs.read_cycles_arrow` (``status``
        dictionary-encoded, each field's SI unit in its metadata, the joint names in the schema
        metadata ``birm.joint_names``); the partition keys scenario, run, planner come from the
        directory names
    DIR/runs/<run id>.parquet
        one row per log: the run description (planner, scenario, seed, software version,
        start time, ...), the `compare` metrics, and both as JSON (``settings_json``,
        ``metrics_json``, for keys not given a column)

The run id is ``r`` + the first 16 hex digits of the SHA-256 of the log file: stable (the same
log always gets the same id, whatever its name or directory) and never a number (so no reader
infers an integer type for the ``run`` key). Partition values are the scenario and planner names
with any character outside ``[A-Za-z0-9._-]`` replaced by ``_`` (the exact names are in the runs
table).

Appending. Each log has its own files, so exporting new logs into an existing dataset writes only
their files and touches no other. Re-exporting a log replaces its own two files, each atomically
(written under a hidden temporary name that no reader lists, then renamed); the runs row is
written after the cycles, so a run listed in ``runs/`` has all its cycles in place.

DuckDB, for example::

    SELECT c.planner, c.scenario, avg(c.kinetic_energy) AS ke_mean, count(*) AS cycles
    FROM read_parquet('DIR/cycles/**/*.parquet', hive_partitioning = true) c
    GROUP BY ALL ORDER BY ALL;
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from birm_logs.analysis.metric_spec import dataset_keys
from birm_logs.errors import LogError
from birm_logs.format.names import SchemaKey

CYCLES_DIR = "cycles"
RUNS_DIR = "runs"
PART_NAME = "part-0.parquet"
PARTITION_KEYS = ("scenario", "run", "planner")

INT_METRICS = dataset_keys("int")
FLOAT_METRICS = dataset_keys("float")
"""The metrics kept as typed columns (birm_logs/analysis/metric_spec.py)."""

RUNS_SCHEMA = pa.schema(
    [
        ("run", pa.string()),
        ("log", pa.string()),
        ("log_name", pa.string()),
        ("log_bytes", pa.int64()),
        ("log_sha256", pa.string()),
        ("scenario", pa.string()),
        ("planner", pa.string()),
        ("solver", pa.string()),
        ("mode", pa.string()),
        ("seed", pa.int64()),
        ("source_log", pa.string()),
        ("software_version", pa.string()),
        ("schema_version", pa.int64()),
        ("dt", pa.float64()),
        ("d_s", pa.float64()),
        ("delta", pa.float64()),
        ("start_time", pa.timestamp("ns", tz="UTC")),
        *[(k, pa.int64()) for k in INT_METRICS],
        *[(k, pa.float64()) for k in FLOAT_METRICS],
        ("settings_json", pa.string()),
        ("metrics_json", pa.string()),
    ]
)
"""The one schema of every file in ``runs/`` (so any reader can concatenate them)."""


@dataclass(frozen=True)
class ExportedRun:
    """What `export_run` wrote for one log."""

    run: str
    log: Path
    scenario: str
    planner: str
    cycles: int
    cycles_file: Path
    runs_file: Path


def run_id(log: Path) -> str:
    """The stable id of a log in a dataset: ``r`` + 16 hex digits of its SHA-256."""
    return _run_id(_sha256(log))


def _run_id(sha_hex: str) -> str:
    return "r" + sha_hex[:16]


def partition_value(name: str) -> str:
    """A scenario or planner name as a directory-safe hive partition value."""
    value = re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".")
    return value or "unknown"


def cycles_path(out_dir: Path, scenario: str, run: str, planner: str) -> Path:
    return (
        Path(out_dir)
        / CYCLES_DIR
        / f"scenario={partition_value(scenario)}"
        / f"run={run}"
        / f"planner={partition_value(planner)}"
        / PART_NAME
    )


def runs_path(out_dir: Path, run: str) -> Path:
    return Path(out_dir) / RUNS_DIR / f"{run}.parquet"


KEPT_SCHEMA_METADATA = (SchemaKey.JOINT_NAMES.encode(), SchemaKey.SCHEMA_VERSION.encode())
"""Schema metadata a cycles file keeps (not ``birm.source``: it names a path of this machine)."""


def plain_cycles_table(table: pa.Table) -> pa.Table:
    """``read_cycles_arrow``'s table with standard Arrow types only: extension types to their
    storage, dictionaries (``status``) kept, units (field metadata) and joint names kept, and
    no column that clashes with a partition key."""
    columns, fields = [], []
    for f, col in zip(table.schema, table.columns, strict=True):
        if f.name in PARTITION_KEYS:
            continue
        col = _plain(col)
        columns.append(col)
        fields.append(pa.field(f.name, col.type, nullable=f.nullable, metadata=f.metadata))
    meta = {k: v for k, v in (table.schema.metadata or {}).items() if k in KEPT_SCHEMA_METADATA}
    return pa.Table.from_arrays(columns, schema=pa.schema(fields, metadata=meta))


def _plain(col: pa.ChunkedArray) -> pa.ChunkedArray:
    t = col.type
    if isinstance(t, pa.ExtensionType):
        col = pa.chunked_array([c.storage for c in col.chunks], type=t.storage_type)
    return col


def runs_row(
    log: Path, run: str, sha_hex: str | None = None, metrics: dict[str, Any] | None = None
) -> pa.Table:
    """The one-row runs table of ``log`` (see `RUNS_SCHEMA`)."""
    from birm_logs.io.log_reader import read_run

    log = Path(log).absolute()
    info = read_run(log)
    if metrics is None:
        from birm_logs.analysis.metrics import compare_metrics

        metrics = dict(compare_metrics(log))
    settings = dict(info.settings)
    meta = _metadata(log)
    row: dict[str, Any] = {
        "run": run,
        "log": str(log),
        "log_name": log.name,
        "log_bytes": log.stat().st_size,
        "log_sha256": sha_hex,
        "scenario": info.scenario,
        "planner": info.planner,
        "solver": info.solver,
        "mode": _str_or_none(settings.get("mode")),
        "seed": _int_or_none(settings.get("seed")),
        "source_log": _str_or_none(settings.get("source_log")),
        "software_version": info.software_version,
        "schema_version": _schema_version(meta),
        "dt": float(info.dt),
        "d_s": _float_or_none(info.d_s),
        "delta": _float_or_none(info.delta),
        "start_time": _start_time_ns(meta),
        "settings_json": json.dumps(settings, sort_keys=True, default=str),
        "metrics_json": json.dumps(_jsonable(metrics), sort_keys=True),
    }
    for k in INT_METRICS:
        row[k] = _int_or_none(metrics.get(k))
    for k in FLOAT_METRICS:
        row[k] = _float_or_none(metrics.get(k))
    return pa.Table.from_pylist([row], schema=RUNS_SCHEMA)


def export_run(log: Path, out_dir: Path) -> ExportedRun:
    """Write (or replace) one log's cycles file and runs row in the dataset ``out_dir``."""
    import pyarrow.parquet as pq

    from birm_logs.analysis.cycle_table import read_cycles_arrow
    from birm_logs.io.log_reader import read_run
    from birm_logs.io.outputs import atomic_output, refuse_inputs_as_outputs

    log = Path(log).absolute()
    out_dir = Path(out_dir).absolute()
    sha = _sha256(log)
    rid = _run_id(sha)
    info = read_run(log)
    cycles = plain_cycles_table(read_cycles_arrow(log))
    row = runs_row(log, rid, sha)
    cpath = cycles_path(out_dir, info.scenario, rid, info.planner)
    rpath = runs_path(out_dir, rid)
    refuse_inputs_as_outputs([log], [cpath, rpath])
    try:
        with atomic_output(cpath) as tmp:
            pq.write_table(cycles, tmp, compression="zstd")
        _remove_stale(out_dir, rid, keep=cpath)
        with atomic_output(rpath) as tmp:
            pq.write_table(row, tmp, compression="zstd")
    except OSError as exc:
        raise LogError(f"cannot write the dataset {out_dir}: {exc.strerror or exc}", log) from None
    return ExportedRun(rid, log, info.scenario, info.planner, cycles.num_rows, cpath, rpath)


def export_dataset(
    logs: Sequence[Path],
    out_dir: Path,
    *,
    workers: int = 1,
    scheduler: Any = None,
    progress: Any = None,
) -> list[ExportedRun]:
    """Export ``logs`` into the dataset ``out_dir`` (created; existing runs of other logs are
    left untouched). One task per log on the backend of `birm_logs.runs.task_executor.map_tasks`
    (``workers``/``scheduler``); ``progress(done, total)`` per log. Raises FleetError when some
    logs failed (after the others were written). Copies of one log have one run id: they are
    one run, and the runs row names the copy exported last."""
    from birm_logs.runs.task_executor import map_tasks

    out_dir = Path(out_dir).absolute()
    paths = [Path(p).absolute() for p in logs]
    for p in paths:
        if not p.is_file():
            raise LogError("no such log", p)
    (out_dir / CYCLES_DIR).mkdir(parents=True, exist_ok=True)
    (out_dir / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    return map_tasks(
        _export_task,
        [(p, out_dir) for p in dict.fromkeys(paths)],
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        label="birm-export",
    )


def _export_task(item: tuple[Path, Path]) -> ExportedRun:
    return export_run(*item)


def _remove_stale(out_dir: Path, rid: str, keep: Path) -> None:
    """Files of run ``rid`` other than ``keep`` (an older export under other partition names)."""
    for f in (out_dir / CYCLES_DIR).glob(f"*/run={rid}/*/*.parquet"):
        if f != keep:
            f.unlink(missing_ok=True)


def _sha256(log: Path) -> str:
    h = hashlib.sha256()
    try:
        with open(log, "rb") as f:
            while block := f.read(1 << 20):
                h.update(block)
    except OSError as exc:
        raise LogError(f"cannot read: {exc.strerror or exc}", log) from None
    return h.hexdigest()


def _metadata(log: Path) -> dict[str, str]:
    """The ``birm.run`` metadata record (empty when the mcap reader cannot find it)."""
    try:
        from mcap.reader import make_reader

        from birm_logs.format.names import Metadata

        with open(log, "rb") as f:
            for m in make_reader(f).iter_metadata():
                if m.name == Metadata.RUN:
                    return dict(m.metadata)
    except Exception:
        return {}
    return {}


def _start_time_ns(meta: dict[str, str]) -> int | None:
    from birm_logs.format.names import RunKey

    value = meta.get(RunKey.START_TIME_NS)
    try:
        return int(value) if value is not None else None
    except ValueError:
        return None


def _schema_version(meta: dict[str, str]) -> int | None:
    from birm_logs.format.names import SCHEMA_VERSION, RunKey

    value = meta.get(RunKey.SCHEMA_VERSION)
    try:
        return int(value) if value is not None else SCHEMA_VERSION
    except ValueError:
        return None


def _int_or_none(v: Any) -> int | None:
    if isinstance(v, bool) or v is None:
        return None
    if isinstance(v, int):
        return v
    if isinstance(v, float) and math.isfinite(v) and v == int(v):
        return int(v)
    return None


def _float_or_none(v: Any) -> float | None:
    if isinstance(v, bool) or v is None:
        return None
    if isinstance(v, int | float):
        return float(v)
    return None


def _str_or_none(v: Any) -> str | None:
    return None if v is None else str(v)


def _jsonable(metrics: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        if hasattr(v, "item"):  # numpy scalar
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            v = None if math.isnan(v) else ("inf" if v > 0 else "-inf")
        out[k] = v if isinstance(v, str | int | float | bool | None) else str(v)
    return out
