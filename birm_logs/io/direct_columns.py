"""The cycles table of a usual log read in one pass into its columns (`direct_table`,
birm_logs/io/direct_kernel.py), or None when the log needs the general path
(`cycle_columns.iter_columns` + `parts_to_arrow`), which gives the same table.

A usual log: read strictly, not a field log, a URDF that builds, at least one cycle, and every
cycle's vector fields as wide as the table's columns (plan_velocity absent from every cycle of a
planner without a plan layer). Anything else (a ragged field, a message the one-pass parser
leaves to the protobuf runtime, damage) goes the general way, so errors and padding are the
ones it always gave: the chunks are then read a second time, which only such logs pay.

Memory: every value is written once, into the array the table keeps. Fresh pages cost about
as much as the values' copy on this machine (a page fault per 4 KiB), so nothing is grown by
copying in the usual case: the rows come from the summary's cycle count, and each list's room
from its entries in the first chunk (counted by a first run of the kernel over that chunk
only), scaled to the count; a list that outgrows it is moved once to twice its need. The arrays
are Arrow buffers (`_empty`), so a read after a read writes into pages its allocator kept.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from birm_logs.errors import LogError
from birm_logs.format.columns import (
    DOUBLE_LISTS,
    DOUBLE_SCALARS,
    FIXED32_SCALARS,
    FIXED64_SCALARS,
    UINT_LISTS,
    VARINT_SCALARS,
    Columns,
)
from birm_logs.io import direct_kernel as dk
from birm_logs.io.cycle_columns import (
    FIXED_FIELDS,
    JOINT_FIELDS,
    POSE_WIDTH,
    VECTOR_WIDTHS,
    Joints,
    NameTable,
    columns_to_arrow,
    is_field_log,
)
from birm_logs.io.log_file import LogFile
from birm_logs.io.single_read import single_read
from birm_logs.mcap.record_scan import MESSAGE_HEADER

I64 = NDArray[np.int64]
VAR_DOUBLES = tuple(name for name in DOUBLE_LISTS.values() if name not in FIXED_FIELDS)
LISTS = (*VAR_DOUBLES, *UINT_LISTS.values())
"""The variable lists in slot order: the double ones, then the uint ones."""
SCALARS_64 = (*DOUBLE_SCALARS.values(), *FIXED64_SCALARS.values())
SCALARS_32 = (*FIXED32_SCALARS.values(), *VARINT_SCALARS.values())
"""The scalar columns of the kernel's uint64 and uint32 column stores, in their order."""
PLAN_VELOCITY = "plan_velocity"
MAX_ENTRIES = 2**31 - 2
"""More entries in a list than int32 offsets count: the general path (a large list)."""
BYTES_PER_ENTRY = np.array([8] * len(VAR_DOUBLES) + [1] * len(UINT_LISTS), np.int64)
"""The fewest bytes of a message an entry of each list takes (a double; a varint index)."""
FIRST_ROOM_BYTES = 4 << 20
"""A first chunk up to this size gets room for the entries its bytes can hold (~1 MiB chunks,
the recorder's: 3 MiB for the double lists and 12 MiB for the index ones, of which the pages
not written to take no memory), any larger one is counted by a first run of the kernel."""
MESSAGE_RECORD = 9 + MESSAGE_HEADER
"""The fewest bytes a cycle takes in a chunk (an MCAP Message record of an empty message)."""
ROOM = 2.0
"""A list's room: its entries per cycle in the first chunk, times the cycles, times this (room
not written to takes no memory; a list that grows later in a run moves less often)."""


def _empty(n: int, dtype: type | np.dtype) -> np.ndarray:
    """``np.empty(n, dtype)`` in a buffer of Arrow's allocator (mimalloc), which keeps freed
    pages mapped: the next read reuses a finished table's memory instead of faulting fresh pages
    in (a 100 MB table: ~30 ms of page faults a read at load, a third of the parse's time)."""
    dt = np.dtype(dtype)
    return np.frombuffer(pa.allocate_buffer(n * dt.itemsize), dt)


