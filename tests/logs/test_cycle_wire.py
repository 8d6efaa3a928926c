"""The recorder's compiled /birm/cycle path (birm_logs.io.cycle_frames) writes, for every record
it takes, the bytes of the reference encoder (cycle_encoder.encode_cycle) in a correct MCAP
Message record; every record it does not take it leaves untouched (the recorder then uses the
reference path). A whole log written either way carries the same messages."""

from __future__ import annotations

import dataclasses
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from birm_logs.format.cycle_encoder import encode_cycle
from birm_logs.io import cycle_frames
from birm_logs.io.cycle_frames import NO_FIT, OK, CycleFrames
from birm_logs.io.recorder import Recorder
from birm_logs.mcap.chunk_buffer import MESSAGE_HEAD, ChunkBuffer
from birm_logs.testing import synthetic_cycles, synthetic_run_info
from planner.planners.cycle_record import CycleRecord

POINTS, OBSTACLES = b"\x00\x01\x02", b"\x05\x05\x81\x01"  # ids 0 1 2 / 5 5 129


def _frames(n_points: int = 3, n_obstacles: int = 3) -> CycleFrames:
    f = CycleFrames(ChunkBuffer(1 << 12), channel=7, n_joints=5)
    f.set_names(POINTS, n_points, OBSTACLES, n_obstacles)
    return f


def _written(f: CycleFrames, rec: CycleRecord) -> bytes | None:
    """The message ``f`` wrote for ``rec`` (its header checked), None if it declined."""
    before = f.chunk.size, f.chunk.rows
    if f.write(rec, sequence=11, log_time=1_700_000_000_000_000_123, publish_time=99) != OK:
        assert (f.chunk.size, f.chunk.rows) == before  # nothing written
        return None
    at = before[0]
    raw = f.chunk.buf[at : f.chunk.size].tobytes()
    op, length, channel, seq, log_time, pub = struct.unpack_from("<BQHIQQ", raw)
    assert (op, length, channel, seq, pub) == (5, len(raw) - 9, 7, 11, 99)
    assert log_time == 1_700_000_000_000_000_123
    assert f.chunk.idx[before[1]].tolist() == [7, log_time, at]
    return raw[MESSAGE_HEAD:]


def _record(**kw: object) -> CycleRecord:
    base = next(iter(synthetic_cycles(1, pairs=3)))
    base = dataclasses.replace(base, distance_points=["a", "b", "c"])
    return dataclasses.replace(base, distance_obstacles=["m", "m", "n"], **kw)


def test_planner_like_records_are_the_reference_bytes() -> None:
    f = _frames(8, 8)
    for rec in synthetic_cycles(200, pairs=8):
        got = _written(f, rec)
        assert got == encode_cycle(rec, POINTS, OBSTACLES)


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"status": "infeasible", "iterations": 2**32 - 1, "index": 2**63 - 1},
        {"plan_status": "stale", "plan_version": 3, "plan_velocity": np.full(5, np.nan)},
        {"plan_status": "none", "plan_velocity": np.zeros(0)},
        {"active": [0, 127, 128, 255]},
        {"active": (3, 200, 9)},
        {"dq_cmd": np.zeros(0), "lower": np.zeros(0), "upper": np.zeros(0), "x": np.zeros(0)},
        {"a_rows": np.zeros((0, 5)), "b": np.zeros(0), "distances": np.zeros(0)},
        {"t": np.float64(0.5), "residual": 1, "solve_time": True, "min_clearance": math.inf},
        {"iterations": np.int32(4), "index": np.uint64(17), "kinetic_energy": -0.0},
    ],
)
def test_edge_records_are_the_reference_bytes(kw: dict[str, object]) -> None:
    rec = _record(**kw)
    if isinstance(kw.get("a_rows"), np.ndarray) and kw["a_rows"].size == 0:  # type: ignore[union-attr]
        rec = dataclasses.replace(rec, distance_points=[], distance_obstacles=[])
        f = _frames(0, 0)
        f.set_names(b"", 0, b"", 0)
        assert _written(f, rec) == encode_cycle(rec, b"", b"")
        return
    assert _written(_frames(), rec) == encode_cycle(rec, POINTS, OBSTACLES)


