"""Any robot through the recorder and the readers: the per-joint columns, the records and the
schema metadata follow the logged URDF (3 and 7 joints), and the recorder refuses a record that
does not fit it while the file stays valid."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from own_loop import record, run_info, urdf_text

import birm_logs


@pytest.mark.parametrize("n", [3, 7])
def test_readers_size_per_joint_columns_by_the_urdf(tmp_path: Path, n: int) -> None:
    log = record(tmp_path / f"arm{n}.mcap", n, cycles=20)
    table = birm_logs.read_cycles_arrow(log)
    for prefix in ("q", "dq", "dq_cmd", "lower", "upper"):
        cols = [c for c in table.column_names if c.removeprefix(f"{prefix}_").isdigit()]
        assert cols == [f"{prefix}_{i}" for i in range(n)], prefix
    names = json.loads(table.schema.metadata[b"birm.joint_names"])
    assert len(names) == n and names[0] in ("turret", "a1")
    assert table.column("dq_cmd_0").null_count == 20  # measured-only: absent, not NaN
    recs = list(birm_logs.iter_cycles(log))
    assert len(recs) == 20 and recs[3].q.shape == (n,) and recs[3].a_rows.shape == (0, n)
    assert birm_logs.check(log).ok


@pytest.mark.parametrize(
    ("field", "value", "says"),
    [
        ("q", np.zeros(5), "q has 5 entries"),
        ("dq_cmd", np.zeros(2), "dq_cmd has 2 entries"),
        ("a_rows", np.zeros((1, 5)), "not 3 per row"),
        ("x_ref", np.zeros(2), "x_ref has 2 entries"),
    ],
)
def test_recorder_refuses_a_record_that_does_not_fit_the_urdf(
    tmp_path: Path, field: str, value: np.ndarray, says: str
) -> None:
    log = tmp_path / "arm3.mcap"
    good = birm_logs.CycleRecord(t=0.0, index=0, q=np.zeros(3), dq=np.zeros(3))
    with birm_logs.Recorder(log, run_info(3, 0.01), watchdog=False) as rec:
        rec.write(good)
        bad = birm_logs.CycleRecord(t=0.01, index=1, q=np.zeros(3), dq=np.zeros(3))
        setattr(bad, field, value)
        with pytest.raises(birm_logs.RecordError, match=says):
            rec.write(bad)
        rec.write(birm_logs.CycleRecord(t=0.01, index=1, q=np.ones(3), dq=np.zeros(3)))
    assert birm_logs.check(log).ok
    assert birm_logs.read_cycles(log)["q_0"].tolist() == [0.0, 1.0]


def test_recorder_refuses_a_urdf_it_cannot_build(tmp_path: Path) -> None:
    info = run_info(3, 0.01)
    broken = birm_logs.RunInfo(urdf="<robot name='x'/>", dt=info.dt, limits=info.limits)
    with pytest.raises(birm_logs.LogError, match="URDF"):
        birm_logs.Recorder(tmp_path / "x.mcap", broken, watchdog=False)
    assert urdf_text(3)  # the test arm itself builds (used above)