def _tables() -> tuple[I64, I64]:
    """(kind, slot) of every field number up to the largest known one (SKIP: unknown); a
    scalar's slot is its column in its store, a list's its place in LISTS."""
    by_name: dict[str, tuple[int, int]] = {}
    for group, code in (
        (DOUBLE_SCALARS, dk.F64),
        (FIXED64_SCALARS, dk.FIX64),
        (FIXED32_SCALARS, dk.FIX32),
        (VARINT_SCALARS, dk.VARINT),
    ):
        store = SCALARS_64 if code in (dk.F64, dk.FIX64) else SCALARS_32
        for name in group.values():
            by_name[name] = (code, store.index(name))
    for i, name in enumerate(FIXED_FIELDS):
        by_name[name] = (dk.FIXED_LIST, i)
    for i, name in enumerate(LISTS):
        by_name[name] = (dk.DOUBLE_LIST if name in VAR_DOUBLES else dk.UINT_LIST, i)
    numbers = {
        **DOUBLE_SCALARS,
        **FIXED64_SCALARS,
        **FIXED32_SCALARS,
        **VARINT_SCALARS,
        **DOUBLE_LISTS,
        **UINT_LISTS,
    }
    kind = np.zeros(max(numbers) + 1, np.int64)
    slot = np.zeros(max(numbers) + 1, np.int64)
    for number, name in numbers.items():
        kind[number], slot[number] = by_name[name]
    return kind, slot


KIND, SLOT = _tables()


def _widths(n_joints: int) -> I64:
    width = {**dict.fromkeys(JOINT_FIELDS, n_joints), **VECTOR_WIDTHS}
    width["base_pose"] = POSE_WIDTH
    width[PLAN_VELOCITY] = n_joints
    return np.array([width[name] for name in FIXED_FIELDS], np.int64)


