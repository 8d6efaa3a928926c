"""birm_logs: MCAP recording and reading of birm runs.

Public API::

    Recorder(path, run_info, *, flush_interval_s=1.0, ...)   # the planner's CycleSink
    read_cycles(path) -> pandas.DataFrame
    read_cycles_arrow(path) -> pyarrow.Table
    iter_cycles(path) -> Iterator[CycleRecord]
    iter_cycles_arrow(path) -> Iterator[pyarrow.Table]   # bounded-memory pieces
    read_run(path) -> RunInfo
    read_events(path) -> pandas.DataFrame
    export_parquet(path, out) -> Path
    check(path) -> CheckReport
    recover(path, out) -> RecoverReport
"""

from __future__ import annotations

from birm_logs.errors import (
    CorruptChunkError,
    CorruptLogError,
    LogError,
    MissingChannelError,
    NotBirmLogError,
    NotMcapError,
    RecorderClosedError,
    RecordError,
    SchemaVersionError,
    TruncatedLogError,
)
from birm_logs.format.names import SCHEMA_VERSION, VERSION
from birm_logs.io.integrity import CheckReport, Problem, check
from birm_logs.io.log_reader import (
    export_parquet,
    iter_cycles,
    iter_cycles_arrow,
    read_cycles,
    read_cycles_arrow,
    read_events,
    read_run,
)
from birm_logs.io.recorder import Recorder
from birm_logs.io.recovery import RecoverReport, recover

__version__ = VERSION

__all__ = [
    "SCHEMA_VERSION",
    "CheckReport",
    "CorruptChunkError",
    "CorruptLogError",
    "LogError",
    "MissingChannelError",
    "NotBirmLogError",
    "NotMcapError",
    "Problem",
    "RecordError",
    "Recorder",
    "RecorderClosedError",
    "RecoverReport",
    "SchemaVersionError",
    "TruncatedLogError",
    "check",
    "export_parquet",
    "iter_cycles",
    "iter_cycles_arrow",
    "read_cycles",
    "read_cycles_arrow",
    "read_events",
    "read_run",
    "recover",
]
