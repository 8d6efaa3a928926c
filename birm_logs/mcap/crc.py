"""CRC-32 (the IEEE polynomial of zlib and MCAP) for the strict reader's checks.

ISA-L's (the `isal` package: carry-less multiplication, ~8 GB/s here) where it is installed,
zlib's (~2 GB/s, the interpreter's own zlib 1.2.13) otherwise: the same function, bit for bit
(tests/logs/test_crc.py). A strict read checks every byte it decompresses and, when it leaves
the Foxglove chunks closed, the whole data section, so the CRC was a third of the read's floor.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable

_Crc = Callable[[bytes | bytearray | memoryview, int], int]


def _fastest() -> tuple[_Crc, str]:
    try:
        from isal import isal_zlib
    except ImportError:  # a platform without its wheel: zlib's, slower, the same values
        return zlib.crc32, "zlib"
    return isal_zlib.crc32, "isal"


crc32, CRC_IMPLEMENTATION = _fastest()
"""``crc32(data, value=0)`` as ``zlib.crc32``; which library it comes from."""
