"""A ke-plan log's plan figures (`birm compare`, `birm info`): counted from its cycles' plan
states and its `replan` events, checked against the log itself; other logs have none."""

from __future__ import annotations

import json
import re
from pathlib import Path

from typer.testing import CliRunner

import birm_logs
from birm_logs.analysis import metric_spec
from birm_logs.analysis.metrics import compare_metrics
from birm_logs.analysis.plan_metrics import plan_metrics, replan_events
from cli.app import app

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
KE_PLAN = SAMPLES / "bridge-i.ke-plan.drift-0.1.mcap"
KE_ALM = SAMPLES / "bridge-i.ke-alm.mcap"
PLAN_KEYS = [m.key for m in metric_spec.PLAN_METRICS]


def test_a_ke_plan_log_counts_its_plan_states_and_replans() -> None:
    row = compare_metrics(KE_PLAN)
    assert list(row)[-len(PLAN_KEYS) :] == PLAN_KEYS
    cycles = birm_logs.read_cycles(KE_PLAN)
    for state in ("ok", "none", "stale", "failed"):
        assert row[f"plan_{state}_cycles"] == int((cycles["plan_status"] == state).sum())
    assert sum(row[f"plan_{s}_cycles"] for s in ("ok", "none", "stale", "failed")) == len(cycles)
    texts = birm_logs.read_events(KE_PLAN)["text"]
    events = [json.loads(t.removeprefix("replan ")) for t in texts if t.startswith("replan ")]
    assert row["replans"] == len(events) > 0
    assert row["replans_accepted"] == sum(e["accepted"] for e in events)
    assert row["replans_accepted"] + row["replans_rejected"] == row["replans"]
    # every accepted re-plan is a new plan version in the cycles
    assert int(cycles["plan_version"].max()) == 1 + row["replans_accepted"]
    assert row["replan_solve_time_max"] == max(e["solve_time_s"] for e in events)
    assert plan_metrics(KE_PLAN) == {k: row[k] for k in PLAN_KEYS}


def test_a_log_without_a_plan_layer_has_no_plan_keys() -> None:
    assert plan_metrics(KE_ALM) == {}
    assert not set(PLAN_KEYS) & set(compare_metrics(KE_ALM))


def test_only_readable_replan_events_count() -> None:
    texts = ['replan {"accepted": true}', "replan {broken", "recording started", None, "replan 3"]
    assert replan_events(texts) == [{"accepted": True}]


def test_info_and_compare_show_the_plan_figures() -> None:
    runner = CliRunner()
    info = runner.invoke(app, ["info", str(KE_PLAN)])
    assert info.exit_code == 0, info.output
    row = compare_metrics(KE_PLAN)
    assert f"ok {row['plan_ok_cycles']}, none 0, stale 0, failed 0" in info.output
    # the label column is as wide as the longest label (a log with more channels has longer ones)
    replans = rf"^re-plans +{row['replans']} \({row['replans_accepted']} accepted"
    assert re.search(replans, info.output, re.MULTILINE)
    plain = runner.invoke(app, ["info", str(KE_ALM)])
    assert plain.exit_code == 0 and "re-plans" not in plain.output
    # the table has the plan rows even when the first log has none
    table = runner.invoke(app, ["compare", str(KE_ALM), str(KE_PLAN)])
    assert table.exit_code == 0, table.output
    assert "replans_accepted" in table.output and "plan_ok_cycles" in table.output
