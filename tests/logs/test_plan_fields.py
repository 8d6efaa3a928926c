"""The plan fields of a two-layer planner (cycle.proto fields 25–27, re-plan events): written
only by such a planner, read back by the fast and the reference decoders alike."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import birm_logs
from birm_logs.format.cycle_encoder import encode_cycle
from birm_logs.format.names import REPLAN_EVENT_PREFIX
from birm_logs.format.proto import cycle_pb2
from birm_logs.testing import synthetic_cycles, synthetic_run_info

STATUSES = ["ok", "ok", "none", "stale", "failed", "ok"]


def _plan_cycles(n: int) -> list[object]:
    out = []
    for k, rec in enumerate(synthetic_cycles(n)):
        rec.plan_status = STATUSES[k % len(STATUSES)]
        rec.plan_version = 0 if rec.plan_status != "ok" else 1 + k // 7
        rec.plan_velocity = (
            np.full(5, np.nan) if rec.plan_status != "ok" else np.arange(5) * 0.01 + k
        )
        if k == 3:
            rec.plan_events = [json.dumps({"version": 2, "accepted": True, "solve_time_s": 0.5})]
        out.append(rec)
    return out


def test_a_planner_without_a_plan_layer_writes_the_same_bytes_as_before() -> None:
    rec = next(synthetic_cycles(1))
    data = encode_cycle(rec, b"", b"")
    msg = cycle_pb2.Cycle.FromString(data)
    assert max(f.number for f, _ in msg.ListFields()) <= 24  # no plan field at all


def test_plan_fields_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "plan.mcap"
    cycles = _plan_cycles(40)
    with birm_logs.Recorder(path, synthetic_run_info("ke-plan")) as rec:
        for c in cycles:
            rec.write(c)  # type: ignore[arg-type]
    df = birm_logs.read_cycles(path)
    assert df["plan_status"].tolist() == [c.plan_status for c in cycles]  # type: ignore[attr-defined]
    assert df["plan_version"].tolist() == [c.plan_version for c in cycles]  # type: ignore[attr-defined]
    got = df[[f"plan_velocity_{i}" for i in range(5)]].to_numpy()
    want = np.array([c.plan_velocity for c in cycles])  # type: ignore[attr-defined]
    np.testing.assert_array_equal(got, want)  # NaN where no plan was usable
    back = list(birm_logs.iter_cycles(path))
    assert [r.plan_status for r in back] == df["plan_status"].tolist()
    np.testing.assert_array_equal(np.array([r.plan_velocity for r in back]), want)
    events = birm_logs.read_events(path)
    texts = [t for t in events["text"] if t.startswith(REPLAN_EVENT_PREFIX)]
    assert len(texts) == 1
    assert json.loads(texts[0][len(REPLAN_EVENT_PREFIX) :])["version"] == 2


def test_a_log_without_plan_fields_has_no_plan_columns(tmp_path: Path) -> None:
    path = tmp_path / "plain.mcap"
    with birm_logs.Recorder(path, synthetic_run_info()) as rec:
        for c in synthetic_cycles(5):
            rec.write(c)
    assert not [c for c in birm_logs.read_cycles(path).columns if c.startswith("plan_")]
