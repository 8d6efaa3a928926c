"""What a read keeps for the next (the summary's records by its bytes, the embedded schema that
agreed, each table's fields) never answers for a changed file or changed values, and what a
caller is handed is its own; within one open log the run records are read once; the first chunk
is parsed once; arrays made from their buffers are the ones ``pa.array`` makes."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

import birm_logs
from birm_logs.errors import SchemaVersionError
from birm_logs.format.names import Attachment
from birm_logs.io import cycle_columns, cycle_schema, direct_kernel, table_fields
from birm_logs.io.log_file import LogFile
from birm_logs.mcap import summary_records
from tests.logs.conftest import write_log


def _stats(path: Path) -> tuple[int, dict[int, int]]:
    with LogFile(path) as log:
        assert log.summary is not None and log.summary.statistics is not None
        st = log.summary.statistics
        return st.message_count, dict(st.channel_message_counts)


def test_a_log_rewritten_in_place_is_parsed_afresh(tmp_path: Path) -> None:
    path, other = tmp_path / "log.mcap", tmp_path / "other.mcap"
    write_log(path, 200, chunk_size=16 << 10)
    write_log(other, 300, chunk_size=16 << 10)
    first = _stats(path)
    assert _stats(path) == first  # read again (the kept parse)
    shutil.copyfile(other, path)  # the same path, another log
    assert _stats(path) == _stats(other) != first
    assert len(birm_logs.read_cycles_arrow(path)) == 300


def test_each_reader_gets_its_own_records(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    write_log(path, 200, chunk_size=16 << 10)
    with LogFile(path) as log:
        s = log.summary
        assert s is not None and s.statistics is not None and s.chunk_indexes
        s.statistics.channel_message_counts.clear()
        s.chunk_indexes[0].message_index_offsets.clear()
        s.chunk_indexes[0].chunk_length = 0
        next(iter(s.channels.values())).metadata["x"] = "y"
        s.chunk_indexes.clear()
    with LogFile(path) as log:
        s = log.summary
        assert s is not None and s.statistics is not None
        assert s.statistics.channel_message_counts and s.chunk_indexes
        assert s.chunk_indexes[0].message_index_offsets and s.chunk_indexes[0].chunk_length
        assert all("x" not in ch.metadata for ch in s.channels.values())


def test_a_summary_that_does_not_parse_fails_every_time(tmp_path: Path) -> None:
    """Only parses that succeed are kept: the same damaged bytes raise again, naming the log."""
    path = tmp_path / "log.mcap"
    write_log(path, 50)
    with LogFile(path) as log:
        assert log._footer is not None
        start = log._footer.summary_start
    summary_records.clear()
    data = bytearray(path.read_bytes())
    # the first record of the summary (a Schema) says it is longer than its body allows
    # inside the section: its name's length prefix made huge; the footer's CRC zeroed (unchecked)
    assert data[start] == 3
    data[start + 9 + 2 : start + 9 + 6] = (10**6).to_bytes(4, "little")
    data[-8 - 4 : -8] = bytes(4)
    path.write_bytes(bytes(data))
    for _ in range(2):
        with pytest.raises(birm_logs.LogError, match="malformed Schema") as exc:
            LogFile(path)
        assert exc.value.path == path


def test_the_run_records_are_read_once_and_each_caller_gets_its_own(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "log.mcap"
    write_log(path, 50)
    reads: list[bool] = []
    read = LogFile._read_run_records

    def counted(self: LogFile, attachments: bool) -> tuple[object, object]:
        reads.append(attachments)
        return read(self, attachments)  # type: ignore[return-value]

    monkeypatch.setattr(LogFile, "_read_run_records", counted)
    with LogFile(path) as log:
        meta, atts = log.run_records(attachments=False)
        assert atts == {} and meta
        key = next(iter(meta))
        meta[key] = "changed"
        full, atts = log.run_records()
        assert Attachment.URDF in atts and full is not None and full[key] != "changed"
        atts.clear()
        again, atts2 = log.run_records()
        assert again == full and Attachment.URDF in atts2
        assert log.run_records(attachments=False)[1] == {}
    assert reads == [False, True]  # the attachments read when first asked for, then kept


def test_a_disagreeing_schema_is_refused_after_an_agreeing_one(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    write_log(path, 20)
    with LogFile(path) as log:
        ch = log.channels[log.cycle_channel]
        good = log.schemas[ch.schema_id].data
    cycle_schema.check_descriptor(good, path)
    assert bytes(good) in cycle_schema._AGREEING
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    fds = FileDescriptorSet.FromString(good)
    for fd in fds.file:
        for mt in fd.message_type:
            if fd.package == "birm" and mt.name == "Cycle":
                mt.field[0].number += 1000
    bad = fds.SerializeToString()
    for _ in range(2):
        with pytest.raises(SchemaVersionError):
            cycle_schema.check_descriptor(bad, path)
    assert bad not in cycle_schema._AGREEING


def test_the_kept_fields_are_those_of_the_same_types() -> None:
    joints = (("j0", "revolute"), ("j1", "prismatic"))
    f64 = [("t", pa.array([0.0])), ("q_0", pa.array([1.0])), ("q_1", pa.array([2.0]))]
    i64 = [("t", pa.array([0])), ("q_0", pa.array([1.0])), ("q_1", pa.array([2.0]))]
    a = cycle_columns._finish(f64, Path("a.mcap"), 3, joints)
    b = cycle_columns._finish(i64, Path("b.mcap"), 3, joints)
    c = cycle_columns._finish(f64, Path("c.mcap"), 3, None)
    assert a.schema.field("t").type == pa.float64() and b.schema.field("t").type == pa.int64()
    assert a.schema.field("q_1").metadata == {b"unit": b"m"}
    assert c.schema.field("q_1").metadata is None  # no joints: no joint units
    assert a.schema.metadata[b"birm.source"] == b"a.mcap"  # type: ignore[index]
    assert b.schema.metadata[b"birm.source"] == b"b.mcap"  # type: ignore[index]


def _ipc(array: pa.Array) -> bytes:
    out = io.BytesIO()
    table = pa.table({"a": array})
    with pa.ipc.new_stream(out, table.schema) as w:
        w.write_table(table)
    return out.getvalue()


@pytest.mark.parametrize(
    "dtype", [np.float64, np.int64, np.uint64, np.int32, np.uint32, np.int8, np.bool_, np.int16]
)
def test_an_array_from_its_buffer_is_pa_array(dtype: type) -> None:
    rng = np.random.default_rng(1)
    values = (rng.normal(size=40) * 100).astype(dtype)
    values[3:5] = np.nan if dtype is np.float64 else values[3:5]
    for v in (values, values[::2], values[5:9], values.reshape(4, 10)[:, 1], values[:0]):
        got, want = table_fields.arrow_array(v), pa.array(v)
        assert got.type == want.type and got.null_count == want.null_count == 0
        assert _ipc(got) == _ipc(want)


def test_the_first_chunk_is_parsed_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The lists' room for the first chunk comes from its bytes: the kernel runs once a chunk
    (before, a first run over the first chunk counted its entries)."""
    path = tmp_path / "log.mcap"
    write_log(path, 600, chunk_size=64 << 10, foxglove=False)
    with LogFile(path) as log:
        chunks = len(log._chunk_order)
    runs: list[int] = []
    parse = direct_kernel.parse_into

    def counted(*args: object) -> int:
        runs.append(len(args[1]))  # type: ignore[arg-type]
        return parse(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(direct_kernel, "parse_into", counted)
    birm_logs.read_cycles_arrow(path)
    assert chunks > 2 and len(runs) == chunks and sum(runs) == 600
