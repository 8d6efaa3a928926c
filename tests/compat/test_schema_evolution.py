"""The current schema (birm_logs/format/proto/cycle_pb2, generated from
schemas/birm/cycle.proto) only adds to every frozen one (tests/fixtures/schemas/<version>/), by
the rules of schemas/birm/SCHEMA.md; and the checker of those rules catches each kind of
breaking change."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from freeze_fixtures import DESCRIPTOR, LOGS, SCHEMAS
from google.protobuf.descriptor_pb2 import DescriptorProto, FieldDescriptorProto, FileDescriptorSet
from mcap.records import Schema
from mcap.stream_reader import StreamReader
from schema_compat import incompatibilities

from birm_logs.format.names import SCHEMA_VERSION, SchemaName
from birm_logs.format.schema import file_descriptor_set

FROZEN = sorted(SCHEMAS.glob(f"*/{DESCRIPTOR}"))


def _parse(data: bytes) -> FileDescriptorSet:
    fds = FileDescriptorSet()
    fds.ParseFromString(data)
    return fds


def _current() -> FileDescriptorSet:
    return _parse(file_descriptor_set())


def test_a_frozen_schema_exists() -> None:
    assert FROZEN, "tests/fixtures/schemas/ holds no frozen schema"


@pytest.mark.parametrize("frozen", FROZEN, ids=lambda p: p.parent.name)
def test_current_schema_only_adds_to_a_frozen_one(frozen: Path) -> None:
    problems = incompatibilities(_parse(frozen.read_bytes()), _current())
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("frozen", FROZEN, ids=lambda p: p.parent.name)
def test_schema_version_never_goes_back(frozen: Path) -> None:
    (old_file,) = _parse(frozen.read_bytes()).file
    (enum,) = [e for e in old_file.enum_type if e.name == "SchemaVersion"]
    old_version = {v.name: v.number for v in enum.value}["SCHEMA_VERSION_CURRENT"]
    assert old_version <= SCHEMA_VERSION


@pytest.mark.parametrize("log", sorted(LOGS.glob("*/*.mcap")), ids=lambda p: p.stem)
def test_frozen_logs_embed_their_frozen_schema(log: Path) -> None:
    """Ties the two kinds of fixture: the descriptor frozen for a version is what that
    version's logs carry."""
    frozen = _parse((SCHEMAS / log.parent.name / DESCRIPTOR).read_bytes())
    with log.open("rb") as f:  # read as a stream: the truncated fixture has no summary
        schema = next(
            r
            for r in StreamReader(f).records
            if isinstance(r, Schema) and r.name == SchemaName.CYCLE
        )
    assert _parse(schema.data) == frozen


# ------------------------------------------------------------------ the checker itself


def _cycle(fds: FileDescriptorSet) -> DescriptorProto:
    (msg,) = [m for m in fds.file[0].message_type if m.name == "Cycle"]
    return msg


def _field(msg: DescriptorProto, name: str) -> FieldDescriptorProto:
    (f,) = [f for f in msg.field if f.name == name]
    return f


def _remove(msg: DescriptorProto, name: str) -> None:
    msg.field.remove(_field(msg, name))


def _reserve(msg: DescriptorProto, number: int, name: str) -> None:
    r = msg.reserved_range.add()
    r.start, r.end = number, number + 1
    msg.reserved_name.append(name)


def _add_optional(fds: FileDescriptorSet) -> None:
    """What issue-style additions look like: a new `optional double` with an unused number."""
    msg = _cycle(fds)
    number = max(f.number for f in msg.field) + 1  # unused whatever was added since
    f = msg.field.add(name="zz_added", number=number, type=FieldDescriptorProto.TYPE_DOUBLE)
    f.label = FieldDescriptorProto.LABEL_OPTIONAL
    f.json_name = "zzAdded"
    f.proto3_optional = True
    f.oneof_index = len(msg.oneof_decl)
    msg.oneof_decl.add(name="_zz_added")


def _remove_reserved(fds: FileDescriptorSet) -> None:
    _remove(_cycle(fds), "residual")
    _reserve(_cycle(fds), 19, "residual")


def _add_enum_value(fds: FileDescriptorSet) -> None:
    (status,) = [e for e in fds.file[0].enum_type if e.name == "Status"]
    status.value.add(name="STATUS_ZZ_ADDED", number=max(v.number for v in status.value) + 1)


COMPATIBLE: dict[str, Callable[[FileDescriptorSet], None]] = {
    "add optional field": _add_optional,
    "remove field, reserve number and name": _remove_reserved,
    "add enum value": _add_enum_value,
    "add message": lambda fds: fds.file[0].message_type.add(name="ZzAdded"),
}


def _retype(fds: FileDescriptorSet) -> None:
    _field(_cycle(fds), "iterations").type = FieldDescriptorProto.TYPE_UINT32


def _to_singular(fds: FileDescriptorSet) -> None:
    _field(_cycle(fds), "q").label = FieldDescriptorProto.LABEL_OPTIONAL


def _reuse_number(fds: FileDescriptorSet) -> None:
    msg = _cycle(fds)
    _remove(msg, "residual")
    msg.field.add(name="residual_inf", number=19, type=FieldDescriptorProto.TYPE_DOUBLE)


def _reuse_reserved(fds: FileDescriptorSet) -> None:
    msg = _cycle(fds)
    _reserve(msg, 1000, "old")
    old = FileDescriptorSet()
    old.CopyFrom(fds)
    msg.field.add(name="new", number=1000, type=FieldDescriptorProto.TYPE_DOUBLE)
    problems = incompatibilities(old, fds)
    assert any("reuses a reserved" in p for p in problems), problems


def _renumber_enum(fds: FileDescriptorSet) -> None:
    (status,) = [e for e in fds.file[0].enum_type if e.name == "Status"]
    (ok,) = [v for v in status.value if v.name == "STATUS_OK"]
    ok.number = 7


BREAKING: dict[str, Callable[[FileDescriptorSet], None]] = {
    "remove field without reserved": lambda fds: _remove(_cycle(fds), "residual"),
    "remove field, reserve the number only": lambda fds: (
        _remove(_cycle(fds), "residual"),
        _cycle(fds).reserved_range.add(start=19, end=20),
    ),
    "retype fixed32 -> uint32": _retype,
    "repeated -> singular": _to_singular,
    "rename field": lambda fds: setattr(_field(_cycle(fds), "b"), "name", "rhs"),
    "reuse a number": _reuse_number,
    "renumber enum value": _renumber_enum,
    "remove message": lambda fds: fds.file[0].message_type.remove(
        next(m for m in fds.file[0].message_type if m.name == "Event")
    ),
    "rename package": lambda fds: setattr(fds.file[0], "package", "birm2"),
}


@pytest.mark.parametrize("change", COMPATIBLE, ids=str)
def test_checker_lets_additions_through(change: str) -> None:
    new = _current()
    COMPATIBLE[change](new)
    assert new != _current()
    assert incompatibilities(_current(), new) == []


@pytest.mark.parametrize("change", BREAKING, ids=str)
def test_checker_flags_breaking_changes(change: str) -> None:
    new = _current()
    BREAKING[change](new)
    assert incompatibilities(_current(), new) != []


def test_checker_flags_reuse_of_a_reserved_number() -> None:
    _reuse_reserved(_current())
