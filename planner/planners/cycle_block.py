"""Consecutive cycles of one run as arrays, for a sink that takes them whole.

Why: `simulate`'s compiled blocks (planner/sim/closed_loop_block.py) compute up to 256 cycles in
one call into contiguous arrays. Making a `CycleRecord` of each (about twenty views and a field
dict) and unpacking it again in the sink cost more than the cycle's QP. A sink with a
`write_block` method (a `BlockSink`; birm_logs' Recorder is one) is handed the arrays instead;
any other sink still gets one record per cycle, `CycleBlock.record` making each, and a
`BlockSink` asks for the record of a cycle it must treat on its own.

A block holds what its records would hold, field for field: `record(j)` is the record
`simulate` hands a plain sink for cycle j, and the arrays' row j are that record's vectors.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from planner.planners.cycle_record import CycleRecord, Status

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(eq=False)
class CycleBlock:
    """Cycles `index[0]` … `index[-1]` of a run (`count` of them, in order), as arrays whose
    first axis is the cycle: row j of each is cycle j's (rows ≥ `count` are not cycles).

    Per cycle, the record's variable-length fields are the first entries of a row: `a_rows[j,
    :n_rows[j]]`, `b[j, :n_rows[j]]`, `distances[j, :n_distances[j]]`, `active[j,
    :n_active[j]]`; its status is `status_names[status[j]]`, its distance names `names(j)`.
    The fields a block has no column for are the record defaults (no plan layer, no events)."""

    count: int
    t: FloatArray
    index: IntArray
    q: FloatArray
    dq: FloatArray
    dq_cmd: FloatArray
    lower: FloatArray
    upper: FloatArray
    x: FloatArray
    x_ref: FloatArray
    xdot_ref: FloatArray
    xdot_task: FloatArray
    base_pose: FloatArray
    a_rows: FloatArray
    b: FloatArray
    n_rows: IntArray
    distances: FloatArray
    n_distances: IntArray
    active: IntArray
    n_active: IntArray
    iterations: IntArray
    residual: FloatArray
    solve_time: FloatArray
    status: IntArray
    status_names: tuple[Status, ...]
    kinetic_energy: FloatArray
    min_clearance: FloatArray
    name_changes: IntArray
    """The cycles whose distance names may differ from the previous cycle's (0 among them):
    between two of them the names stay those of the first."""
    names: Callable[[int], tuple[list[str], list[str]]]
    """Cycle j's (distance_points, distance_obstacles), shared by the cycles of a run of equal
    names (not to be changed by the caller)."""
    record: Callable[[int], CycleRecord]
    """Cycle j's `CycleRecord` (a fresh one per call)."""
    all_records: Callable[[], list[CycleRecord]]
    """Every cycle's record, in order (made in bulk: cheaper per record than `record`)."""

    def records(self) -> Iterator[CycleRecord]:
        """The block's records, in order."""
        return iter(self.all_records())


class BlockSink(Protocol):
    """A `CycleSink` that also takes a whole `CycleBlock` in one call; it must keep the order
    and give what `write` of each record, in turn, gives."""

    def write(self, record: CycleRecord) -> None: ...

    def write_block(self, block: CycleBlock) -> None: ...


def write_records(write: Callable[[CycleRecord], None], block: CycleBlock) -> None:
    """`write` each record of `block`, in order (a sink without `write_block`)."""
    for record in block.records():
        write(record)