class _Columns:
    """The table's columns for ``cap`` rows (grown as the cycles come) and its lists."""

    def __init__(self, widths: I64, cap: int) -> None:
        self.widths = widths
        self.base = len(SCALARS_64) + np.concatenate([[0], np.cumsum(widths[:-1])]).astype(np.int64)
        self.n64 = len(SCALARS_64) + int(widths.sum())
        self.cursors = np.zeros(len(LISTS), np.int64)
        self.mismatch = np.zeros(2 * len(widths), np.int64)
        self.rows = 0
        self._alloc(max(cap, 1))
        self.room = np.zeros(len(LISTS), np.int64)
        self.dvals = [np.empty(0, np.uint64) for _ in VAR_DOUBLES]
        self.uvals = [np.empty(0, np.uint32) for _ in UINT_LISTS]

    def _alloc(self, cap: int) -> None:
        self.cap = cap
        self.cols = _empty(self.n64 * cap, np.uint64)
        self.cols32 = _empty(len(SCALARS_32) * cap, np.uint32)
        self.offsets = _empty(len(LISTS) * (cap + 1), np.int32).reshape(len(LISTS), cap + 1)
        self.offsets[:, 0] = 0  # the kernel writes each row's end

    def ensure_rows(self, more: int) -> None:
        need = self.rows + more
        if need <= self.cap:
            return
        n, cap = self.rows, self.cap
        cols, cols32, offsets = self.cols, self.cols32, self.offsets
        self._alloc(max(need, 2 * cap))
        for new, was in ((self.cols, cols), (self.cols32, cols32)):
            for j in range(len(was) // cap):
                new[j * self.cap : j * self.cap + n] = was[j * cap : j * cap + n]
        self.offsets[:, : n + 1] = offsets[:, : n + 1]

    def make_room(self, room: I64) -> None:
        """Lists of ``room`` entries each (none made smaller), the entries written kept: a
        list whose room grows moves alone."""
        for s, (need, had) in enumerate(zip(room.tolist(), self.room.tolist(), strict=True)):
            if need <= had:
                continue
            lists = self.dvals if s < len(VAR_DOUBLES) else self.uvals
            at = s if s < len(VAR_DOUBLES) else s - len(VAR_DOUBLES)
            old = lists[at]
            new = _empty(need, old.dtype)
            c = min(int(self.cursors[s]), had)  # the entries written (a FULL run wrote fewer)
            new[:c] = old[:c]
            lists[at] = new
            self.room[s] = need

    def _run(self, buf: NDArray[np.uint8], starts: I64, ends: I64) -> int:
        return dk.parse_into(
            buf, starts, ends, self.rows, KIND, SLOT, self.widths, self.base, self.cap,
            self.cols, self.cols32, self.mismatch, tuple(self.dvals), tuple(self.uvals),
            self.room, self.offsets, self.cursors,
        )  # fmt: skip

    def parse(self, buf: NDArray[np.uint8], starts: I64, ends: I64, hint: int) -> bool:
        """The chunk's cycles as the next rows; False when the general path must decide.
        ``hint``: the cycles the log holds (the lists' room when this is the first chunk)."""
        self.ensure_rows(len(starts))
        first = not self.rows and not self.room.any()
        if first and len(buf) <= FIRST_ROOM_BYTES:
            # as many entries as the chunk's bytes can hold (a double takes 8 of them, an index
            # at least 1): the first chunk is parsed once, not run a first time to count them
            self.make_room(len(buf) // BYTES_PER_ENTRY + 1)
        cursors, mismatch = self.cursors.copy(), self.mismatch.copy()
        while (status := self._run(buf, starts, ends)) == dk.FULL:
            self._room_for_the_log(hint, len(starts))
            self.cursors[:], self.mismatch[:] = cursors, mismatch
        self.rows += len(starts)
        if first and status == dk.OK and hint > self.rows:
            self._room_for_the_log(hint, 0)
        return status == dk.OK and int(self.cursors.max()) <= MAX_ENTRIES

    def _room_for_the_log(self, hint: int, more: int) -> None:
        """The cursors count what each list needs after ``more`` rows beyond those parsed: room
        for the log's cycles at the entries per cycle so far (a list none of them had: one a
        cycle)."""
        rows = self.rows + more
        scale = max(ROOM * hint / rows, 1.5)
        self.make_room((scale * np.maximum(self.cursors, rows)).astype(np.int64) + 64)

    def column(self, j: int, dtype: type) -> np.ndarray:
        """Column j of the uint64 store (as ``dtype``)."""
        return self.cols[j * self.cap : j * self.cap + self.rows].view(dtype)

    def columns(self) -> tuple[Columns, dict[str, list[np.ndarray]]] | None:
        """The parsed rows as ``Columns`` (scalars and variable lists) and each vector field's
        columns; None when a vector field's width is not the table's in some cycle."""
        n, nfix = self.rows, len(self.widths)
        cols = Columns(n)
        dtype: type
        for j, name in enumerate(SCALARS_64):
            dtype = np.float64 if name in DOUBLE_SCALARS.values() else np.uint64
            cols.scalars[name] = self.column(j, dtype)
        for j, name in enumerate(SCALARS_32):
            dtype = np.uint32 if name in FIXED32_SCALARS.values() else np.int32
            cols.scalars[name] = self.cols32[j * self.cap : j * self.cap + n].view(dtype)
        vectors: dict[str, list[np.ndarray]] = {}
        planned = bool((cols.scalars["plan_status"] != 0).any())
        for s, name in enumerate(FIXED_FIELDS):
            bad, absent = int(self.mismatch[s]), int(self.mismatch[nfix + s])
            if bad and not (name == PLAN_VELOCITY and absent == n and not planned):
                return None
            b = int(self.base[s])
            vectors[name] = [self.column(b + i, np.float64) for i in range(int(self.widths[s]))]
        values: list[np.ndarray] = [*(v.view(np.float64) for v in self.dvals), *self.uvals]
        for s, name in enumerate(LISTS):
            cols.lists[name] = (self.offsets[s, : n + 1], values[s][: int(self.cursors[s])])
        return cols, vectors


def _cycles_hint(log: LogFile) -> int:
    """How many cycles the summary counts (rows to make room for first), 0 if it does not;
    never more than the chunks' bytes could hold (a damaged or forged count costs a larger
    allocation, never a wrong table: rows beyond it are made room for as they come)."""
    stats = log.summary.statistics if log.summary is not None else None
    count = stats.channel_message_counts.get(log.cycle_channel, 0) if stats else 0
    chunks = getattr(log, "_chunk_order", None)
    room = sum(ci.uncompressed_size for ci in chunks) if chunks else log.f.size
    return int(min(count, room // MESSAGE_RECORD + 1))


def direct_table(log: LogFile, joints: Joints | None) -> pa.Table | None:
    """The cycles table of the open log (as ``log_reader.log_cycles_arrow`` gives it), or None
    when it is not a usual log (module docs)."""
    if log.lost is not None or not joints or is_field_log(log):
        return None
    names = NameTable()
    hint = _cycles_hint(log)
    out = _Columns(_widths(len(joints)), hint)
    once = single_read(log)
    chunks = log.chunk_contents(cycles_only=True, reuse_buffers=True) if once is None else once
    try:
        for cc in chunks:
            names.update(cc.names, log.path)
            if len(cc.starts) and not out.parse(
                np.frombuffer(cc.data, np.uint8), cc.starts, cc.ends, hint
            ):
                return None
    except LogError:
        if once is None:
            raise
        return None  # the general path judges the damage (birm_logs/io/single_read.py)
    if once is not None and not once.vouched:
        return None
    got = out.columns() if out.rows else None
    if got is None:
        return None
    cols, vectors = got
    return columns_to_arrow(cols, names, log.path, log.schema_version, joints, vectors=vectors)
