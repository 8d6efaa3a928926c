"""The protobuf schema data embedded in every birm log."""

from __future__ import annotations

from functools import cache

from google.protobuf.descriptor_pb2 import FileDescriptorSet

from birm_logs.format.proto import cycle_pb2


@cache
def file_descriptor_set() -> bytes:
    """Serialized FileDescriptorSet of ``birm/cycle.proto`` (the MCAP schema data of every
    birm channel; the file has no imports)."""
    fds = FileDescriptorSet()
    cycle_pb2.DESCRIPTOR.CopyToProto(fds.file.add())
    return fds.SerializeToString()
