"""Chunk layout: a sealed chunk split in two self-contained chunks, the channels a birm reader
needs (/birm/cycle, the name table, events) apart from those it does not (the Foxglove ones,
``McapFileWriter.keep_apart``).

Why: the Foxglove channels are about 40 % of a log's uncompressed bytes. In chunks of their
own, birm's strict readers leave them closed (their bytes are vouched for by the data-section
CRC, birm_logs/io/log_file.py), so a read decompresses and checks only what it decodes; every
other reader (Foxglove, rerun, the mcap tools) reads chunks of any channels, overlapping in
time, through the chunk indexes. The cost: zstd no longer finds the joint positions of
/joint_states and /tf next to those of /birm/cycle, about 3 % more bytes (5 % on random data).
"""

from __future__ import annotations

import numpy as np
from mcap.opcode import Opcode

Piece = tuple[bytes, dict[int, bytes], int, int]


def split_chunk(data: bytes, index: dict[int, bytes], apart: frozenset[int]) -> list[Piece]:
    """``data`` (Schema and Channel records, then message records back to back; ``index``: each
    channel's (log time, offset) pairs) as (data, index, start time, end time) of two chunks:
    the messages of the channels not in ``apart``, then of those in it, each in their order,
    each chunk starting with the Channel records of its side and the Schema records they use."""
    view = memoryview(data)
    cids = [c for c, a in index.items() if len(a)]
    entries = [np.frombuffer(index[c], dtype=np.uint64).reshape(-1, 2) for c in cids]
    offsets = np.concatenate([e[:, 1] for e in entries]).astype(np.int64)
    times = np.concatenate([e[:, 0] for e in entries])
    channel = np.repeat(np.array(cids, dtype=np.int64), [len(e) for e in entries])
    order = np.argsort(offsets, kind="stable")
    offsets, times, channel = offsets[order], times[order], channel[order]
    k = offsets.size
    # a message's record runs to the next one (or the end of the chunk)
    starts = np.append(offsets, len(data))
    lengths = np.diff(starts)
    side = np.isin(channel, np.array(sorted(apart), dtype=np.int64))
    records = _preamble_records(view[: int(offsets[0])])
    cut = np.flatnonzero(np.diff(side.astype(np.int8))) + 1
    run_from = np.concatenate([[0], cut])
    run_to = np.append(cut, k)
    pieces: list[Piece] = []
    for keep in (False, True):
        mine = side == keep
        if not mine.any():
            continue
        channels = [(c, sid, rec) for c, sid, rec in records if (c in apart) == keep]
        used = {sid for _, sid, _ in channels}
        preamble = [rec for c, sid, rec in records if c < 0 and sid in used]
        preamble += [rec for _, _, rec in channels]
        start = sum(len(r) for r in preamble)
        runs = side[run_from] == keep
        spans = zip(starts[run_from[runs]].tolist(), starts[run_to[runs]].tolist(), strict=True)
        body = b"".join([*preamble, *(view[a:b] for a, b in spans)])
        new = start + np.cumsum(lengths[mine]) - lengths[mine]
        sub: dict[int, bytes] = {}
        ch, t = channel[mine], times[mine]
        for c in cids:
            sel = ch == c
            if sel.any():
                pairs = np.column_stack([t[sel], new[sel].astype(np.uint64)])
                sub[c] = pairs.astype("<u8").tobytes()
        pieces.append((body, sub, int(t.min()), int(t.max())))
    return pieces


def _preamble_records(view: memoryview) -> list[tuple[int, int, memoryview]]:
    """The Schema and Channel records a chunk starts with: (−1, schema id, record) and
    (channel id, its schema id, record)."""
    out = []
    p = 0
    while p < len(view):
        n = 9 + int.from_bytes(view[p + 1 : p + 9], "little")
        rec = view[p : p + n]
        first = int.from_bytes(rec[9:11], "little")
        if rec[0] == Opcode.SCHEMA:
            out.append((-1, first, rec))
        else:
            out.append((first, int.from_bytes(rec[11:13], "little"), rec))
        p += n
    return out
