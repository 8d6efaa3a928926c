"""The one-pass read of a usual log into its table columns (birm_logs/io/direct_columns.py,
what `read_cycles_arrow` takes first) gives the general path's table (`general_cycles_arrow`:
per chunk, the protobuf runtime for what its parser does not read) on every sample log and on
logs whose lists grow, whose cycle count is missing, whose vector fields are ragged; its parser
reads any valid encoding as the protobuf runtime does and leaves what it cannot read to the
general path; a damaged log gets the general path's table or its error."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

import birm_logs
from birm_logs import LogError
from birm_logs.format.columns import Columns
from birm_logs.format.cycle_decoder import decode_reference
from birm_logs.format.cycle_encoder import encode_cycle
from birm_logs.io import direct_columns
from birm_logs.io.cycle_columns import log_joints
from birm_logs.io.direct_columns import _Columns, _widths, direct_table
from birm_logs.io.log_file import LogFile
from birm_logs.io.log_reader import general_cycles_arrow, log_cycles_arrow
from birm_logs.mcap import reader
from birm_logs.testing import synthetic_cycles, synthetic_run_info

ROOT = Path(__file__).resolve().parents[2] / "sample_logs"
SAMPLES = sorted(p.name for p in ROOT.glob("*.mcap") if "truncated" not in p.name)


def _same_array(got: pa.Array, want: pa.Array) -> bool:
    """Equal, a NaN equal to a NaN (a changed bit may make one; Arrow's equality says a NaN is
    not itself)."""
    if got.type != want.type or not got.is_null().equals(want.is_null()):
        return False
    if pa.types.is_list(got.type) or pa.types.is_large_list(got.type):
        offsets = [np.asarray(a.offsets) - np.asarray(a.offsets)[0] for a in (got, want)]
        return np.array_equal(*offsets) and _same_array(got.flatten(), want.flatten())
    if pa.types.is_floating(got.type):
        a, b = (x.to_numpy(zero_copy_only=False) for x in (got, want))
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(got.equals(want))


def _same(got: pa.Table, want: pa.Table) -> None:
    assert got.schema.equals(want.schema, check_metadata=True)
    differ = [
        c
        for c in want.column_names
        if not _same_array(got.column(c).combine_chunks(), want.column(c).combine_chunks())
    ]
    assert differ == []


def _both(path: Path) -> tuple[pa.Table | None, pa.Table]:
    with LogFile(path) as log:
        joints = log_joints(log)
        return direct_table(log, joints), general_cycles_arrow(log, joints)


@pytest.mark.parametrize("name", SAMPLES)
def test_a_sample_log_reads_the_general_table(name: str) -> None:
    got, want = _both(ROOT / name)
    assert got is not None  # the one-pass path took it
    _same(got, want)


def _write(path: Path, records: list, **kw: object) -> None:  # type: ignore[type-arg]
    with birm_logs.Recorder(path, synthetic_run_info(), **kw) as rec:  # type: ignore[arg-type]
        for r in records:
            rec.write(r)


def test_lists_that_grow_after_the_first_chunk(tmp_path: Path) -> None:
    """No distance pairs (nor rows, nor active ones) in the first chunks, then many: each list
    outgrows its first room, more than once, and moves."""
    few = list(synthetic_cycles(300, pairs=0, seed=1))
    many = list(synthetic_cycles(1200, pairs=12, seed=2))
    for k, r in enumerate(many):
        r.index = 300 + k
        r.t = 0.001 * (300 + k)
    path = tmp_path / "grow.mcap"
    _write(path, few + many, chunk_size=16 << 10, foxglove=False)
    got, want = _both(path)
    assert got is not None
    _same(got, want)
    assert got.column("distances").to_pylist()[-1] == list(many[-1].distances)


def test_whatever_cycle_count_the_summary_gives(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write(path, list(synthetic_cycles(900)), chunk_size=16 << 10)
    with LogFile(path) as log:
        joints = log_joints(log)
        want = general_cycles_arrow(log, joints)
        assert log.summary is not None and log.summary.statistics is not None
        counts = log.summary.statistics.channel_message_counts
        assert direct_columns._cycles_hint(log) == counts[log.cycle_channel] == 900
        for count in (None, 0, 1, 899, 901, 10**12):  # missing, too small, too large, absurd
            if count is None:
                del counts[log.cycle_channel]
            else:
                counts[log.cycle_channel] = count
            assert direct_columns._cycles_hint(log) <= log.f.size
            got = direct_table(log, joints)
            assert got is not None
            _same(got, want)


def test_a_ragged_vector_field_takes_the_general_path() -> None:
    """A vector field of another width than the table's in one cycle (what the recorder does
    not write, a field log's or another writer's may): the general path pads it with nulls;
    so does plan_velocity missing from some cycles of a planner with a plan layer."""
    short_q = PAYLOADS[1] + _tag(3, 1) + struct.pack("<d", 1.0)  # a sixth entry of q
    assert _columns([PAYLOADS[0], short_q]) is None
    plan = _tag(25, 2) + _varint(40) + bytes(40) + _tag(27, 0) + b"\x01"
    assert _columns([PAYLOADS[0] + plan, PAYLOADS[1] + plan]) is not None
    assert _columns([PAYLOADS[0] + plan, PAYLOADS[1] + _tag(27, 0) + b"\x01"]) is None
    assert _columns([PAYLOADS[0], PAYLOADS[1]]) is not None  # no plan layer: no plan_velocity


def _columns(payloads: list[bytes]) -> tuple[Columns, dict[str, list[np.ndarray]]] | None:
    buf = np.frombuffer(b"".join(payloads), np.uint8)
    ends = np.cumsum([len(p) for p in payloads]).astype(np.int64)
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    out = _Columns(_widths(5), 1)
    assert out.parse(buf, starts, ends, 0)
    return out.columns()


def _parse(payloads: list[bytes]) -> Columns | None:
    """The one-pass parser's columns of the messages, as the general decoder gives them."""
    buf = np.frombuffer(b"".join(payloads), np.uint8)
    ends = np.cumsum([len(p) for p in payloads]).astype(np.int64)
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    out = _Columns(_widths(5), 1)
    if not out.parse(buf, starts, ends, 0):
        return None
    got = out.columns()
    assert got is not None
    cols, vectors = got
    for name, columns in vectors.items():
        if name != "plan_velocity":
            offsets = np.arange(0, 1 + len(columns) * cols.n, len(columns))
            cols.lists[name] = (offsets, np.column_stack(columns).ravel())
    return cols


