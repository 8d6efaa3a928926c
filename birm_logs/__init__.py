"""birm_logs: MCAP recording and reading of birm runs.

Public API::

    RunInfo(urdf=..., dt=..., limits=...)                  # what a log carries once
    CycleRecord(t=..., index=..., q=..., dq=..., ...)        # one control cycle
    Recorder(path, run_info, *, flush_interval_s=1.0, ...)   # the planner's CycleSink
    compare(path) -> dict                                    # the metrics of `birm compare --json`
    read_cycles(path) -> pandas.DataFrame     # logged columns + measured kinetic_energy, ...
    read_cycles_arrow(path) -> pyarrow.Table  # the same, units as field metadata
    iter_cycles(path) -> Iterator[CycleRecord]
    iter_cycles_arrow(path) -> Iterator[pyarrow.Table]   # bounded-memory pieces, logged only
    read_run(path) -> RunInfo
    read_events(path) -> pandas.DataFrame
    export_parquet(path, out) -> Path
    check(path) -> CheckReport
    recover(path, out) -> RecoverReport
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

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

if TYPE_CHECKING:
    from birm_logs.analysis.cycle_table import export_parquet, read_cycles, read_cycles_arrow
    from birm_logs.io.integrity import CheckReport, Problem, check
    from birm_logs.io.log_reader import iter_cycles, iter_cycles_arrow, read_events, read_run
    from birm_logs.io.recorder import Recorder
    from birm_logs.io.recovery import RecoverReport, recover
    from planner.planners.cycle_record import CycleRecord, RunInfo

_LAZY: dict[str, str] = {
    **dict.fromkeys(
        ("export_parquet", "read_cycles", "read_cycles_arrow"), "birm_logs.analysis.cycle_table"
    ),
    **dict.fromkeys(("CheckReport", "Problem", "check"), "birm_logs.io.integrity"),
    **dict.fromkeys(
        ("iter_cycles", "iter_cycles_arrow", "read_events", "read_run"), "birm_logs.io.log_reader"
    ),
    "Recorder": "birm_logs.io.recorder",
    **dict.fromkeys(("RecoverReport", "recover"), "birm_logs.io.recovery"),
    **dict.fromkeys(("CycleRecord", "RunInfo"), "planner.planners.cycle_record"),
}
"""Where each public name lives, imported on first use (PEP 562): importing the package, as
every `birm` command does for its errors, no longer loads pandas, pyarrow, scipy and numba
(~1.4 s of a `birm --version` of 2.3 s)."""


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__version__ = VERSION


def compare(path: str | Path) -> dict[str, Any]:
    """The metrics of one log, as one object of ``birm compare --json`` (keys, units and order
    of birm_logs/analysis/metric_spec.py; undefined values None). Computed from the logged
    data with the logged URDF, never from a planner's own claims."""
    from birm_logs.analysis.metrics import compare_metrics

    return compare_metrics(path)


__all__ = [
    "SCHEMA_VERSION",
    "CheckReport",
    "CorruptChunkError",
    "CorruptLogError",
    "CycleRecord",
    "LogError",
    "MissingChannelError",
    "NotBirmLogError",
    "NotMcapError",
    "Problem",
    "RecordError",
    "Recorder",
    "RecorderClosedError",
    "RecoverReport",
    "RunInfo",
    "SchemaVersionError",
    "TruncatedLogError",
    "check",
    "compare",
    "export_parquet",
    "iter_cycles",
    "iter_cycles_arrow",
    "read_cycles",
    "read_cycles_arrow",
    "read_events",
    "read_run",
    "recover",
]
