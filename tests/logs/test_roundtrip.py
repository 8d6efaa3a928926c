"""Every field of every cycle reads back as written (property test), by every reader."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import birm_logs
from birm_logs.format.cycle_decoder import PAD, Columns, decode_fast, decode_reference
from birm_logs.format.cycle_encoder import encode_cycle, uint_bytes
from birm_logs.format.names import STATUS_VALUES
from birm_logs.format.proto import cycle_pb2
from birm_logs.testing import synthetic_cycles, synthetic_run_info
from planner.planners.cycle_record import STATUSES, CycleRecord

floats = st.floats(
    allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64
) | st.sampled_from([0.0, -0.0, 5e-324, -1.7976931348623157e308, float("nan"), float("inf")])


def arrays(max_size: int = 9) -> st.SearchStrategy[np.ndarray]:
    return st.lists(floats, max_size=max_size).map(lambda v: np.array(v, dtype=np.float64))


names = st.text(min_size=0, max_size=6)


def sized(*sizes: int) -> st.SearchStrategy[np.ndarray]:
    return st.sampled_from(sizes).flatmap(
        lambda n: st.lists(floats, min_size=n, max_size=n).map(
            lambda v: np.array(v, dtype=np.float64)
        )
    )


@st.composite
def records(draw: st.DrawFn, fitting: bool = False) -> CycleRecord:
    """Any shapes (the codec's concern), or with ``fitting`` the shapes a Recorder of the
    synthetic run's 5-joint URDF accepts (each optional vector present or empty)."""
    j = draw(st.integers(0, 4))
    dist_names = draw(st.lists(names, min_size=j, max_size=j))
    obs_names = draw(st.lists(names, min_size=j, max_size=j))
    joint, opt_joint, opt3 = (
        (sized(5), sized(0, 5), sized(0, 3)) if fitting else (arrays(), arrays(), arrays(4))
    )
    return CycleRecord(
        t=draw(floats),
        index=draw(st.integers(0, 2**64 - 1)),
        q=draw(joint),
        dq=draw(joint),
        dq_cmd=draw(opt_joint),
        lower=draw(opt_joint),
        upper=draw(opt_joint),
        x=draw(opt3),
        x_ref=draw(opt3),
        xdot_ref=draw(opt3),
        xdot_task=draw(opt3),
        a_rows=np.array(
            draw(st.lists(floats, min_size=5 * j, max_size=5 * j)), dtype=np.float64
        ).reshape(j, 5),
        b=draw(sized(j) if fitting else arrays(j)),
        distances=draw(sized(j) if fitting else arrays(j)),
        distance_points=dist_names,
        distance_obstacles=obs_names,
        active=draw(st.lists(st.integers(0, 2**32 - 1), max_size=6)),
        iterations=draw(st.integers(0, 2**32 - 1)),
        residual=draw(floats),
        solve_time=draw(floats),
        status=draw(st.sampled_from(STATUSES)),
        kinetic_energy=draw(floats),
        base_pose=draw(sized(0, 7) if fitting else arrays(8)),
        min_clearance=draw(floats),
    )


def same(a: object, b: object) -> bool:
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    return x.shape == y.shape and x.tobytes() == y.tobytes()  # bitwise: NaN, -0.0


def assert_record_equal(got: CycleRecord, want: CycleRecord) -> None:
    for name in (
        "t",
        "q",
        "dq",
        "dq_cmd",
        "lower",
        "upper",
        "x",
        "x_ref",
        "xdot_ref",
        "xdot_task",
        "a_rows",
        "b",
        "distances",
        "residual",
        "solve_time",
        "kinetic_energy",
        "base_pose",
        "min_clearance",
    ):
        assert same(getattr(got, name), getattr(want, name)), name
    assert got.index == want.index
    assert got.iterations == want.iterations
    assert got.status == want.status
    assert list(got.active) == list(want.active)
    assert got.distance_points == want.distance_points
    assert got.distance_obstacles == want.distance_obstacles


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(records(fitting=True), min_size=1, max_size=6), st.integers(1, 3))
def test_round_trip_every_field(recs: list[CycleRecord], flush_every: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "r.mcap"
        with birm_logs.Recorder(path, synthetic_run_info(), chunk_size=2048, watchdog=False) as rec:
            for i, r in enumerate(recs):
                rec.write(r)
                if i % flush_every == 0:
                    rec.flush()
        back = list(birm_logs.iter_cycles(path))
        assert len(back) == len(recs)
        for got, want in zip(back, recs, strict=True):
            assert_record_equal(got, want)
        table = birm_logs.read_cycles_arrow(path)
        assert table.num_rows == len(recs)
        for row, want in enumerate(recs):
            assert same(table["t"][row].as_py(), want.t)
            assert table["index"][row].as_py() == want.index
            assert table["status"][row].as_py() == want.status
            for name in (
                "q",
                "dq",
                "dq_cmd",
                "lower",
                "upper",
                "x",
                "x_ref",
                "xdot_ref",
                "xdot_task",
                "base_pose",
            ):
                cols = [
                    c
                    for c in table.column_names
                    if c.rsplit("_", 1)[0] == name and c.rsplit("_", 1)[1].isdigit()
                ]
                vals = [table[c][row].as_py() for c in cols]
                present = [v for v in vals if v is not None]
                assert same(present, getattr(want, name)), name
                assert all(v is None for v in vals[len(present) :]), name
            assert same(table["a_rows"][row].as_py(), want.a_rows.ravel())
            assert table["distance_points"][row].as_py() == want.distance_points
            assert table["active"][row].as_py() == list(want.active)


def _columns_equal(a: Columns, b: Columns) -> None:
    assert a.n == b.n
    for k in b.scalars:
        assert a.scalars[k].tobytes() == b.scalars[k].tobytes(), k
    for k in b.lists:
        assert np.array_equal(a.lists[k][0], b.lists[k][0]), k
        assert a.lists[k][1].tobytes() == b.lists[k][1].tobytes(), k


def _buffer(payloads: list[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    sep = b"\x00" * 3  # messages need not be adjacent
    buf = sep.join(payloads) + bytes(PAD)
    lens = np.array([len(p) for p in payloads], np.int64)
    starts = np.concatenate(([0], np.cumsum(lens + 3)[:-1])).astype(np.int64)
    return np.frombuffer(buf, np.uint8), starts, starts + lens


def _canonical(r: CycleRecord) -> bytes:
    m = cycle_pb2.Cycle()
    for name in (
        "t",
        "index",
        "iterations",
        "residual",
        "solve_time",
        "kinetic_energy",
        "min_clearance",
    ):
        setattr(m, name, getattr(r, name))
    m.status = STATUS_VALUES[r.status]  # type: ignore[assignment]
    for name in (
        "q",
        "dq",
        "dq_cmd",
        "lower",
        "upper",
        "x",
        "x_ref",
        "xdot_ref",
        "xdot_task",
        "b",
        "distances",
        "base_pose",
    ):
        getattr(m, name).extend(getattr(r, name))
    m.a_rows.extend(r.a_rows.ravel())
    m.active.extend(r.active)
    m.distance_points.extend(range(len(r.distance_points)))
    return m.SerializeToString()


@settings(max_examples=50, deadline=None)
@given(st.lists(records(), min_size=1, max_size=8))
def test_fast_decoder_equals_protobuf_runtime(recs: list[CycleRecord]) -> None:
    ours = [encode_cycle(r, uint_bytes(range(len(r.distance_points))), b"") for r in recs]
    for payloads in (ours, [_canonical(r) for r in recs], [*ours[::-1], _canonical(recs[0])]):
        buf, s, e = _buffer(payloads)
        fast = decode_fast(buf, s, e)
        ref = decode_reference(payloads)
        assert fast is not None
        _columns_equal(fast, ref)


def test_unpacked_and_split_repeated_fields() -> None:
    # field 3 (q) unpacked (wire type 1) twice, then packed; field 17 (active) unpacked
    import struct

    payload = (
        b"\x19"
        + struct.pack("<d", 1.5)
        + b"\x19"
        + struct.pack("<d", -2.0)
        + b"\x1a\x08"
        + struct.pack("<d", 3.0)
        + b"\x88\x01\x07"
        + b"\x8a\x01\x02\x01\x02"
        + b"\xf8\x07\x05"
    )  # unknown field 127, varint
    buf, s, e = _buffer([payload, payload])
    fast = decode_fast(buf, s, e)
    ref = decode_reference([payload, payload])
    assert fast is not None
    _columns_equal(fast, ref)
    assert list(ref.lists["active"][1][:3]) == [7, 1, 2]


def test_encoder_output_is_the_same_message_as_protobuf() -> None:
    for r in synthetic_cycles(20, pairs=3):
        ids = uint_bytes([0, 1, 2])
        ours = cycle_pb2.Cycle.FromString(encode_cycle(r, ids, ids))
        assert ours == cycle_pb2.Cycle.FromString(_canonical_full(r))


def _canonical_full(r: CycleRecord) -> bytes:
    m = cycle_pb2.Cycle.FromString(_canonical(r))
    m.distance_obstacles.extend([0, 1, 2])
    return m.SerializeToString()


def test_dataframe_columns() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "r.mcap"
        recs = list(synthetic_cycles(50))
        with birm_logs.Recorder(path, synthetic_run_info()) as rec:
            for r in recs:
                rec.write(r)
        df = birm_logs.read_cycles(path)
        expected = [
            "t",
            "index",
            *[f"q_{i}" for i in range(5)],
            *[f"dq_{i}" for i in range(5)],
            *[f"dq_cmd_{i}" for i in range(5)],
            *[f"lower_{i}" for i in range(5)],
            *[f"upper_{i}" for i in range(5)],
            "x_0",
            "x_1",
            "x_2",
            "x_ref_0",
            "x_ref_1",
            "x_ref_2",
            "xdot_ref_0",
            "xdot_ref_1",
            "xdot_ref_2",
            "xdot_task_0",
            "xdot_task_1",
            "xdot_task_2",
            "a_rows",
            "b",
            "distances",
            "distance_points",
            "distance_obstacles",
            "active",
            "iterations",
            "residual",
            "solve_time",
            "status",
            "ke_command",
            "min_clearance",
            *[f"base_pose_{i}" for i in range(7)],
            "kinetic_energy",
            "tracking_error",
            "clearance",
        ]
        expected.insert(1, "timestamp")
        assert list(df.columns) == expected
        assert len(df) == 50
        assert np.array_equal(df["q_3"].to_numpy(), [r.q[3] for r in recs])
        assert df["status"].iloc[0] == "relaxed" and df["status"].iloc[1] == "ok"
        run = birm_logs.read_run(path)
        assert run == synthetic_run_info()
        pq = birm_logs.export_parquet(path, Path(tmp) / "r.parquet")
        import pyarrow.parquet as papq

        t = papq.read_table(pq)
        assert t.num_rows == 50 and b"birm.run.planner" in t.schema.metadata
        assert isinstance(birm_logs.read_cycles_arrow(path), pa.Table)


def test_empty_log_has_the_columns(tmp_path: Path) -> None:
    path = tmp_path / "e.mcap"
    with birm_logs.Recorder(path, synthetic_run_info()):
        pass
    df = birm_logs.read_cycles(path)
    assert len(df) == 0 and "q_4" in df.columns and "base_pose_6" in df.columns


def test_iter_cycles_arrow_pieces_concatenate_to_the_table(tmp_path: Path) -> None:
    import birm_logs.io.log_file as reader

    path = tmp_path / "big.mcap"
    with birm_logs.Recorder(path, synthetic_run_info(), chunk_size=8 << 10) as rec:
        for r in synthetic_cycles(600):
            rec.write(r)
    old = reader.BATCH_BYTES
    reader.BATCH_BYTES = 20 << 10  # several pieces
    try:
        pieces = list(birm_logs.iter_cycles_arrow(path))
    finally:
        reader.BATCH_BYTES = old
    assert len(pieces) > 3
    logged = birm_logs.read_cycles_arrow(path).drop_columns(
        ["timestamp", "kinetic_energy", "tracking_error", "clearance"]
    )  # iter_cycles_arrow: the logged columns
    assert pa.concat_tables(pieces).equals(logged)