def _assert_columns(got: Columns | None, want: Columns) -> None:
    assert got is not None
    for k, v in want.scalars.items():
        assert got.scalars[k].tobytes() == v.tobytes(), k
        assert got.scalars[k].dtype == v.dtype, k
    for k, (o, v) in want.lists.items():
        if k == "plan_velocity":
            continue
        assert got.lists[k][0].tolist() == o.tolist(), k
        assert got.lists[k][1].tobytes() == v.tobytes(), k


def _tag(field: int, wire: int) -> bytes:
    v, out = field << 3 | wire, b""
    while v >= 128:
        out += bytes([v & 127 | 128])
        v >>= 7
    return out + bytes([v])


def _unpacked(payload: bytes) -> bytes:
    """The message with every packed repeated field written entry by entry (what an older or
    another writer may do; protobuf reads both)."""
    from birm_logs.format.proto import cycle_pb2

    m = cycle_pb2.Cycle.FromString(payload)
    out = b""
    for fd, value in m.ListFields():
        if fd.is_repeated:
            for v in value:
                if fd.type == fd.TYPE_DOUBLE:
                    out += _tag(fd.number, 1) + struct.pack("<d", v)
                else:
                    out += _tag(fd.number, 0) + _varint(v)
        else:
            out += type(m)(**{fd.name: value}).SerializeToString()
    return out


def _varint(v: int) -> bytes:
    out = b""
    while v >= 128:
        out += bytes([v & 127 | 128])
        v >>= 7
    return out + bytes([v])


def _fields(payload: bytes) -> list[bytes]:
    """The message's fields as they are encoded, one bytes each."""
    out, p = [], 0
    while p < len(payload):
        q = p
        tag = 0
        for k in range(10):
            b = payload[q]
            tag |= (b & 127) << (7 * k)
            q += 1
            if b < 128:
                break
        wire = tag & 7
        if wire == 0:
            while payload[q] >= 128:
                q += 1
            q += 1
        elif wire == 1:
            q += 8
        elif wire == 5:
            q += 4
        else:
            n, k = 0, 0
            while True:
                b = payload[q]
                n |= (b & 127) << (7 * k)
                q += 1
                k += 1
                if b < 128:
                    break
            q += n
        out.append(payload[p:q])
        p = q
    return out


PAYLOADS = [
    encode_cycle(r, b"\x00\x02\x01", b"\x03\x00\x81\x01")
    for r in synthetic_cycles(40, pairs=3, seed=4)
]


