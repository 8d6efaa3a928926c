"""The recorder's per-cycle length check has a fast path for records of ndarrays; it must give
the general path's verdict on every record, fitting or not."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from birm_logs.errors import RecordError
from birm_logs.format import cycle_encoder
from planner.planners.cycle_record import CycleRecord


def _record() -> CycleRecord:
    z5 = np.zeros(5)
    return CycleRecord(
        t=0.0,
        index=0,
        q=z5,
        dq=z5,
        dq_cmd=z5,
        lower=z5,
        upper=z5,
        x=np.zeros(3),
        x_ref=np.zeros(3),
        xdot_ref=np.zeros(3),
        xdot_task=np.zeros(3),
        a_rows=np.zeros((2, 5)),
        b=np.zeros(2),
        distances=np.zeros(2),
        distance_points=["a", "b"],
        distance_obstacles=["m", "m"],
    )


def _variants() -> list[CycleRecord]:
    base = _record()
    out = [base]
    for name in ("q", "dq", "dq_cmd", "lower", "upper", "plan_velocity", "x", "x_ref",
                 "xdot_ref", "xdot_task", "base_pose", "b", "distances"):  # fmt: skip
        for size in (0, 2, 3, 5, 7):
            out.append(dataclasses.replace(base, **{name: np.zeros(size)}))
        out.append(dataclasses.replace(base, **{name: [0.0] * 5}))  # not an ndarray
    for shape in ((0, 5), (3, 5), (2, 4), (10,)):
        out.append(dataclasses.replace(base, a_rows=np.zeros(shape)))
    out.append(dataclasses.replace(base, distance_points=["a"]))
    out.append(dataclasses.replace(base, distance_obstacles=[]))
    return out


def _verdict(rec: CycleRecord, n: int) -> str:
    try:
        cycle_encoder.check_lengths(rec, n)
    except RecordError as exc:
        return str(exc)
    return "ok"


@pytest.mark.parametrize("n", [0, 3, 5])
def test_fast_and_general_length_checks_agree(n: int, monkeypatch: pytest.MonkeyPatch) -> None:
    records = _variants()
    fast = [_verdict(r, n) for r in records]
    monkeypatch.setattr(cycle_encoder, "_lengths_fit", lambda rec, n: False)
    general = [_verdict(r, n) for r in records]
    assert fast == general
    assert any(v != "ok" for v in fast)
    assert ("ok" in fast) == (n == 5)