@pytest.mark.parametrize(
    "kw",
    [
        {"q": np.zeros(5, np.float32)},  # not float64: its bytes are not doubles
        {"dq": np.zeros(10)[::2]},  # not contiguous
        {"a_rows": np.asfortranarray(np.ones((3, 5)))},
        {"x": [0.0, 1.0, 2.0]},  # not an ndarray
        {"active": [300]},  # not < 256
        {"active": np.array([1, 2])},  # (the reference refuses it)
        {"status": "unknown"},
        {"plan_status": "later"},
        {"index": -1},
        {"index": 2**63},
        {"iterations": 2**32},
        {"t": "0.5"},
        {"q": np.zeros(4)},  # does not fit the URDF: the reference path words the error
        {"b": np.zeros(2)},
    ],
)
def test_other_records_are_declined(kw: dict[str, object]) -> None:
    assert _written(_frames(), _record(**kw)) is None


def test_name_counts_must_match_the_distances() -> None:
    assert _written(_frames(2, 3), _record()) is None
    assert _written(_frames(3, 3), _record()) is not None


doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rows=st.integers(0, 20),
    values=st.lists(doubles, min_size=1, max_size=8),
    nan_payload=st.integers(1, (1 << 51) - 1),
    scalars=st.lists(doubles, min_size=5, max_size=5),
    index=st.integers(0, 2**63 - 1),
    active=st.lists(st.integers(0, 255), max_size=12),
)
def test_random_records_are_the_reference_bytes(
    rows: int,
    values: list[float],
    nan_payload: int,
    scalars: list[float],
    index: int,
    active: list[int],
) -> None:
    def arr(n: int, k: int = 0) -> np.ndarray:
        return np.resize(np.array(values[k:] or values), n).astype(np.float64)

    q = arr(5)
    q[0] = np.frombuffer(struct.pack("<Q", 0x7FF0_0000_0000_0000 | nan_payload), np.float64)[0]
    rec = CycleRecord(
        t=scalars[0],
        index=index,
        q=q,
        dq=arr(5, 1),
        dq_cmd=arr(5, 2),
        lower=arr(5),
        upper=arr(5, 1),
        x=arr(3),
        x_ref=arr(3, 1),
        xdot_ref=arr(3, 2),
        xdot_task=arr(3),
        a_rows=arr(5 * rows).reshape(rows, 5),
        b=arr(rows, 1),
        distances=arr(rows, 2),
        distance_points=["p"] * rows,
        distance_obstacles=["o"] * rows,
        active=active,
        iterations=rows,
        residual=scalars[1],
        solve_time=scalars[2],
        status="relaxed",
        kinetic_energy=scalars[3],
        min_clearance=scalars[4],
    )
    f = CycleFrames(ChunkBuffer(1 << 12), channel=7, n_joints=5)
    payload = bytes(rows)  # id 0 each
    f.set_names(payload, rows, payload, rows)
    assert _written(f, rec) == encode_cycle(rec, payload, payload)


def _messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    with path.open("rb") as fh:
        return [
            (ch.topic, m.log_time, m.sequence, m.data)
            for _, ch, m in make_reader(fh).iter_messages(log_time_order=False)
        ]


def test_a_log_is_the_same_either_way(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Same messages, same order, whether the compiled path or the reference wrote them (the
    Foxglove channels included); the grown buffer and chunks sealed by size on the way."""
    records = list(synthetic_cycles(600, pairs=8))
    records[300] = dataclasses.replace(records[300], q=records[300].q.astype(np.float32))

    def write(path: Path) -> None:
        info = synthetic_run_info()
        # sealed by size only (an age flush depends on the clock)
        with Recorder(
            path, info, start_time_ns=10**18, chunk_size=32 << 10, flush_interval_s=math.inf
        ) as rec:  # type: ignore[arg-type]
            for r in records:
                rec.write(r)

    write(tmp_path / "fast.mcap")
    monkeypatch.setattr(cycle_frames.CycleFrames, "write", lambda *a: NO_FIT)
    write(tmp_path / "reference.mcap")
    fast, ref = _messages(tmp_path / "fast.mcap"), _messages(tmp_path / "reference.mcap")
    assert len(fast) > 3 * len(records)
    assert fast == ref
