"""`ke-qp`'s cycle as one compiled call (planner/planners/ke_qp_kernel.py): which planners can
take it, the call's fixed arguments, and the closed-loop step that builds the record from it.

A `KineticEnergyPlanner` with `DaqpSolver` (the daqp layout `daqp_direct` knows), the collision
dampers of a prism bridge as its one constraint and a serial chain qualifies (`ke-alm`'s
`ALMSolver` has its own, ke_alm_compiled.py, a subclass); every other planner (`ke-plan`, the
baselines, a general polytope bridge) keeps the general path. A cycle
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
from planner.robot.chain_mass import chain_bodies
from planner.safety.collision import CollisionAvoidance

FloatArray = NDArray[np.float64]

STATUS_OF_CODE: tuple[Status, ...] = ("error", "ok", "relaxed", "relaxed", "relaxed")
"""The record status of a `ke_qp_kernel` code (NOT_DONE never makes a record)."""

CHUNK_CYCLES = 256
"""Closed-loop cycles whose record arrays share one set of output arrays: the views a record
holds keep its chunk alive (a list of kept records holds up to CHUNK_CYCLES × the largest row
count of G per chunk, where a record of its own would hold its rows only)."""

_NO_PLAN = np.zeros(0)
"""Every compiled record's ``plan_velocity``: shared, which is safe as it has no element, and
writeable, as the recorder's compiled encoder takes writeable float64 vectors only (a read-only
one is refused, at ~0.8 ms per call, and goes to the reference encoder)."""


class CompiledKeQp:
    """The compiled cycle's fixed inputs for one `ke-qp` planner (a `KineticEnergyPlanner`)."""

    def __init__(self, planner: Any, ca: CollisionAvoidance, settings: Any) -> None:
        self.planner = planner
        self.ca = ca
        self._solver_setup(settings)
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
        self.bodies = chain_bodies(model.model)
        """Each joint's body (mass, centre of mass, inertia about it, in the joint's frame, and
        armature): M(q) computed in compiled code (chain_mass.mass_matrix_into) by the closed-loop
        blocks and the batched open loop."""
        self.has_armature = bool(np.any(np.asarray(model.model.armature) != 0.0))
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
        self._entry: Any = None
        """The compiled overload of `ke_qp_slot` for the usual vectors (see `_dispatch`)."""
        self._out: tuple[Any, ...] = ()
        self._views: tuple[Any, ...] = ()
        self._slot = CHUNK_CYCLES  # a chunk is made on the first step
        self._record = _RecordMaker()

    @classmethod
    def of(cls, planner: Any) -> CompiledKeQp | None:
        """The compiled cycle of `planner`, or None when its cycles must take the general path.

        For a `KineticEnergyPlanner` itself: the callers check the class (a subclass, ke-plan,
        has a cycle of its own; this module cannot import ke.py, which imports it)."""
        solver = getattr(planner, "solver", None)
        if type(solver) is not DaqpSolver or not daqp_direct.available():
            return None
        ca = compiled_constraint(planner)
        if ca is None:
            return None
        try:
            settings = daqp_direct.settings_struct(solver.settings)
        except TypeError:
            return None
        return cls(planner, ca, settings)

    def _solver_setup(self, settings: Any) -> None:
        """The solver's fixed inputs of the compiled call (daqp's settings struct)."""
        self.settings = settings  # kept alive: the compiled code reads it by address
        self.settings_address = ctypes.addressof(settings)
        self.check_tol = float(self.planner.solver.check_tol)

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
        self._views = views_of(out)
        self._slot = 0

    def _inputs(
        self, inp: CycleInput
    ) -> tuple[Any, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """The compiled entry to call and the cycle's q, q̇, x_ref, ẋ_ref and pose for it."""
        n = self.n
        q, dq, x_ref, xdot_ref, pose = inp.q, inp.dq, inp.x_ref, inp.xdot_ref, inp.base_pose
        entry = self._entry
        if (
            entry is not None
            and _usual(q, (n,))
            and _usual(dq, (n,))
            and _usual(x_ref, _V3)
            and _usual(xdot_ref, _V3)
            and _usual(pose, _V7)
        ):
            return entry, q, dq, x_ref, xdot_ref, pose
        # the first call, or vectors of another type or layout: checked and converted as the
        # general path does, and the compiled code typed for them (and compiled if need be)
        q, dq, x_ref, xdot_ref, pose = _check_inputs(inp, n)
        return self._dispatch, q, dq, x_ref, xdot_ref, pose

    def step(self, inp: CycleInput) -> CycleRecord | None:
        """The planner's record of this cycle, or None (nothing changed) when the compiled call
        does not finish it (a state that is not finite among them: the general path says why)."""
        planner, ca = self.planner, self.ca
        entry, q, dq, x_ref, xdot_ref, pose = self._inputs(inp)
        model = planner.model
        M = pin.crba(model.model, model.data, q)
        prev = ca._prev_pose
        anchor = planner._last_command if planner.accel_band == "command" else None
        k = self._slot
        if k == CHUNK_CYCLES:
            self._new_chunk()
            k = 0
        code, r, row_set, min_clr, n_active, iterations, residual, ke, solve_ns = self._solve(
            entry,
            q,
            dq,
            dq if anchor is None else anchor,
            x_ref,
            xdot_ref,
            pose,
            pose if prev is None else prev,
            prev is not None,
            M,
            k,
        )
        if code == NOT_DONE:
            return None
        self._slot = k + 1
        views = self._views
        ca.queries += ca._n_pair_rows
        ca._prev_pose = pose.copy()
        ca._last = None  # no `rows` call made this cycle
        planner._last_command = views[0][k]
        return self.record(
            views,
            k,
            (code, r, row_set, min_clr, n_active, iterations, residual, ke, solve_ns),
            float(inp.t),
            int(inp.index),
            q,
            dq,
            x_ref,
            xdot_ref,
            pose,
        )

    def record(
        self,
        views: tuple[Any, ...],
        k: int,
        scalars: tuple[Any, ...],
        t: float,
        index: int,
        q: FloatArray,
        dq: FloatArray,
        x_ref: FloatArray,
        xdot_ref: FloatArray,
        pose: FloatArray,
    ) -> CycleRecord:
        """The record of the cycle in slot k of an output block (`views_of` its arrays), with
        its scalars as `ke_qp_slot` returns them, and the cycle's inputs (the per-cycle step and
        the closed-loop blocks of planner/sim/closed_loop_block.py share it)."""
        code, r, row_set, min_clr, n_active, iterations, residual, ke, solve_ns = scalars
        hit = self._row_names.get(row_set) if self.max_rows <= 63 else None
        if hit is None:
            hit = self.names(row_set, views[8][k], r)
        if self.planner.use_constraint_rows:
            G, h = views[5][k][:r], views[6][k][:r]
        else:
            G, h = self._no_rows, self._no_b
        return self._record(
            {
                "t": t,
                "index": index,
                "q": q,
                "dq": dq,
                "dq_cmd": views[0][k],
                "lower": views[1][k],
                "upper": views[2][k],
                "x": views[3][k],
                "x_ref": x_ref,
                "xdot_ref": xdot_ref,
                "xdot_task": views[4][k],
                "a_rows": G,
                "b": h,
                "distances": views[7][k][:r],
                "distance_points": list(hit[0]),
                "distance_obstacles": list(hit[1]),
                "active": views[9][k, :n_active].tolist() if n_active else [],
                "iterations": iterations,
                "residual": residual,
                "solve_time": solve_ns * 1e-9,
                "status": "ok" if code == DONE_OK else "relaxed",
                "kinetic_energy": ke,
                "base_pose": pose,
                "min_clearance": min_clr,
            }
        )

    def _solve(
        self,
        entry: Any,
        q: FloatArray,
        dq: FloatArray,
        anchor: FloatArray,
        x_ref: FloatArray,
        xdot_ref: FloatArray,
        pose: FloatArray,
        before: FloatArray,
        has_prev: bool,
        M: FloatArray,
        k: int,
    ) -> Any:
        """The compiled call `entry` (`KERNEL` or its kept overload) of slot k: (code, n_rows,
        row_set, min_clr, n_active, iterations, residual, kinetic_energy, solve_ns)."""
        return entry(
            q,
            dq,
            anchor,
            x_ref,
            xdot_ref,
            pose,
            before,
            has_prev,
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

    KERNEL: Any = staticmethod(ke_qp_slot)
    """The compiled slot function `_solve` calls."""

    def _dispatch(self, *args: Any) -> Any:
        """`KERNEL` through numba's dispatcher (which types every argument, the namedtuples
        of tables included: microseconds); the overload it chose for the usual vectors is kept
        and called directly from then on."""
        dispatcher: Any = self.KERNEL
        out = dispatcher(*args)
        overloads = getattr(dispatcher, "overloads", None)  # none under NUMBA_DISABLE_JIT=1
        if overloads is not None and all(_usual(a, a.shape) for a in args[:7]):
            cres = overloads.get(tuple(dispatcher.typeof_pyval(a) for a in args))
            if cres is not None:
                self._entry = cres.entry_point
        return out


def compiled_constraint(planner: Any) -> CollisionAvoidance | None:
    """The planner's one constraint when a compiled cycle can evaluate it: the collision dampers
    of a prism bridge, on a serial chain with the end effector on a joint; else None."""
    if len(planner.constraints) != 1 or type(planner.constraints[0]) is not CollisionAvoidance:
        return None
    ca: CollisionAvoidance = planner.constraints[0]
    if ca._prisms is None or ca._general is not None or not ca._prisms_in_order:
        return None  # a general polytope: the numpy path every cycle
    model = planner.model
    if ca._chain(model) is None or model.model.frames[model.ee_frame_id].parentJoint < 1:
        return None
    return ca


def views_of(out: tuple[Any, ...]) -> tuple[Any, ...]:
    """Per-cycle views of a `block_out`'s record arrays (dq_cmd, lower, upper, x, xdot_task, G, h,
    d), split in bulk: a view made one at a time costs several times more; then its row_idx and
    active arrays as they are (a record reads them only on a name-cache miss, an active set)."""
    return (*(list(out[i]) for i in (1, 2, 3, 4, 5, 9, 10, 11)), out[7], out[14])


_V3 = (3,)
_V7 = (7,)
_F64 = np.dtype(np.float64)
_PLAIN_FLAGS = 0x1 | 0x100 | 0x400
"""NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED | NPY_ARRAY_WRITEABLE: one numba array type."""


def _usual(a: Any, shape: tuple[int, ...]) -> bool:
    """A float64 C-contiguous, aligned, writeable ndarray of this shape: the vectors the kept
    overload was compiled for (one flags read, not three)."""
    return (
        type(a) is np.ndarray
        and a.shape == shape
        and a.dtype == _F64
        and a.flags.num & _PLAIN_FLAGS == _PLAIN_FLAGS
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
        self._new = object.__new__

    def __call__(self, values: dict[str, Any]) -> CycleRecord:
        """The record of `values` (the CYCLE_FIELDS, each once) and the defaults of the rest."""
        values.update(self._plain)
        for k in self._lists:
            values[k] = []
        for k in self._empty:
            values[k] = _NO_PLAN
        r: CycleRecord = self._new(CycleRecord)
        r.__dict__ = values
        return r
