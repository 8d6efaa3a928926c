"""The records of a block of open-loop cycles solved by the compiled loop (open_loop.py), made
one Python object per cycle, their fields on first access.

A record's fields are views of the block's arrays and scalars of its bulk lists, as the records
made field by field were; what waits for the first access is building them (a 28-entry dict and
13 views: ~4 µs of a ~25 µs cycle, where the whole solve costs ~13 µs), and the block's bulk
lists, made when its first record is read (~0.2 µs a cycle). A consumer that reads
every field (the recorder) pays that cost then, once per record; one that reads a few fields
of some records (an analysis of the commands) pays for what it reads.

`BlockRecord` is a `CycleRecord` (a subclass): every field reads as the record made eagerly would
give it, `dataclasses.fields`/`asdict`/`replace`, `==`, `copy` and `pickle` behave as for a
`CycleRecord` (a copy or a pickle is a plain `CycleRecord`). Only `vars(record)` differs: empty
until a field has been read.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np

from planner.planners.cycle_record import CycleRecord
from planner.planners.ke_qp_compiled import STATUS_OF_CODE, CompiledKeQp


class RecordedStates(Protocol):
    """`open_loop.RecordedStates` as read here (that module imports this one)."""

    @property
    def t(self) -> np.ndarray: ...
    @property
    def index(self) -> np.ndarray: ...
    @property
    def q(self) -> np.ndarray: ...
    @property
    def dq(self) -> np.ndarray: ...
    @property
    def x_ref(self) -> np.ndarray: ...
    @property
    def xdot_ref(self) -> np.ndarray: ...
    @property
    def base_pose(self) -> np.ndarray: ...


_FIELDS = tuple(f.name for f in dataclasses.fields(CycleRecord))

_NO_PLAN = np.zeros(0)
"""Every block record's ``plan_velocity`` (a planner without a plan layer): shared, which is safe
as it has no element, and writeable, as the recorder's compiled encoder takes writeable float64
vectors only."""


class SolvedBlock:
    """Cycles `start:stop` of a batched open-loop run: the states fed to the compiled loop, its
    outputs (`ke_qp_kernel.block_out`), and the record values of each cycle on demand."""

    __slots__ = (
        "_arrays",
        "_codes",
        "_fixed",
        "_listed",
        "_no_b",
        "_no_rows",
        "_plain_defaults",
        "_row_names",
        "_scalars",
        "_use_rows",
    )

    def __init__(
        self,
        fixed: CompiledKeQp,
        states: RecordedStates,
        out: tuple[Any, ...],
        start: int,
        stop: int,
    ) -> None:
        self._fixed = fixed
        self._use_rows = bool(fixed.planner.use_constraint_rows)
        self._no_rows, self._no_b = fixed._no_rows, fixed._no_b
        self._row_names = fixed._row_names if fixed.max_rows <= 63 else None
        s = slice(start, stop)
        # (q, dq, x_ref, xdot_ref, base_pose, dq_cmd, lower, upper, x, xdot_task, G, h, d,
        # row_idx, active): each cycle's fields are views of row j of these
        self._arrays = (
            states.q[s],
            states.dq[s],
            states.x_ref[s],
            states.xdot_ref[s],
            states.base_pose[s],
            out[1],
            out[2],
            out[3],
            out[4],
            out[5],
            out[9],
            out[10],
            out[11],
            out[7],
            out[14],
        )
        self._codes: list[int] = out[0].tolist()
        # the scalar fields' columns, made Python lists in bulk when a record of the block is
        # first read (as the eager records took them), not for a consumer that reads none
        self._scalars: tuple[Any, ...] = (
            states.t[s],
            states.index[s],
            out[6],  # n_rows
            out[8],  # row_set
            out[12],  # min_clr
            out[13],  # n_active
            out[15],  # iterations
            out[16],  # residual
            out[17],  # kinetic_energy
            out[18],  # solve time (ns)
        )
        self._listed = False
        self._plain_defaults = _PLAIN_DEFAULTS

    @property
    def codes(self) -> list[int]:
        """`ke_qp_kernel` code of every cycle of the block (NOT_DONE: not solved here)."""
        return self._codes

    def _scalar_lists(self) -> tuple[Any, ...]:
        if not self._listed:
            *columns, solve_ns = self._scalars
            self._scalars = (*(c.tolist() for c in columns), (solve_ns * 1e-9).tolist())
            self._listed = True
        return self._scalars

    def values(self, j: int) -> dict[str, Any]:
        """Every field of cycle j's record (a new dict; arrays are views of the block's)."""
        q, dq, x_ref, xdot_ref, pose, dq_cmd, lo, hi, x, xt, G, h, d, row_idx, active = self._arrays
        t, index, n_rows, row_set, min_clr, n_active, iters, residual, ke, solve_s = (
            self._scalar_lists()
        )
        code = self._codes
        r = n_rows[j]
        cache = self._row_names
        hit = None if cache is None else cache.get(row_set[j])
        if hit is None:
            hit = self._fixed.names(row_set[j], row_idx[j], r)
        if self._use_rows:
            a_rows, b = G[j, :r], h[j, :r]
        else:
            a_rows, b = self._no_rows, self._no_b
        values = {
            "t": t[j],
            "index": index[j],
            "q": q[j],
            "dq": dq[j],
            "dq_cmd": dq_cmd[j],
            "lower": lo[j],
            "upper": hi[j],
            "x": x[j],
            "x_ref": x_ref[j],
            "xdot_ref": xdot_ref[j],
            "xdot_task": xt[j],
            "a_rows": a_rows,
            "b": b,
            "distances": d[j, :r],
            "distance_points": list(hit[0]),
            "distance_obstacles": list(hit[1]),
            "active": active[j, : n_active[j]].tolist(),
            "iterations": iters[j],
            "residual": residual[j],
            "solve_time": solve_s[j],
            "status": STATUS_OF_CODE[code[j]],
            "kinetic_energy": ke[j],
            "base_pose": pose[j],
            "min_clearance": min_clr[j],
            "plan_velocity": _NO_PLAN,
            "plan_events": [],
        }
        values.update(self._plain_defaults)
        return values


class BlockRecord(CycleRecord):
    """Cycle `_j` of a `SolvedBlock` as a `CycleRecord`, its fields made on first access (every
    field at once: a consumer reading one usually reads the others)."""

    __slots__ = ("_block", "_j")
    _block: SolvedBlock | None
    _j: int

    def _fill(self) -> dict[str, Any]:
        block: SolvedBlock | None = getattr(self, "_block", None)
        mine = self.__dict__
        if block is None:
            return mine
        values = block.values(self._j)
        if mine:  # fields assigned before any was read keep the assigned value
            values.update(mine)
        self.__dict__ = values
        self._block = None  # the block's arrays stay alive through the views only
        return values

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CycleRecord):
            return NotImplemented
        # the dataclass's comparison (field tuples), for a CycleRecord of either class
        return tuple(getattr(self, f) for f in _FIELDS) == tuple(getattr(other, f) for f in _FIELDS)

    __hash__ = None  # type: ignore[assignment]  # as the dataclass's (eq, not frozen)

    def __reduce__(self) -> tuple[Any, ...]:
        return _plain_record, (dict(self._fill()),)


class _Deferred:
    """A field of `BlockRecord` not read yet: a non-data descriptor, so once the record's
    `__dict__` holds the field (after `_fill`, or an assignment) the lookup never comes here."""

    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def __get__(self, record: BlockRecord | None, owner: type | None = None) -> Any:
        if record is None:
            return self
        values = record._fill()
        try:
            return values[self.name]
        except KeyError:
            raise AttributeError(self.name) from None


for _name in _FIELDS:
    setattr(BlockRecord, _name, _Deferred(_name))


def _plain_record(values: dict[str, Any]) -> CycleRecord:
    record: CycleRecord = object.__new__(CycleRecord)
    record.__dict__ = values
    return record


def _plain_defaults() -> dict[str, Any]:
    """The defaults of the fields the compiled loop does not set that are immutable (the plan
    layer's version and status): shared by every record."""
    ref = CycleRecord(0.0, 0, np.zeros(0), np.zeros(0))
    set_here = {
        "t", "index", "q", "dq", "dq_cmd", "lower", "upper", "x", "x_ref", "xdot_ref",
        "xdot_task", "a_rows", "b", "distances", "distance_points", "distance_obstacles",
        "active", "iterations", "residual", "solve_time", "status", "kinetic_energy",
        "base_pose", "min_clearance", "plan_velocity", "plan_events",
    }  # fmt: skip
    rest = {name: getattr(ref, name) for name in _FIELDS if name not in set_here}
    mutable = [k for k, v in rest.items() if isinstance(v, list | dict | np.ndarray)]
    assert not mutable, f"CycleRecord has a mutable default this module does not set: {mutable}"
    return rest


_PLAIN_DEFAULTS = _plain_defaults()
