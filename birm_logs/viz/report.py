"""`birm report`: the paper's Fig. 6(b), 7, 8(b), 8(c) for a set of logs, and the metrics table.

Each log is read once, in chunks (`analysis.iter_log_chunks`); the same pass feeds the compare
metrics and a min/max envelope of the per-cycle series, so memory is bounded however long a log
is. Plots of a log longer than ENVELOPE_BUCKETS cycles draw, for each of ENVELOPE_BUCKETS
consecutive buckets of cycles, the minimum and the maximum of the bucket (so peaks, e.g. a limit
violation, stay visible); the paths of Fig. 6(b) use the first cycle of each bucket. Shorter logs
are drawn cycle by cycle.

The time series are drawn against t − t₀ in seconds (``x_axis="index"``: the paper's discrete
point index k), and ``series_by_time.csv`` puts every log's kinetic energy, tracking error and
clearance beside the first log's, matched by time (birm_logs.viz.by_time), so runs at different
rates compare side by side.

Figures are sized for an IEEE column (3.5 in; Fig. 7 spans both columns), 8-pt text, and written
as PNG (300 dpi) and PDF with the Agg backend (no display needed).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from birm_logs.analysis.metrics import DEFAULT_CHUNK_ROWS
from birm_logs.io.outputs import atomic_output, refuse_inputs_as_outputs
from birm_logs.viz.by_time import write_by_time_csv
from birm_logs.viz.figures import FIGURE_FORMATS, FIGURES, write_figures
from birm_logs.viz.log_summary import LogSummary, summarize_log
from birm_logs.viz.metrics_table import metrics_markdown, write_metrics_csv

TABLES = ("metrics.md", "metrics.csv", "series_by_time.csv")


def report_files(out_dir: str | Path) -> list[Path]:
    """Every file `write_report` writes into ``out_dir``."""
    out = Path(out_dir)
    return [out / f"{s}.{e}" for s in FIGURES for e in FIGURE_FORMATS] + [out / t for t in TABLES]


def _labels(summaries: list[LogSummary]) -> None:
    names = [s.label for s in summaries]
    for s in summaries:
        if names.count(s.label) > 1:
            s.label = f"{s.label} ({s.path.stem})"


def write_report(
    paths: Sequence[str | Path],
    out_dir: str | Path,
    *,
    chunk_rows: int = DEFAULT_CHUNK_ROWS,
    x_axis: str = "time",
) -> list[Path]:
    """Fig. 6(b), 7, 8(b), 8(c) (PNG + PDF; time series against ``x_axis``: ``time`` or
    ``index``), metrics.md / metrics.csv and series_by_time.csv for `paths` into `out_dir`
    (created). Returns the written files."""
    if not paths:
        raise ValueError("write_report needs at least one log")
    out = Path(out_dir)
    refuse_inputs_as_outputs(paths, report_files(out))
    out.mkdir(parents=True, exist_ok=True)
    summaries = [summarize_log(p, chunk_rows=chunk_rows) for p in paths]
    _labels(summaries)
    files = write_figures(summaries, out, x_axis=x_axis)
    rows = [s.metrics for s in summaries]
    md = out / TABLES[0]
    with atomic_output(md) as tmp:
        tmp.write_text(metrics_markdown(rows), encoding="utf-8")
    csv_path = out / TABLES[1]
    with atomic_output(csv_path) as tmp:
        write_metrics_csv(rows, tmp)
    by_time = out / TABLES[2]
    with atomic_output(by_time) as tmp:
        write_by_time_csv(summaries, tmp)
    return [*files, md, csv_path, by_time]
