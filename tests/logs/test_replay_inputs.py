"""What a replay reads of its log (birm_logs/runs/recorded_runs.py): only the columns it feeds
the planner, with the values the whole table has."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from birm_logs.io.log_reader import read_cycles
from birm_logs.runs import recorded_runs

ROOT = Path(__file__).resolve().parents[2] / "sample_logs"


def test_a_replay_converts_only_the_replayed_columns() -> None:
    log = ROOT / "bridge-i.ke-alm.drift-0.2.mcap"
    _, _, frame, _, _ = recorded_runs._replay_inputs(
        log, "ke-qp", "replay-open-loop", require_cycles=True
    )
    full = read_cycles(log)
    assert "a_rows" in full.columns and "a_rows" not in frame.columns  # the list columns: not read
    assert "ke_command" not in frame.columns
    want = [c for c in full.columns if recorded_runs._replayed(c)]
    assert list(frame.columns) == want
    assert {"t", "index", "q_0", "dq_4", "x_ref_2", "xdot_ref_0", "base_pose_6"} <= set(want)
    for c in want:
        np.testing.assert_array_equal(frame[c].to_numpy(), full[c].to_numpy())
    states = recorded_runs.recorded_states(frame)
    whole = recorded_runs.recorded_states(full)
    for name in ("t", "index", "q", "dq", "x_ref", "xdot_ref", "base_pose"):
        np.testing.assert_array_equal(getattr(states, name), getattr(whole, name))


def test_the_replayed_column_names() -> None:
    assert recorded_runs._replayed("q_10") and recorded_runs._replayed("xdot_ref_1")
    for name in ("dq_cmd_0", "x_0", "xdot_task_0", "q", "plan_velocity_0", "lower_0", "qq_0"):
        assert not recorded_runs._replayed(name)
