"""The cycles table users read (`birm_logs.read_cycles`, Parquet export, the dataset): the
logged columns, plus what the analysis computes per cycle from the measured data and the
logged URDF, so a query on the table agrees with `birm compare`:

- ``kinetic_energy`` (J): K_k = ½ q̇_kᵀM(q_k)q̇_k of the measured state, the series behind
  `kinetic_energy_mean` (the planner's logged value, of its command, is ``ke_command``);
- ``tracking_error`` (m): ‖x_ref(t_k) − FK(q_k)‖, null where undefined (first cycle, after a gap,
  or no reference logged);
- ``clearance`` (m): the recomputed minimum robot–obstacle distance, null without obstacles;
- ``timestamp`` (timestamp[ns, UTC]): the wall clock of t, from the run's ``start_time_ns``.

Undefined values are null, never NaN or 0. A log whose run description or URDF the analysis
cannot use (damaged, or a model pinocchio cannot build) keeps the logged columns; the derived
ones are then null and the schema metadata ``birm.derived_unavailable`` says why.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from birm_logs.analysis.logged_model import LoggedModel, logged_model, needed_columns
from birm_logs.analysis.measured_columns import (
    MODEL_CACHE_SIZE,
    KeptValues,
    kept_model,
    kernel_columns,
    model_key,
)
from birm_logs.analysis.metrics import DEFAULT_CHUNK_ROWS, frame_chunks
from birm_logs.analysis.series import iter_series
from birm_logs.errors import LogError
from birm_logs.format.run_metadata import start_time_ns
from birm_logs.format.units import UNIT_KEY, column_unit
from birm_logs.io import log_reader
from birm_logs.io.log_file import LogFile
from planner.errors import PlannerError
from planner.planners.cycle_record import RunInfo

DERIVED = ("kinetic_energy", "tracking_error", "clearance")
TIMESTAMP = "timestamp"
UNAVAILABLE_KEY = b"birm.derived_unavailable"
MAX_T_S = 4.0e9
"""Largest |t| (s) given a timestamp (int64 ns from the start time must not overflow)."""


RunRecords = tuple[dict[str, str] | None, dict[str, bytes]]

_runs: KeptValues[tuple[Any, ...], tuple[RunInfo, str | None]] = KeptValues(MODEL_CACHE_SIZE)


def _run_info(log: LogFile, records: RunRecords) -> tuple[RunInfo, str | None]:
    """`log_reader.log_run` of the run records read, with its model's key
    (`measured_columns.model_key`): a description parsed before from the same records is kept
    (what it says depends on nothing else, and nothing changes it: it is never handed out; one
    that fails is parsed again, so its error names its log)."""
    meta, atts = records

    def parse() -> tuple[RunInfo, str | None]:
        info = log_reader.run_of_records(log.path, meta, atts)
        return info, model_key(info)

    return _runs.get((None if meta is None else tuple(meta.items()), tuple(atts.items())), parse)


def clear_run_cache() -> None:
    """Forget every kept run description (with `measured_columns.clear_model_cache`: what a
    process's first read of a log pays, for the benchmark)."""
    _runs.clear()


def _measured(
    table: pa.Table, log: LogFile, records: RunRecords | LogError
) -> tuple[dict[str, np.ndarray], str | None]:
    n = table.num_rows
    empty = {name: np.full(n, np.nan) for name in DERIVED}
    if isinstance(records, LogError):
        return empty, str(records)
    try:
        info, key = _run_info(log, records)
    except (LogError, PlannerError) as exc:
        return empty, str(exc)
    model = kept_model(key, info)
    if isinstance(model, str):  # the model cannot be built: why
        return empty, model
    fast = None
    if model.kernel is not None:
        try:
            fast = kernel_columns(model.kernel, model.n, float(info.dt), table)
        except (PlannerError, ValueError, ArithmeticError):
            fast = None  # the reference path says what is wrong
    if fast is not None:
        return fast, None
    try:
        # the reference's own model: it holds pinocchio's data, which is not to be shared
        return measured_reference(logged_model(info), table), None
    except (PlannerError, ValueError, ArithmeticError) as exc:
        # values no model can take (e.g. |q| ~ 1e308): the logged columns still read
        return empty, f"the measured series cannot be computed: {exc}"


def measured_reference(lm: LoggedModel, table: pa.Table) -> dict[str, np.ndarray]:
    """The measured columns through the analysis's own per-chunk series (pinocchio per cycle,
    the vectorised distances): what `measured_columns` computes faster, and the path for what
    it does not handle."""
    keep = [c for c in needed_columns(lm.n) if c in table.column_names]
    df = table.select(keep).to_pandas()
    parts: dict[str, list[np.ndarray]] = {name: [] for name in DERIVED}
    for s, _ in iter_series(lm, frame_chunks(df, DEFAULT_CHUNK_ROWS)):
        for name in DERIVED:
            parts[name].append(getattr(s, name))
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}


