"""The records of a decompressed chunk found by one compiled pass (numba, planner/jit.py):
a 1 MiB chunk holds a few thousand records, which a Python loop over ``struct`` headers
walked at about a microsecond each."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit

I64 = NDArray[np.int64]

OK, HEADER_PAST_END, RECORD_PAST_END, MESSAGE_TOO_SHORT, UNKNOWN_CHANNEL = range(5)
MESSAGE_HEADER = 22
"""channel id u16, sequence u32, log time u64, publish time u64."""
OTHER_NAMES, OTHER_EVENTS = 1, 2


@njit
def scan_messages(
    data: NDArray[np.uint8],
    op_message: int,
    cycle_channel: int,
    names_channel: int,
    event_channel: int,
    known: NDArray[np.bool_],
) -> tuple[int, int, I64, I64, I64, I64, I64]:
    """(status, channel of an unknown-channel message, cycle payload starts, ends, then kind
    (OTHER_NAMES / OTHER_EVENTS), start and end of the name-table and event payloads, in
    record order). `known[ch]`: channel ch is defined (65536 entries); a channel id of -1
    matches nothing. Stops at the first damage, with its status."""
    end = data.shape[0]
    cap = end // (9 + MESSAGE_HEADER) + 1
    starts = np.empty(cap, np.int64)
    ends = np.empty(cap, np.int64)
    kinds = np.empty(cap, np.int64)
    o_starts = np.empty(cap, np.int64)
    o_ends = np.empty(cap, np.int64)
    nc = 0
    no = 0
    p = 0
    status = OK
    bad = -1
    while p < end:
        if p + 9 > end:
            status = HEADER_PAST_END
            break
        op = data[p]
        ln = np.uint64(0)
        for k in range(8):
            ln |= np.uint64(data[p + 1 + k]) << np.uint64(8 * k)
        a = p + 9
        if ln > np.uint64(end - a):
            status = RECORD_PAST_END
            break
        b = a + int(ln)
        if op == op_message:
            if b - a < MESSAGE_HEADER:
                status = MESSAGE_TOO_SHORT
                break
            ch = int(data[a]) | (int(data[a + 1]) << 8)
            if ch == cycle_channel:
                starts[nc] = a + MESSAGE_HEADER
                ends[nc] = b
                nc += 1
            elif ch in (names_channel, event_channel):
                kinds[no] = OTHER_NAMES if ch == names_channel else OTHER_EVENTS
                o_starts[no] = a + MESSAGE_HEADER
                o_ends[no] = b
                no += 1
            elif not known[ch]:
                status = UNKNOWN_CHANNEL
                bad = ch
                break
        p = b
    return (
        status,
        bad,
        starts[:nc].copy(),
        ends[:nc].copy(),
        kinds[:no].copy(),
        o_starts[:no].copy(),
        o_ends[:no].copy(),
    )
