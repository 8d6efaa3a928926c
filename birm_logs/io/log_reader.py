"""Reading birm logs: pandas / Arrow tables, streaming records, the run description.

All readers are strict: a file that is truncated, fails a CRC, or is not a birm log of a
supported schema version raises a ``LogError`` subclass (``recover`` is the lenient path).
Cycles are returned in file order, which the recorder writes in index order.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pyarrow as pa
from google.protobuf.message import DecodeError

from birm_logs.errors import CorruptLogError, LogError, NotBirmLogError
from birm_logs.format.names import Attachment, Metadata
from birm_logs.format.proto import cycle_pb2
from birm_logs.format.run_metadata import parse_run, start_time_ns
from birm_logs.io import cycle_schema
from birm_logs.io.cycle_columns import (
    Joints,
    NameTable,
    columns_to_arrow,
    is_field_log,
    iter_columns,
    log_joints,
    parts_to_arrow,
    records,
)
from birm_logs.io.direct_columns import direct_table
from birm_logs.io.log_file import LogFile
from birm_logs.io.table_fields import clear_kept_fields
from birm_logs.mcap import summary_records
from planner.planners.cycle_record import CycleRecord, RunInfo


def clear_kept(*, summaries_only: bool = False) -> None:
    """Forget what reads keep for the next (the summaries' records; unless ``summaries_only``,
    also the embedded schemas that agreed and the tables' fields): what a process's first read
    pays (``summaries_only``: a read of another log of the same writer and robot), for the
    benchmark."""
    summary_records.clear()
    if not summaries_only:
        cycle_schema.clear_kept()
        clear_kept_fields()


def read_cycles_arrow(path: str | Path) -> pa.Table:
    """One row per cycle: ``t``, ``index``, ``q_0`` … ``q_{n-1}`` (n: the joints of the log's
    URDF, whose names are the schema metadata ``birm.joint_names``), … (see the module docs).
    A field log (``birm import``) has only its measured columns (``columns_to_arrow``)."""
    with LogFile(path) as log:
        return log_cycles_arrow(log)


def log_cycles_arrow(log: LogFile) -> pa.Table:
    """``read_cycles_arrow`` of an open log: a usual log in one pass into its columns
    (birm_logs/io/direct_columns.py), any other the general way (`general_cycles_arrow`)."""
    joints = log_joints(log)
    table = direct_table(log, joints)
    return general_cycles_arrow(log, joints) if table is None else table


def general_cycles_arrow(log: LogFile, joints: Joints | None) -> pa.Table:
    """``read_cycles_arrow`` of an open log through the general parser (per chunk, the protobuf
    runtime for what it does not read), which reads every log and judges every damage."""
    names = NameTable()
    parts = list(iter_columns(log, names, per_chunk=True))
    return parts_to_arrow(
        parts, names, log.path, log.schema_version, joints, measured_only=is_field_log(log)
    )


def read_cycles(path: str | Path) -> pd.DataFrame:
    """One row per cycle as a DataFrame; list columns hold numpy arrays, ``status`` is a
    categorical of ok / relaxed / infeasible / error (unspecified / unknown if a writer
    left it unset or used a newer value)."""
    return read_cycles_arrow(path).to_pandas()


def iter_cycles_arrow(path: str | Path) -> Iterator[pa.Table]:
    """Stream the cycles table in consecutive pieces (one per few MB of chunks, bounded
    memory), each with the columns of ``read_cycles_arrow``; concatenated, they equal it
    (except that a ragged vector field may be wider in some pieces than in others)."""
    names = NameTable()
    with LogFile(path) as log:
        joints = log_joints(log)
        measured_only = is_field_log(log)
        for cols in iter_columns(log, names):
            yield columns_to_arrow(
                cols, names, log.path, log.schema_version, joints, measured_only=measured_only
            )


def iter_cycles(path: str | Path) -> Iterator[CycleRecord]:
    """Stream the cycles as ``CycleRecord`` a batch of chunks at a time (bounded memory).
    Damage is raised when the stream reaches it, after the cycles before it."""
    names = NameTable()
    with LogFile(path) as log:
        joints = log_joints(log)
        for cols in iter_columns(log, names):
            yield from records(cols, names, log.path, joints)


def read_run(path: str | Path) -> RunInfo:
    """The run description: ``birm.run`` metadata plus the robot.urdf and scenario.toml
    attachments, as a ``planner.planners.cycle_record.RunInfo``."""
    with LogFile(path) as log:
        return log_run(log)


def log_run(log: LogFile) -> RunInfo:
    """``read_run`` of an open log (read tolerantly, the records before a cut count)."""
    return run_of_records(log.path, *log.run_records())


def run_of_records(
    path: str | Path | None, meta: dict[str, str] | None, atts: dict[str, bytes]
) -> RunInfo:
    """`log_run` of the run records ``LogFile.run_records`` gave (of the log at ``path``)."""
    if meta is None:
        raise NotBirmLogError(f"no {Metadata.RUN} metadata record", path)
    if Attachment.URDF not in atts:
        raise NotBirmLogError(f"no {Attachment.URDF} attachment", path)
    try:
        urdf = atts[Attachment.URDF].decode("utf-8")
        # a log of a loop that is not a birm planner may have no scenario
        scenario = atts.get(Attachment.SCENARIO, b"").decode("utf-8")
    except UnicodeDecodeError:
        raise CorruptLogError("an attachment is not UTF-8 text", path) from None
    return parse_run(meta, urdf, scenario, path)


def read_events(path: str | Path) -> pd.DataFrame:
    """The /birm/event messages: columns t, index, level, text."""
    events: list[bytes] = []
    names = NameTable()
    with LogFile(path) as log:
        for cc in log.chunk_contents(cycles_only=True, reuse_buffers=True):
            names.update(cc.names, log.path)
            events.extend(cc.events)
    rows = []
    levels = {
        v.number: v.name.removeprefix("LEVEL_").lower()
        for v in cycle_pb2.Event.Level.DESCRIPTOR.values
    }
    for p in events:
        try:
            e = cycle_pb2.Event.FromString(p)
        except DecodeError:
            raise CorruptLogError("a birm.Event does not parse", path) from None
        rows.append(
            {"t": e.t, "index": e.index, "level": levels.get(e.level, "unknown"), "text": e.text}
        )
    return pd.DataFrame(rows, columns=["t", "index", "level", "text"])


def read_start_time_ns(path: str | Path) -> int:
    """The wall clock (ns since the epoch, UTC) of the log's t = 0 (``birm.run``
    ``start_time_ns``; 0 when the log does not say)."""
    with LogFile(path) as log:
        return log_start_time_ns(log)


def log_start_time_ns(log: LogFile) -> int:
    """``read_start_time_ns`` of an open log."""
    meta, _ = log.run_records()
    return start_time_ns(meta or {})


def export_parquet(path: str | Path, out: str | Path, table: pa.Table | None = None) -> Path:
    """Write the cycles table of ``path`` (or ``table``, read from it) to the Parquet file
    ``out`` (zstd), with the run description in the file's key-value metadata
    (``birm.run.*``). Returns ``out``."""
    import pyarrow.parquet as pq

    from birm_logs.io.outputs import atomic_output, refuse_inputs_as_outputs

    refuse_inputs_as_outputs([path], [out])
    table = read_cycles_arrow(path) if table is None else table
    meta = dict(table.schema.metadata or {})
    with LogFile(path) as log:
        log_run(log)  # a missing or broken run description is refused, as by every reader
        run, _ = log.run_records()
    for k, v in (run or {}).items():
        meta[f"birm.run.{k}".encode()] = v.encode()
    table = table.replace_schema_metadata(meta)
    out = Path(out)
    try:
        with atomic_output(out) as tmp:
            pq.write_table(table, tmp, compression="zstd")
    except OSError as exc:
        raise LogError(f"cannot write {out}: {exc.strerror or exc}", path) from None
    return out
