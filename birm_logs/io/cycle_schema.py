"""The birm.Cycle schema a log embeds, checked against ours (`check_descriptor`): every field
both define has the same number, type and label."""

from __future__ import annotations

from pathlib import Path

from google.protobuf.descriptor_pb2 import FileDescriptorProto, FileDescriptorSet
from google.protobuf.message import DecodeError

from birm_logs.errors import CorruptLogError, NotBirmLogError, SchemaVersionError
from birm_logs.format.proto import cycle_pb2
from birm_logs.mcap.kept import Kept


def _expected_fields() -> dict[str, tuple[int, int, int]]:
    fdp = FileDescriptorProto()
    cycle_pb2.DESCRIPTOR.CopyToProto(fdp)
    (mt,) = [m for m in fdp.message_type if m.name == "Cycle"]
    return {f.name: (f.number, f.type, f.label) for f in mt.field}


_EXPECTED_FIELDS = _expected_fields()


_AGREEING_KEPT = 16
_AGREEING: Kept[bytes, bool] = Kept(_AGREEING_KEPT)
"""Schema data `check_descriptor` passed, by its bytes (a log read again, or another of the
same writer, embeds the same ~1 kB: its parse took ~30 us a read). At most _AGREEING_KEPT."""


def check_descriptor(data: bytes, path: Path) -> None:
    """The log's embedded birm.Cycle must agree with ours on every field both define."""
    if _AGREEING.get(data):
        return
    _check_descriptor_fields(data, path)
    _AGREEING.put(bytes(data), True)


def _check_descriptor_fields(data: bytes, path: Path) -> None:
    try:
        fds = FileDescriptorSet.FromString(data)
    except DecodeError:
        raise CorruptLogError("the birm.Cycle schema does not parse", path) from None
    for fd in fds.file:
        if fd.package != "birm":
            continue
        for mt in fd.message_type:
            if mt.name != "Cycle":
                continue
            for fld in mt.field:
                want = _EXPECTED_FIELDS.get(fld.name)
                got = (fld.number, fld.type, fld.label)
                if want is not None and want != got:
                    raise SchemaVersionError(
                        f"birm.Cycle field {fld.name!r} is {got} in the log, {want} here", path
                    )
            return
    raise NotBirmLogError("the schema data does not define birm.Cycle", path)


def clear_kept() -> None:
    """Forget the schemas that agreed (a process's first read, for the benchmark)."""
    _AGREEING.clear()
