"""Logs side by side on one time base: each log's per-cycle series matched to the first log's
cycles by time since its first cycle (``pandas.merge_asof``, nearest stamp), so runs recorded at
different rates or with jitter line up by when, not by cycle index."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from birm_logs.viz.log_summary import LogSummary

ALIGNED_SERIES = ("kinetic_energy", "tracking_error", "clearance")
"""The per-cycle series compared side by side (J, m, m)."""
TIME_COLUMN = "t_elapsed"


def _frame(s: LogSummary) -> pd.DataFrame:
    data = {TIME_COLUMN: s.elapsed()} | {name: s.col(name) for name in ALIGNED_SERIES}
    return pd.DataFrame(data).sort_values(TIME_COLUMN, kind="stable")


def align_by_time(summaries: Sequence[LogSummary]) -> pd.DataFrame:
    """One row per (bucket of) cycle(s) of the first log: ``t_elapsed`` (s since its first
    cycle), then ``<label>:<series>`` of every log at its nearest stamp within half the larger
    of the two logs' periods (the bucket width when the report envelope buckets a long log);
    empty (NaN) where a log has no cycle that close (it is shorter, or has a gap)."""
    base = _frame(summaries[0])[[TIME_COLUMN]]
    out = base.copy()
    base_step = summaries[0].model.dt * summaries[0].bucket
    for s in summaries:
        other = _frame(s).rename(columns={n: f"{s.label}:{n}" for n in ALIGNED_SERIES})
        tolerance = 0.5 * max(base_step, s.model.dt * s.bucket)
        merged = pd.merge_asof(
            base, other, on=TIME_COLUMN, direction="nearest", tolerance=tolerance
        )
        out = pd.concat([out, merged.drop(columns=TIME_COLUMN)], axis=1)
    return out


def write_by_time_csv(summaries: Sequence[LogSummary], path: Path) -> None:
    align_by_time(summaries).to_csv(path, index=False, float_format="%.9g")
