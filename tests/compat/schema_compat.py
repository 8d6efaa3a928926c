"""What a newer birm schema may change relative to a frozen one (schemas/birm/SCHEMA.md).

`incompatibilities(old, new)` lists every change of `new` that a reader of `old` logs, or an
old reader of `new` logs, could trip over: a message, field or enum value gone without being
`reserved`, a field number or enum number given another name, type, label or element type, a
reserved number or name taken into use again. Additions (new messages, fields, enum values)
are the only changes it lets through.
"""

from __future__ import annotations

from google.protobuf.descriptor_pb2 import (
    DescriptorProto,
    EnumDescriptorProto,
    FieldDescriptorProto,
    FileDescriptorSet,
)

Messages = dict[str, DescriptorProto]
Enums = dict[str, EnumDescriptorProto]


def _walk(fds: FileDescriptorSet) -> tuple[Messages, Enums]:
    messages: Messages = {}
    enums: Enums = {}

    def visit(prefix: str, msgs: list[DescriptorProto], ens: list[EnumDescriptorProto]) -> None:
        for e in ens:
            enums[f"{prefix}.{e.name}"] = e
        for m in msgs:
            name = f"{prefix}.{m.name}"
            messages[name] = m
            visit(name, list(m.nested_type), list(m.enum_type))

    for f in fds.file:
        visit(f.package, list(f.message_type), list(f.enum_type))
    return messages, enums


def _reserved(ranges: object, names: object, number: int, name: str) -> bool:
    """`number` and `name` are both reserved (a removed field or value must keep both)."""
    in_range = any(r.start <= number < r.end for r in ranges)  # type: ignore[attr-defined]
    return in_range and name in list(names)  # type: ignore[call-overload]


def _reserved_enum(e: EnumDescriptorProto, number: int, name: str) -> bool:
    # enum reserved ranges are inclusive at both ends, message ones exclusive at the end
    in_range = any(r.start <= number <= r.end for r in e.reserved_range)
    return in_range and name in list(e.reserved_name)


def _field_shape(f: FieldDescriptorProto) -> tuple[object, ...]:
    """Everything of a field that its readers rely on: name, wire type, label, element type,
    proto3 `optional` (presence) and packing."""
    packed = f.options.packed if f.options.HasField("packed") else None
    return (
        f.name,
        FieldDescriptorProto.Type.Name(f.type),
        FieldDescriptorProto.Label.Name(f.label),
        f.type_name,
        "proto3 optional" if f.proto3_optional else "",
        packed,
    )


def _check_message(name: str, old: DescriptorProto, new: DescriptorProto) -> list[str]:
    problems: list[str] = []
    new_fields = {f.number: f for f in new.field}
    for f in old.field:
        g = new_fields.get(f.number)
        if g is None:
            if not _reserved(new.reserved_range, new.reserved_name, f.number, f.name):
                problems.append(
                    f"{name}.{f.name} = {f.number} removed without `reserved {f.number}; "
                    f'reserved "{f.name}";`'
                )
        elif _field_shape(g) != _field_shape(f):
            problems.append(
                f"{name} field {f.number} changed: {_field_shape(f)} -> {_field_shape(g)}"
            )
    for g in new.field:
        if any(r.start <= g.number < r.end for r in old.reserved_range) or g.name in list(
            old.reserved_name
        ):
            problems.append(f"{name}.{g.name} = {g.number} reuses a reserved number or name")
        old_same_name = [f for f in old.field if f.name == g.name and f.number != g.number]
        if old_same_name:
            problems.append(f"{name}.{g.name} renumbered {old_same_name[0].number} -> {g.number}")
    for r in old.reserved_range:
        if not any(s.start <= r.start and r.end <= s.end for s in new.reserved_range):
            problems.append(f"{name}: reserved range {r.start}..{r.end - 1} dropped")
    for n in old.reserved_name:
        if n not in list(new.reserved_name):
            problems.append(f'{name}: reserved name "{n}" dropped')
    return problems


def _check_enum(name: str, old: EnumDescriptorProto, new: EnumDescriptorProto) -> list[str]:
    problems: list[str] = []
    new_values = {v.number: v.name for v in new.value}
    for v in old.value:
        if v.number not in new_values:
            if not _reserved_enum(new, v.number, v.name):
                problems.append(f"{name}.{v.name} = {v.number} removed without `reserved`")
        elif new_values[v.number] != v.name:
            problems.append(f"{name} value {v.number} renamed {v.name} -> {new_values[v.number]}")
    old_names = {v.name: v.number for v in old.value}
    for v in new.value:
        if v.name in old_names and old_names[v.name] != v.number:
            problems.append(f"{name}.{v.name} renumbered {old_names[v.name]} -> {v.number}")
        if any(r.start <= v.number <= r.end for r in old.reserved_range) or v.name in list(
            old.reserved_name
        ):
            problems.append(f"{name}.{v.name} = {v.number} reuses a reserved number or name")
    return problems


def incompatibilities(old: FileDescriptorSet, new: FileDescriptorSet) -> list[str]:
    """Every change from `old` to `new` that is not a pure addition; empty when compatible."""
    old_msgs, old_enums = _walk(old)
    new_msgs, new_enums = _walk(new)
    problems: list[str] = []
    for name, m in old_msgs.items():
        if name not in new_msgs:
            problems.append(f"message {name} removed (logs of the old version carry it)")
        else:
            problems += _check_message(name, m, new_msgs[name])
    for name, e in old_enums.items():
        if name not in new_enums:
            problems.append(f"enum {name} removed")
        else:
            problems += _check_enum(name, e, new_enums[name])
    old_pkgs = {(f.name, f.package, f.syntax) for f in old.file}
    new_pkgs = {(f.name, f.package, f.syntax) for f in new.file}
    problems += [f"file {n} (package {p}, {s}) gone or changed" for n, p, s in old_pkgs - new_pkgs]
    return problems
