"""What a log of a planner with a plan layer (`ke-plan`) says about its plan: how many cycles
followed a plan and how many ran without one (`plan_status`), and the re-plans (the `replan
{json}` events: accepted, rejected, solve times). A log without plan fields has none of these.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from birm_logs.analysis.metric_spec import PLAN_METRICS
from birm_logs.format.names import PLAN_STATUS_NAMES, REPLAN_EVENT_PREFIX

PLAN_STATES = tuple(name for name in PLAN_STATUS_NAMES.values() if name)
"""ok, none, stale, failed (the names the log's PlanStatus values stand for)."""


class PlanCounter:
    """Counts plan states over the chunks of one log (DataFrames with a `plan_status` column,
    as `birm_logs.read_cycles`), and adds the re-plan events."""

    def __init__(self) -> None:
        self.counts = dict.fromkeys(PLAN_STATES, 0)
        self.seen = False

    def counted(self, chunk: pd.DataFrame) -> pd.DataFrame:
        """`chunk`, after counting its plan states (for use inside a chunk pipeline)."""
        if "plan_status" in chunk:
            for name, count in chunk["plan_status"].astype(str).value_counts().items():
                if name in self.counts:
                    self.counts[name] += int(count)
                    self.seen = True
        return chunk

    def result(self, event_texts: Iterable[object]) -> dict[str, Any]:
        """`plan_<state>_cycles` for every plan state, `replans`, `replans_accepted`,
        `replans_rejected`, `replan_solve_time_p50` and `_max` (s, None without re-plans);
        an empty dict when no chunk had a plan state (a planner without a plan layer)."""
        if not self.seen:
            return {}
        replans = replan_events(event_texts)
        times = [float(r["solve_time_s"]) for r in replans if _finite(r.get("solve_time_s"))]
        accepted = sum(r.get("accepted") is True for r in replans)
        out: dict[str, Any] = {f"plan_{k}_cycles": v for k, v in self.counts.items()}
        out |= {
            "replans": len(replans),
            "replans_accepted": accepted,
            "replans_rejected": len(replans) - accepted,
            "replan_solve_time_p50": float(np.percentile(times, 50)) if times else None,
            "replan_solve_time_max": max(times) if times else None,
        }
        return {m.key: out[m.key] for m in PLAN_METRICS}


def plan_metrics(path: str | Path) -> dict[str, Any]:
    """PlanCounter.result of the log at `path` (an empty dict without plan fields)."""
    from birm_logs.io.log_reader import iter_cycles_arrow, read_events

    counter = PlanCounter()
    for table in iter_cycles_arrow(path):
        if "plan_status" in table.column_names:
            counter.counted(table.select(["plan_status"]).to_pandas())
    return counter.result(read_events(path)["text"]) if counter.seen else {}


def replan_events(texts: Iterable[object]) -> list[dict[str, Any]]:
    """The JSON objects of the `replan {json}` event texts (others, and unreadable ones, are
    skipped: an event's text is free-form for every other writer)."""
    out = []
    for text in texts:
        if not isinstance(text, str) or not text.startswith(REPLAN_EVENT_PREFIX):
            continue
        try:
            value = json.loads(text[len(REPLAN_EVENT_PREFIX) :])
        except ValueError:
            continue
        if isinstance(value, dict):
            out.append(value)
    return out


def _finite(x: object) -> bool:
    return isinstance(x, int | float) and math.isfinite(float(x))