@pytest.mark.parametrize(
    "variant",
    ["as written", "unpacked", "fields reversed", "fields shuffled", "scalars repeated", "unknown"],
)
def test_any_encoding_reads_as_the_protobuf_runtime_reads_it(variant: str) -> None:
    rng = random.Random(3)
    payloads = list(PAYLOADS)
    if variant == "unpacked":
        payloads = [_unpacked(p) for p in payloads]
    elif variant == "fields reversed":
        payloads = [b"".join(reversed(_fields(p))) for p in payloads]
    elif variant == "fields shuffled":  # a packed field split in two occurrences, too
        shuffled = []
        for p in payloads:
            parts = _fields(_unpacked(p))
            rng.shuffle(parts)
            shuffled.append(b"".join(parts))
        payloads = shuffled
    elif variant == "scalars repeated":  # the last occurrence wins
        payloads = [
            _tag(1, 1) + struct.pack("<d", -7.0) + _tag(21, 0) + b"\x03" + p for p in payloads
        ]
        payloads = [p + _tag(19, 1) + struct.pack("<d", 0.5) for p in payloads]
    elif variant == "unknown":
        junk = _tag(99, 0) + b"\x05" + _tag(98, 2) + b"\x02ab" + _tag(97, 5) + bytes(4)
        junk += _tag(3000, 0) + b"\x85\x01" + _tag(3001, 2) + b"\x81\x01" + bytes(129)
        payloads = [junk + p + _tag(96, 1) + bytes(8) for p in payloads]
    _assert_columns(_parse(payloads), decode_reference(payloads))


@pytest.mark.parametrize(
    "payload",
    [
        b"\x0b",  # field 1 as a group start
        b"\x0a\x08" + bytes(8),  # t (a double) as length-delimited
        b"\x1a\x07" + bytes(7),  # packed q of 7 bytes: not whole doubles
        b"\x62\x07" + bytes(7),  # packed a_rows of 7 bytes
        b"\x1a\x10" + bytes(8),  # length past the end of the message
        b"\x09\x00\x00",  # a double cut short
        b"\x00\x01",  # field 0
        b"\xa8\x01" + b"\xff" * 10 + b"\x01",  # varint of 11 bytes
        b"\x8a\x01\x02\x01\x81",  # packed active ending inside a varint
        b"\x0e",  # wire type 6
        b"\xad\x01" + bytes(4),  # status (a varint) as fixed32
        b"\x78",  # an unpacked distance_points entry's tag (one byte) and nothing after it
        b"\xa8\x01",  # status's tag (two bytes) and nothing after it
        b"\x62",  # a_rows' tag without its length
        b"\x80\x80",  # a tag cut short
    ],
)
def test_what_it_cannot_read_goes_to_the_general_path(payload: bytes) -> None:
    assert _parse([PAYLOADS[0], PAYLOADS[1] + payload]) is None


def _outcome(path: Path, read: str) -> pa.Table | str:
    try:
        with LogFile(path) as log:
            if read == "general":
                return general_cycles_arrow(log, log_joints(log))
            return log_cycles_arrow(log)
    except LogError as exc:
        return f"{type(exc).__name__}: {exc}"


def _check(path: Path, outcomes: dict[str, int]) -> None:
    want, got = _outcome(path, "general"), _outcome(path, "reader")
    if isinstance(want, str):
        assert got == want
        outcomes["same error"] += 1
    else:
        assert isinstance(got, pa.Table), got
        _same(got, want)
        outcomes["same table"] += 1


@pytest.fixture(scope="module")
def small_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("direct") / "log.mcap"
    _write(path, list(synthetic_cycles(300)), chunk_size=8 << 10, foxglove=False)
    return path


def test_a_damaged_file_gets_the_general_answer(small_log: Path, tmp_path: Path) -> None:
    """Flipped bits and cuts anywhere in the file (chunks, the summary): the reader gives the
    general path's table or raises its error, with its message."""
    rng = random.Random(11)
    data = small_log.read_bytes()
    outcomes = {"same table": 0, "same error": 0}
    for i in range(60):
        b = bytearray(data[: rng.randrange(len(data))] if i % 4 == 0 else data)
        for _ in range(1 + i % 3):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        p = tmp_path / f"v{i}.mcap"
        p.write_bytes(bytes(b))
        _check(p, outcomes)
    assert outcomes["same error"] > 10, outcomes


def test_damaged_cycles_get_the_general_answer(
    small_log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Bytes changed inside the chunks after their CRC is checked (what a writer's bug or a
    damage the CRC cannot see leaves): records and messages that do not parse, tags turned
    into other fields or wire types, values changed. Both paths read the same changed bytes;
    the reader gives the general path's table (a value changed) or its error."""
    decode = reader._decode
    outcomes = {"same table": 0, "same error": 0}

    def damaged(body, path, offset, into, *, seed):  # type: ignore[no-untyped-def]
        data, start, end = decode(body, path, offset, into)
        rng = random.Random(seed * 7919 + offset)
        if rng.random() > 0.03:  # one chunk in about 30 of the log's ~40
            return data, start, end
        b = bytearray(data)
        for _ in range(1 + seed % 2):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b), start, end

    for seed in range(100):
        monkeypatch.setattr(reader, "_decode", lambda *a, seed=seed: damaged(*a, seed=seed))
        _check(small_log, outcomes)
    # both answers are exercised; how many damages become errors varies from run to run (the
    # log's records carry wall-clock times, so its chunks' offsets and bytes move: 4 to 20 of
    # the 100 seen), so the bound asks for one, not a share
    assert outcomes["same error"] > 0 and outcomes["same table"] > 20, outcomes