def _nullable(values: np.ndarray) -> pa.Array:
    """Finite values, null elsewhere (NaN: undefined; inf: nothing to measure)."""
    return pa.array(values, mask=~np.isfinite(values))


def _field(name: str, typ: pa.DataType) -> pa.Field:
    unit = column_unit(name, ())
    return pa.field(name, typ, metadata={UNIT_KEY: unit.encode()} if unit else None)


_TIMESTAMP_FIELD = pa.field(TIMESTAMP, pa.timestamp("ns", tz="UTC"))
_DERIVED_FIELDS = tuple(_field(name, pa.float64()) for name in DERIVED)


def with_derived(table: pa.Table, path: str | Path) -> pa.Table:
    """``table`` (the logged cycles of ``path``, as `birm_logs.io.log_reader`
    .read_cycles_arrow) with ``timestamp`` after ``t`` and the measured series at the end."""
    with LogFile(path) as log:
        return _with_derived(table, log)


def _with_derived(table: pa.Table, log: LogFile) -> pa.Table:
    t = table.column("t").to_numpy()
    records: RunRecords | LogError
    try:  # read once: the start time and the run description
        records = log.run_records()
        start: int | None = start_time_ns(records[0] or {})
        reason = None
    except LogError as exc:  # a damaged run record: the cycles still read
        records, start, reason = exc, None, str(exc)
    ok = np.isfinite(t) & (np.abs(t) < MAX_T_S) & (start is not None)
    ns = np.round(np.where(ok, t, 0.0) * 1e9).astype(np.int64) + (start or 0)
    stamps = pa.array(ns, _TIMESTAMP_FIELD.type, mask=~ok)
    values, why = _measured(table, log, records)
    reason = reason or why
    meta = dict(table.schema.metadata or {})
    if reason is not None:
        meta[UNAVAILABLE_KEY] = reason.encode()
    # the columns added to the table (~35 us; a table made anew from its ~60 columns and
    # fields as Python lists: ~0.14 ms)
    out = table.add_column(1, _TIMESTAMP_FIELD, stamps)
    for name, f in zip(DERIVED, _DERIVED_FIELDS, strict=True):
        out = out.append_column(f, _nullable(values[name]))
    return out.replace_schema_metadata(meta)


def read_cycles_arrow(path: str | Path) -> pa.Table:
    """One row per cycle: the logged columns (``t``, ``index``, ``q_0`` … ``q_{n-1}`` for the n
    joints of the log's URDF, …, ``ke_command``), ``timestamp`` and the measured
    ``kinetic_energy``, ``tracking_error``, ``clearance`` (see the module docs). Each field
    carries its SI unit as metadata ``{"unit": ...}``; the schema metadata
    ``birm.joint_names`` names the joints in column order."""
    with LogFile(path) as log:  # opened once: its summary is parsed once
        return _with_derived(log_reader.log_cycles_arrow(log), log)


def read_cycles(path: str | Path) -> pd.DataFrame:
    """`read_cycles_arrow` as a DataFrame; list columns hold numpy arrays, ``status`` is a
    categorical of ok / relaxed / infeasible / error (unspecified / unknown if a writer
    left it unset or used a newer value), undefined measured values NaN."""
    return read_cycles_arrow(path).to_pandas()


def export_parquet(path: str | Path, out: str | Path) -> Path:
    """Write `read_cycles_arrow` of ``path`` to the Parquet file ``out`` (zstd), with the run
    description in the file's key-value metadata (``birm.run.*``). Returns ``out``."""
    return log_reader.export_parquet(path, out, read_cycles_arrow(path))
