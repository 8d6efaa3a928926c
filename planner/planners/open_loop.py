"""Open-loop replay: every recorded state re-solved by a planner, cycle by cycle or in blocks.

In open loop the cycles do not depend on each other's results: each starts from its recorded
state, and the only memory a planner carries from one cycle to the next is the platform pose of
the cycle before (the dampers' obstacle velocity), which the log gives. So `ke-qp` with the paper's
acceleration band (centred on the measured velocity) is solved in blocks by one compiled loop
(open_loop_kernel.py) that calls DAQP's C entry point directly; a cycle that loop does not take
(see there) goes through `planner.step` with the same memory. Every other planner (`ke-alm`, whose
ALM warm-starts from the previous cycle; `ke-plan`; `wpinv`, `pnn`; a band centred on the previous
command) runs cycle by cycle. `batched=False` forces the cycle-by-cycle path, the reference the
tests hold the blocks to (tests/planner/test_open_loop_batch.py).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.errors import InvalidStateError
from planner.planners.base import CycleInput, Planner
from planner.planners.block_records import BlockRecord, SolvedBlock
from planner.planners.cycle_record import CycleRecord
from planner.planners.ke import KineticEnergyPlanner
from planner.planners.ke_qp_compiled import CompiledKeQp
from planner.planners.ke_qp_kernel import NOT_DONE, block_out

FloatArray = NDArray[np.float64]

BLOCK_CYCLES = 512
"""Cycles per compiled call: enough that the call's own cost is small per cycle, few
enough that a block's outputs (~4 kB a cycle: G holds every damper row; ~2 MB) come from memory
the allocator reuses once a consumer has dropped a block's records. At 2048 cycles (8 MB) each
block took fresh pages from the system: 0.67 page faults a cycle, ~1.5 µs of a ~15 µs cycle.
Even at 512 the allocator gives a block's ~2 MB back to the system often enough for 0.2–0.5
faults a cycle (a consumer holds a block's last record while the next is solved): `_OutputPool`
hands a block the arrays of an earlier one that nothing holds any more."""


@dataclass(frozen=True)
class RecordedStates:
    """What open loop feeds the planner, one row per cycle (world frame, SI units)."""

    t: FloatArray
    index: NDArray[np.int64]
    q: FloatArray
    dq: FloatArray
    x_ref: FloatArray
    xdot_ref: FloatArray
    base_pose: FloatArray

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def cycle(self, k: int) -> CycleInput:
        return CycleInput(
            float(self.t[k]),
            int(self.index[k]),
            self.q[k],
            self.dq[k],
            self.x_ref[k],
            self.xdot_ref[k],
            self.base_pose[k],
        )


def open_loop_records(
    planner: Planner, states: RecordedStates, *, batched: bool = True
) -> Iterator[CycleRecord]:
    """The planner's record for every recorded state, in order (the planner is reset first)."""
    planner.reset()
    plan = _BatchPlan.of(planner, states) if batched else None
    if plan is None:
        for k in range(len(states)):
            yield planner.step(states.cycle(k))
        return
    yield from plan.records(states)


def batchable(planner: Planner) -> bool:
    """`open_loop_records` solves this planner's cycles in compiled blocks."""
    return _BatchPlan.of(planner, None) is not None


class _BatchPlan:
    """The compiled loop's inputs for one `ke-qp` planner (ke_qp_compiled.py)."""

    def __init__(self, fixed: CompiledKeQp) -> None:
        self.fixed = fixed
        self.planner = fixed.planner
        self.ca = fixed.ca
        self.inertia_args = fixed.bodies
        """M(q)'s data for `open_loop_kernel.open_loop_block` (mass, centre, inertia, armature)."""

    @classmethod
    def of(cls, planner: Planner, states: RecordedStates | None) -> _BatchPlan | None:
        """The plan, or None when the planner's cycles must go one by one."""
        if type(planner) is not KineticEnergyPlanner or planner.accel_band != "measured":
            return None  # a band on the previous command: each cycle needs the one before
        fixed = CompiledKeQp.of(planner)
        if fixed is None:
            return None
        if states is not None:
            n = fixed.n
            shapes = {
                "q": (states.q, n),
                "dq": (states.dq, n),
                "x_ref": (states.x_ref, 3),
                "xdot_ref": (states.xdot_ref, 3),
                "base_pose": (states.base_pose, 7),
            }
            for name, (arr, width) in shapes.items():
                if arr.shape != (len(states), width):
                    raise InvalidStateError(name, f"expected shape (N, {width}), got {arr.shape}")
        return cls(fixed)

    def records(self, states: RecordedStates) -> Iterator[CycleRecord]:
        N = len(states)
        arrays = [
            np.ascontiguousarray(a, dtype=float)
            for a in (states.q, states.dq, states.x_ref, states.xdot_ref, states.base_pose)
        ]
        q, dq, x_ref, xdot_ref, pose = arrays
        finite = np.ones(N, dtype=bool)
        for a in arrays:
            finite &= np.isfinite(a).all(axis=1)
        done_total = 0
        for start in range(0, N, BLOCK_CYCLES):
            stop = min(N, start + BLOCK_CYCLES)
            out = self._solve_block(q, dq, x_ref, xdot_ref, pose, start, stop)
            code = out[0]
            code[~finite[start:stop]] = NOT_DONE
            done_total += int(np.count_nonzero(code))
            yield from self._emit(states, out, start, stop)
        ca = self.ca
        ca.queries += done_total * ca._n_pair_rows
        ca._last = None
        if N:
            ca._prev_pose = pose[N - 1].copy()

    def _solve_block(
        self,
        q: FloatArray,
        dq: FloatArray,
        x_ref: FloatArray,
        xdot_ref: FloatArray,
        pose: FloatArray,
        start: int,
        stop: int,
    ) -> tuple[Any, ...]:
        from planner.planners.open_loop_kernel import open_loop_block

        fixed = self.fixed
        out = _OUTPUTS.take(stop - start, fixed.n, fixed.max_rows)
        prev = pose[start - 1] if start > 0 else pose[start]
        open_loop_block(
            q[start:stop],
            dq[start:stop],
            x_ref[start:stop],
            xdot_ref[start:stop],
            pose[start:stop],
            prev,
            self.inertia_args,  # M(q): pinocchio's crba to rounding (~1e-15 relative)
            start > 0,
            fixed.model_args,
            fixed.cycle_args,
            fixed.collision_args,
            fixed.settings_address,
            fixed.check_tol,
            fixed.relax_weight,
            out,
        )
        return out

    def _emit(
        self, states: RecordedStates, out: tuple[Any, ...], start: int, stop: int
    ) -> Iterator[CycleRecord]:
        """The block's records in order: a `BlockRecord` (fields made on first access) for a
        cycle the compiled loop solved, `planner.step`'s record for one it left."""
        planner, ca = self.planner, self.ca
        block = SolvedBlock(self.fixed, states, out, start, stop)
        new = object.__new__
        codes = block.codes
        for j, code in enumerate(codes):
            if code == NOT_DONE:
                # off the compiled path: the planner's own step, with the memory it would have
                k = start + j
                ca._prev_pose = None if k == 0 else states.base_pose[k - 1].copy()
                yield planner.step(states.cycle(k))
                continue
            record: BlockRecord = new(BlockRecord)
            record._block = block
            record._j = j
            yield record
        if codes[-1] != NOT_DONE:  # as step leaves it (a step above set it otherwise)
            planner._last_command = out[1][-1]


_ZEROED = (0, 6, 8, 13, 15, 18)
"""The `block_out` arrays it makes with np.zeros (the others with np.empty)."""


class _OutputPool:
    """`block_out` arrays for BLOCK_CYCLES cycles, reused from one block (and replay) to the
    next once nothing holds them any more: a block's records and every view of its arrays
    dropped. Why: new arrays of a block's size (~2 MB for Bridge-I) come from pages the
    allocator has just given back to the system, each faulted in and cleared again on first
    touch (0.5 faults a cycle, ~1 µs of a ~10 µs cycle, when a consumer holds earlier records);
    reused ones are in memory already. A block is handed views of a set (its first rows: the
    last block of a replay is shorter), so while anything holds a block's record or a view of
    its arrays, the set's arrays have more references than the pool's own and are not handed
    out again. A set handed out is as `block_out` makes one: the arrays it zeroes zeroed again,
    the others as they are (np.empty: the kernel writes every entry a record reads)."""

    KEPT = 2
    """Sets kept, for every robot shape together (~4 MB for Bridge-I): while block i is solved, a
    consumer that drops each record still holds block i − 1's last one, not block i − 2's."""

    def __init__(self) -> None:
        self._sets: list[tuple[Any, ...]] = []
        self._lock = threading.Lock()  # two replays in two threads never take the same set

    def take(self, cycles: int, n: int, max_rows: int) -> tuple[Any, ...]:
        """`block_out(cycles, n, max_rows)`, in a free set if there is one, else in a new one
        (kept in place of the oldest)."""
        with self._lock:
            for base in self._sets:
                if base[9].shape == (base[9].shape[0], max_rows, n) and _fits(base, cycles):
                    break
            else:
                base = block_out(max(cycles, BLOCK_CYCLES), n, max_rows)
                self._sets.insert(0, base)
                del self._sets[self.KEPT :]
            out = tuple(a[:cycles] for a in base)
        for z in _ZEROED:
            out[z].fill(0)
        return out


_OUTPUTS = _OutputPool()


def _most_references(arrays: tuple[Any, ...]) -> int:
    return max(sys.getrefcount(a) for a in arrays)


_HELD_BY_POOL = _most_references((np.empty(0),))
"""What `_most_references` counts for arrays that nothing but their tuple holds."""


def _fits(base: tuple[Any, ...], cycles: int) -> bool:
    return bool(base[0].shape[0] >= cycles) and _unheld(base)


def _unheld(arrays: tuple[Any, ...]) -> bool:
    """No reference to any of the arrays but their tuple's (a view holds its base)."""
    return _most_references(arrays) <= _HELD_BY_POOL
