"""`ke-qp`'s cycle as one compiled call (planner/planners/ke_qp_kernel.py): which planners can
take it, the call's fixed arguments, and the closed-loop step that builds the record from it.

A `KineticEnergyPlanner` with `DaqpSolver` (the daqp layout `daqp_direct` knows), the collision
dampers of a prism bridge as its one constraint and a serial chain qualifies; every other planner
(`ke-alm`, `ke-plan`, the baselines, a general polytope bridge) keeps the general path. A cycle
the compiled call does not finish (see ke_qp_kernel.py) goes through the general path too, with
the planner's memory untouched, so the records are what the general path gives (to rounding:
the end-effector position and Jacobian come from the chain's frames, not pinocchio's).
"""

from __future__ import annotations

import ctypes
import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.jit import BoundKernel
from planner.planners.base import CycleInput, _check_inputs
from planner.planners.cycle_record import CycleRecord, Status
from planner.planners.ke_qp_kernel import (
    DONE_BOUNDS_RELAXED,
    DONE_OK,
    NOT_DONE,
    block_out,
    ke_qp_slot,
)
from planner.qp.solvers import daqp_direct
from planner.qp.solvers.reference import DaqpSolver
from planner.safety.collision import CollisionAvoidance

FloatArray = NDArray[np.float64]

STATUS_OF_CODE: tuple[Status, ...] = ("error", "ok", "relaxed", "relaxed", "relaxed")
"""The record status of a `ke_qp_kernel` code (NOT_DONE never makes a record)."""

CHUNK_CYCLES = 256
"""Closed-loop cycles whose record arrays share one set of output arrays: the views a record
holds keep its chunk alive (a list of kept records holds up to CHUNK_CYCLES × the largest row
count of G per chunk, where a record of its own would hold its rows only)."""

_NO_PLAN = np.zeros(0)
_NO_PLAN.flags.writeable = False


class CompiledKeQp:
    """The compiled cycle's fixed inputs for one `ke-qp` planner (a `KineticEnergyPlanner`)."""

    def __init__(self, planner: Any, ca: CollisionAvoidance, settings: ctypes.Structure) -> None:
        self.planner = planner
        self.ca = ca
        self.settings = settings  # kept alive: the compiled code reads it by address
        self.settings_address = ctypes.addressof(settings)
        self.check_tol = float(planner.solver.check_tol)
        self.relax_weight = float(planner.relax_weight)
        model = planner.model
        self.n = model.n
        chain = ca._chain(model)
        assert chain is not None
        frame = model.model.frames[model.ee_frame_id]
        self.model_args = (
            chain.arrays,
            int(frame.parentJoint) - 1,
            np.array(frame.placement.translation, dtype=float),
        )
        lim = planner.limits
        self.cycle_args = (
            lim.q_min,
            lim.q_max,
            lim.dq_max,
            lim.ddq_max,
            planner.dt,
            planner.braking_bounds,
            planner.braking_margin_s,
            planner.kp,
        )
        self.collision_args = (
            planner.use_constraint_rows,
            ca.platform_feedforward,
            ca._kernel_shapes,
            ca._prisms.tables if ca._prisms is not None else None,
            ca._kernel_damper,
            np.zeros(0) if ca.ddq_max is None else ca.ddq_max,
            ca._n_pair_rows if ca.record_all_pairs else 0,
        )
        self.max_rows = int(ca._kernel_shapes.joint.shape[0]) * len(ca.member_names)
        self._row_names: dict[int, tuple[list[str], list[str]]] = {}
        """Record names by row set (the kernel's bit set of kept rows), the sets seen so far."""
        self._no_rows = np.zeros((0, self.n))
        self._no_b = np.zeros(0)
        # the dispatcher types the namedtuples of tables on every call (microseconds): after
        # the first call, the overload it chose is called directly while the vectors are plain
        self._call = BoundKernel(ke_qp_slot, (0, 1, 2, 3, 4, 5, 6))
        self._out: tuple[Any, ...] = ()
        self._views: tuple[list[Any], ...] = ()
        self._slot = CHUNK_CYCLES  # a chunk is made on the first step
        self._record = _RecordMaker()

    @classmethod
    def of(cls, planner: Any) -> CompiledKeQp | None:
        """The compiled cycle of `planner`, or None when its cycles must take the general path."""
        from planner.planners.ke import KineticEnergyPlanner

        if type(planner) is not KineticEnergyPlanner:
            return None  # a subclass has a cycle of its own (ke-plan)
        solver = planner.solver
        if type(solver) is not DaqpSolver or not daqp_direct.available():
            return None
        if len(planner.constraints) != 1 or type(planner.constraints[0]) is not CollisionAvoidance:
            return None
        ca = planner.constraints[0]
        if ca._prisms is None or ca._general is not None or not ca._prisms_in_order:
            return None  # a general polytope: the numpy path every cycle
        model = planner.model
        if ca._chain(model) is None or model.model.frames[model.ee_frame_id].parentJoint < 1:
            return None
        try:
            settings = daqp_direct.settings_struct(solver.settings)
        except TypeError:
            return None
        return cls(planner, ca, settings)

    def names(self, row_set: int, idx: NDArray[np.int64], r: int) -> tuple[list[str], list[str]]:
        """The record names of the kept rows `idx[:r]` (`CollisionAvoidance._rows_named`'s),
        cached by the row set when there are at most 63 rows."""
        if self.max_rows > 63:
            return self._names_of(idx[:r])
        hit = self._row_names.get(row_set)
        if hit is None:
            hit = self._names_of(idx[:r])
            if len(self._row_names) > 4096:  # a bound on memory; the sets seen repeat a lot
                self._row_names.clear()
            self._row_names[row_set] = hit
        return hit

    def _names_of(self, idx: NDArray[np.int64]) -> tuple[list[str], list[str]]:
        ca = self.ca
        rows = idx.tolist()
        return [ca._names_pts[i] for i in rows], [ca._names_obs[i] for i in rows]

    # -- the closed loop ----------------------------------------------------------------
    def _new_chunk(self) -> None:
        """Output slots for the next CHUNK_CYCLES cycles, and per-cycle views of them (split in
        bulk: a view made one at a time costs several times more)."""
        out = block_out(CHUNK_CYCLES, self.n, self.max_rows)
        self._out = out
        self._views = tuple(list(out[i]) for i in (1, 2, 3, 4, 5, 7, 9, 10, 11, 14))
        self._slot = 0

    def step(self, inp: CycleInput) -> CycleRecord | None:
        """The planner's record of this cycle, or None (nothing changed) when the compiled call
        does not finish it."""
        planner, ca = self.planner, self.ca
        q, dq, x_ref, xdot_ref, pose = _check_inputs(inp, self.n)
        model = planner.model
        M = pin.crba(model.model, model.data, q)
        prev = ca._prev_pose
        anchor = planner._band_anchor()
        k = self._slot
        if k == CHUNK_CYCLES:
            self._new_chunk()
            k = 0
        code, r, row_set, min_clr, n_active, iterations, residual, ke, solve_ns = self._call(
            q,
            dq,
            dq if anchor is None else anchor,
            x_ref,
            xdot_ref,
            pose,
            pose if prev is None else prev,
            prev is not None,
            M,
            self.model_args,
            self.cycle_args,
            self.collision_args,
            self.settings_address,
            self.check_tol,
            self.relax_weight,
            self._out,
            k,
        )
        if code == NOT_DONE:
            return None
        self._slot = k + 1
        dq_cmd, lower, upper, x, xdot_task, idx, G, h, d, active = (v[k] for v in self._views)
        ca.queries += ca._n_pair_rows
        ca._prev_pose = pose.copy()
        ca._last = None  # no `rows` call made this cycle
        planner._last_command = dq_cmd
        names = self.names(row_set, idx, r)
        use_rows = planner.use_constraint_rows
        return self._record(
            float(inp.t),
            int(inp.index),
            q,
            dq,
            dq_cmd,
            lower,
            upper,
            x,
            x_ref,
            xdot_ref,
            xdot_task,
            G[:r] if use_rows else self._no_rows,
            h[:r] if use_rows else self._no_b,
            d[:r],
            list(names[0]),
            list(names[1]),
            active[:n_active].tolist(),
            iterations,
            residual,
            solve_ns * 1e-9,
            "ok" if code == DONE_OK else "relaxed",
            ke,
            pose,
            min_clr,
        )


