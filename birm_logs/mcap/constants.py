"""Constants of the MCAP container format that more than one module needs."""

from __future__ import annotations

MAGIC = b"\x89MCAP0\r\n"
"""The 8 bytes every MCAP file starts and ends with (MCAP spec, "Magic")."""

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 7, 8, 9, 10
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 11, 12, 13, 14, 15
"""The record opcodes (MCAP spec, "Records")."""
