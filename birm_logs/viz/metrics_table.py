"""The report's metrics table, as Markdown (the paper's columns) and as CSV (every metric)."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from birm_logs.analysis.metric_spec import REPORT_TABLE

TABLE_COLUMNS: tuple[tuple[str, str, float], ...] = REPORT_TABLE
"""The Markdown table's columns (key, header, scale); the CSV has every metric key."""


def _fmt(value: Any, scale: float) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool) or (isinstance(value, int) and scale == 1.0):
        return str(value)
    if isinstance(value, int | float):
        return f"{float(value) * scale:.4g}"
    return str(value)


def metrics_markdown(rows: Sequence[dict[str, Any]]) -> str:
    header = "| " + " | ".join(h for _, h, _ in TABLE_COLUMNS) + " |"
    sep = "|" + "|".join("---" if k == "planner" else "---:" for k, _, _ in TABLE_COLUMNS) + "|"
    lines = [header, sep]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k), sc) for k, _, sc in TABLE_COLUMNS) + " |")
    notes = (
        "\nComputed from the logged measured joint data with the logged model and limits "
        "(birm_logs.analysis.metrics). Logs: "
        + ", ".join(f"`{Path(str(r['log'])).name}`" for r in rows)
        + ".\n"
    )
    return "\n".join(lines) + "\n" + notes


def write_metrics_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