assert DONE_BOUNDS_RELAXED == 2 and STATUS_OF_CODE[DONE_BOUNDS_RELAXED] == "relaxed"


class _RecordMaker:
    """Builds `CycleRecord`s of a planner without a plan layer without the dataclass's keyword
    `__init__` (about a microsecond of a cycle): the fields a cycle sets, in order, over the
    defaults of the others (the mutable ones made fresh per record, as their factories do)."""

    CYCLE_FIELDS = (
        "t",
        "index",
        "q",
        "dq",
        "dq_cmd",
        "lower",
        "upper",
        "x",
        "x_ref",
        "xdot_ref",
        "xdot_task",
        "a_rows",
        "b",
        "distances",
        "distance_points",
        "distance_obstacles",
        "active",
        "iterations",
        "residual",
        "solve_time",
        "status",
        "kinetic_energy",
        "base_pose",
        "min_clearance",
    )

    def __init__(self) -> None:
        ref = CycleRecord(0.0, 0, np.zeros(0), np.zeros(0))
        rest = {}
        for f in dataclasses.fields(CycleRecord):
            if f.name not in self.CYCLE_FIELDS:
                rest[f.name] = getattr(ref, f.name)
        # the defaults that are objects a consumer could change are not shared between records
        self._plain = {k: v for k, v in rest.items() if not isinstance(v, list | np.ndarray)}
        self._lists = [k for k, v in rest.items() if isinstance(v, list)]
        self._empty = [k for k, v in rest.items() if isinstance(v, np.ndarray)]
        assert all(rest[k].size == 0 for k in self._empty), "an array default that is not empty"
        self._keys = self.CYCLE_FIELDS
        self._new = object.__new__

    def __call__(self, *values: Any) -> CycleRecord:
        d = dict(zip(self._keys, values, strict=True))
        d.update(self._plain)
        for k in self._lists:
            d[k] = []
        for k in self._empty:
            d[k] = _NO_PLAN
        r: CycleRecord = self._new(CycleRecord)
        r.__dict__ = d
        return r
