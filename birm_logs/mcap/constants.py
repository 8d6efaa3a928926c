"""Constants of the MCAP container format that more than one module needs."""

from __future__ import annotations

MAGIC = b"\x89MCAP0\r\n"
"""The 8 bytes every MCAP file starts and ends with (MCAP spec, "Magic")."""
