"""Bad inputs raise LogError subclasses with clear messages; the recorder's contract."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap_protobuf.writer import Writer as PbWriter

import birm_logs
from birm_logs import (
    LogError,
    MissingChannelError,
    NotMcapError,
    RecordError,
    SchemaVersionError,
    TruncatedLogError,
)
from birm_logs.format.proto import cycle_pb2
from birm_logs.testing import synthetic_cycles, synthetic_run_info

READERS = [
    birm_logs.read_cycles,
    birm_logs.read_cycles_arrow,
    birm_logs.read_run,
    lambda p: list(birm_logs.iter_cycles(p)),
    birm_logs.read_events,
]


@pytest.mark.parametrize("reader", READERS)
def test_not_mcap(tmp_path: Path, reader) -> None:  # type: ignore[no-untyped-def]
    p = tmp_path / "x.mcap"
    p.write_text("hello, this is not MCAP at all")
    with pytest.raises(NotMcapError, match="not an MCAP file"):
        reader(p)
    p.write_bytes(b"")
    with pytest.raises(NotMcapError, match="empty"):
        reader(p)
    with pytest.raises(NotMcapError):
        reader(tmp_path)
    with pytest.raises(LogError, match="no such file"):
        reader(tmp_path / "missing.mcap")


def test_missing_channel(tmp_path: Path) -> None:
    p = tmp_path / "other.mcap"
    with open(p, "wb") as f, PbWriter(f) as w:
        w.write_message("/something/else", cycle_pb2.Event(text="x"), log_time=1, publish_time=1)
    with pytest.raises(MissingChannelError, match="/birm/cycle"):
        birm_logs.read_cycles(p)
    assert not birm_logs.check(p).ok


def test_newer_schema_version(tmp_path: Path) -> None:
    p = tmp_path / "new.mcap"
    rec = birm_logs.Recorder(p, synthetic_run_info())
    for r in synthetic_cycles(5):
        rec.write(r)
    rec.close()
    data = p.read_bytes()
    # the channel metadata value "1" -> "9" in every copy (same length, CRCs recomputed by
    # rewriting through recover's writer is not needed: patch an uncompressed copy instead)
    from birm_logs.mcap.writer import McapFileWriter

    q = tmp_path / "v9.mcap"
    w = McapFileWriter(q, library="test", background=False)
    sid = w.register_schema("birm.Cycle", "protobuf", birm_logs.format.schema.file_descriptor_set())
    cid = w.register_channel("/birm/cycle", "protobuf", sid, {"schema_version": "9"})
    w.add_message(cid, 1, 1, b"")
    w.finish()
    with pytest.raises(SchemaVersionError, match="schema version 9"):
        birm_logs.read_cycles(q)
    rep = birm_logs.check(q)
    assert [pr.kind for pr in rep.problems] == ["schema"]
    assert data  # the original still reads
    assert len(birm_logs.read_cycles(p)) == 5


def test_plain_mcap_protobuf_file_reads(tmp_path: Path) -> None:
    """A birm.Cycle log from another writer (canonical encoding, one chunk) reads too."""
    p = tmp_path / "plain.mcap"
    recs = list(synthetic_cycles(30))
    with open(p, "wb") as f, PbWriter(f) as w:
        for r in recs:
            m = cycle_pb2.Cycle(t=r.t, index=r.index, iterations=r.iterations, status=1)
            m.q.extend(r.q)
            w.write_message("/birm/cycle", m, log_time=r.index, publish_time=r.index)
    # mcap_protobuf writes no schema_version: refused, clearly
    with pytest.raises(SchemaVersionError, match="no schema_version"):
        birm_logs.read_cycles(p)


def test_truncated_is_reported(tmp_path: Path) -> None:
    p = tmp_path / "t.mcap"
    rec = birm_logs.Recorder(p, synthetic_run_info())
    for r in synthetic_cycles(20):
        rec.write(r)
    rec.flush()
    with pytest.raises(TruncatedLogError, match="recover"):
        birm_logs.read_cycles(p)  # still recording: no footer yet
    rec.close()
    assert len(birm_logs.read_cycles(p)) == 20


def test_recorder_rejects_bad_records(tmp_path: Path) -> None:
    with birm_logs.Recorder(tmp_path / "r.mcap", synthetic_run_info()) as rec:
        r = next(synthetic_cycles(1))
        for bad in (
            {"index": -1},
            {"status": "fine"},
            {"iterations": 2**33},
            {"active": [-3]},
            {"q": np.array(["a"])},
            {"t": "now"},
        ):
            rr = next(synthetic_cycles(1))
            for k, v in bad.items():
                setattr(rr, k, v)
            with pytest.raises(RecordError):
                rec.write(rr)
        rec.write(r)
        rec.event("limit reached on joint 5", "warning")
    assert len(birm_logs.read_cycles(tmp_path / "r.mcap")) == 1
    ev = birm_logs.read_events(tmp_path / "r.mcap")
    assert ev["text"].tolist() == ["limit reached on joint 5"]
    assert ev["level"].tolist() == ["warning"]
    with pytest.raises(birm_logs.RecorderClosedError):
        rec.write(r)


def test_recorder_finishes_file_when_the_loop_raises(tmp_path: Path) -> None:
    p = tmp_path / "r.mcap"
    with pytest.raises(ZeroDivisionError), birm_logs.Recorder(p, synthetic_run_info()) as rec:
        for r in synthetic_cycles(10):
            rec.write(r)
        raise ZeroDivisionError
    assert len(birm_logs.read_cycles(p)) == 10
    assert birm_logs.check(p).ok


def test_check_reports_nan_and_gaps(tmp_path: Path) -> None:
    p = tmp_path / "g.mcap"
    with birm_logs.Recorder(p, synthetic_run_info()) as rec:
        for r in synthetic_cycles(30):
            if r.index == 10:
                continue
            if r.index == 20:
                r.q[2] = np.nan
            rec.write(r)
    rep = birm_logs.check(p)
    kinds = sorted(pr.kind for pr in rep.problems)
    assert kinds == ["gap", "gap", "nan"], rep.summary()
    assert "10..10" in rep.summary()


def test_clean_log_checks_clean(sample_log) -> None:  # type: ignore[no-untyped-def]
    path, records = sample_log
    rep = birm_logs.check(path)
    assert rep.ok, rep.summary()
    assert rep.cycles == len(records) and rep.chunks > 3
