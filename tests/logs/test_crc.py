"""The strict reader's CRC-32 (birm_logs/mcap/crc.py) is zlib's function, and the fast one is the
one the reader uses; a chunk whose bytes changed still fails its check."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

from birm_logs.errors import CorruptChunkError
from birm_logs.mcap import crc, reader


def test_the_same_values_as_zlib() -> None:
    rng = np.random.default_rng(5)
    for size in (0, 1, 3, 7, 8, 15, 16, 63, 64, 255, 4096, 100_003, 1 << 20):
        data = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
        for start in (0, 1, 0xFFFFFFFF, 0x12345678):
            assert crc.crc32(data, start) == zlib.crc32(data, start)
    assert crc.crc32(memoryview(b"birm"), 0) == zlib.crc32(b"birm")
    chained = crc.crc32(b"world", crc.crc32(b"hello ", 0))
    assert chained == zlib.crc32(b"hello world")


def test_the_reader_checks_with_isal_where_installed() -> None:
    """isal is in the lock (pyproject's dependencies): its CRC is the one taken."""
    pytest.importorskip("isal")
    from isal import isal_zlib

    assert crc.CRC_IMPLEMENTATION == "isal"
    assert crc.crc32 is isal_zlib.crc32
    assert reader.crc32 is isal_zlib.crc32


def test_a_changed_byte_fails_the_chunk_crc(tmp_path: Path) -> None:
    """A chunk record re-made with its data changed after the CRC was taken (uncompressed, so
    the byte reaches the check)."""
    import struct

    data = b"\x05" + struct.pack("<Q", 0) + b"some chunk bytes"
    good = zlib.crc32(data)
    comp = b""  # the compression name: none
    body = (
        struct.pack("<QQQI", 0, 0, len(data), good)
        + struct.pack("<I", len(comp))
        + comp
        + struct.pack("<Q", len(data))
    )
    assert reader.decode_chunk(body + data, tmp_path, 0).data == data
    bad = bytearray(data)
    bad[-1] ^= 1
    with pytest.raises(CorruptChunkError, match="CRC"):
        reader.decode_chunk(body + bytes(bad), tmp_path, 0)
