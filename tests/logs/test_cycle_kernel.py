"""The compiled birm.Cycle parser (birm_logs/format/cycle_kernel.py) hands every message it
cannot read exactly to the protobuf runtime: None for a group, a known field with a wire type
the schema does not give it, a truncated value or length, field 0, an over-long varint."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from birm_logs.format.columns import Columns
from birm_logs.format.cycle_decoder import decode_fast, decode_reference

GOOD = b"\x09" + struct.pack("<d", 1.25) + b"\x11" + struct.pack("<Q", 7)  # t = 1.25, index 7


def _decode(payload: bytes) -> Columns | None:
    buf = np.frombuffer(GOOD + payload, np.uint8)
    return decode_fast(buf, np.array([0, len(GOOD)]), np.array([len(GOOD), len(buf)]))


def test_a_good_message_is_read() -> None:
    cols = _decode(GOOD + b"\xa8\x01\x02")  # status = 2 (field 21, varint)
    ref = decode_reference([GOOD, GOOD + b"\xa8\x01\x02"])
    assert cols is not None
    for k in ref.scalars:
        assert cols.scalars[k].tobytes() == ref.scalars[k].tobytes(), k


@pytest.mark.parametrize(
    "payload",
    [
        b"\x0b",  # field 1 as a group start
        b"\x0a\x08" + bytes(8),  # t (a double) as length-delimited
        b"\x1a\x07" + bytes(7),  # packed q of 7 bytes: not whole doubles
        b"\x1a\x10" + bytes(8),  # length past the end of the message
        b"\x09\x00\x00",  # a double cut short
        b"\x00\x01",  # field 0
        b"\xa8\x01" + b"\xff" * 10 + b"\x01",  # varint of 11 bytes
        b"\x8a\x01\x02\x01\x81",  # packed active ending inside a varint
        b"\x0e",  # wire type 6
    ],
)
def test_what_it_cannot_read_goes_to_the_runtime(payload: bytes) -> None:
    assert _decode(payload) is None


def test_unknown_fields_are_skipped() -> None:
    unknown = b"\xf8\x07\x05" + b"\xfa\x07\x02ab" + b"\xfd\x07" + bytes(4) + b"\xf9\x07" + bytes(8)
    cols = _decode(GOOD + unknown)
    assert cols is not None
    assert cols.scalars["t"].tolist() == [1.25, 1.25]
    assert cols.scalars["index"].tolist() == [7, 7]
