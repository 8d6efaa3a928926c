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

import ctypes
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.errors import InvalidStateError
from planner.planners.base import CycleInput, Planner
from planner.planners.cycle_record import CycleRecord
from planner.planners.ke import KineticEnergyPlanner
from planner.qp.solvers import daqp_direct
from planner.qp.solvers.reference import DaqpSolver
from planner.safety.collision import CollisionAvoidance

FloatArray = NDArray[np.float64]

_NO_PLAN = np.zeros(0)
_NO_PLAN.flags.writeable = False

BLOCK_CYCLES = 2048
"""Cycles per compiled call: large enough that the call's cost vanishes, small enough that the
block's arrays (about 3 kB per cycle) stay in cache-friendly sizes."""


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
    """The compiled loop's fixed inputs for one `ke-qp` planner."""

    def __init__(
        self,
        planner: KineticEnergyPlanner,
        ca: CollisionAvoidance,
        settings: ctypes.Structure,
        check_tol: float,
    ) -> None:
        self.planner = planner
        self.check_tol = check_tol
        self.ca = ca
        self.settings = settings  # kept alive: the compiled loop reads it by address
        model = planner.model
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
        self._row_names: dict[int, tuple[list[str], list[str]]] = {}
        """Record names by row set (`open_loop_block`'s bit set), the sets seen so far."""
        self.max_rows = int(ca._kernel_shapes.joint.shape[0]) * len(ca.member_names)

    @classmethod
    def of(cls, planner: Planner, states: RecordedStates | None) -> _BatchPlan | None:
        """The plan, or None when the planner's cycles must go one by one."""
        if type(planner) is not KineticEnergyPlanner or planner.accel_band != "measured":
            return None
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
        if states is not None:
            n = model.n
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
        return cls(planner, ca, settings, solver.check_tol)

    def _names(self, idx: NDArray[np.int64]) -> tuple[list[str], list[str]]:
        """The record names of the rows `idx` (as `CollisionAvoidance._rows_named`)."""
        ca = self.ca
        return [ca._names_pts[i] for i in idx.tolist()], [ca._names_obs[i] for i in idx.tolist()]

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
            block = self._solve_block(q, dq, x_ref, xdot_ref, pose, start, stop)
            block.done &= finite[start:stop]
            done_total += int(block.done.sum())
            yield from self._emit(states, block, start, stop)
        ca = self.ca
        ca.queries += done_total * ca._n_pair_rows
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
    ) -> _Block:
        from planner.planners.open_loop_kernel import open_loop_block

        model = self.planner.model
        n = model.n
        b = stop - start
        M = np.empty((b, n, n))
        pm, pd = model.model, model.data
        for j in range(b):
            M[j] = pin.crba(pm, pd, q[start + j])
        blk = _Block.empty(b, n, self.max_rows)
        prev = pose[start - 1] if start > 0 else pose[start]
        open_loop_block(
            q[start:stop],
            dq[start:stop],
            x_ref[start:stop],
            xdot_ref[start:stop],
            pose[start:stop],
            prev,
            M,
            start > 0,
            self.model_args,
            self.cycle_args,
            self.collision_args,
            ctypes.addressof(self.settings),
            self.check_tol,
            blk.out(),
        )
        return blk

    def _emit(
        self, states: RecordedStates, blk: _Block, start: int, stop: int
    ) -> Iterator[CycleRecord]:
        planner, ca = self.planner, self.ca
        n = planner.model.n
        use_rows = planner.use_constraint_rows
        no_rows = np.zeros((0, n))
        no_b = np.zeros(0)
        t = states.t[start:stop].tolist()
        index = states.index[start:stop].tolist()
        q, dq = list(states.q[start:stop]), list(states.dq[start:stop])
        x_ref, xdot_ref = list(states.x_ref[start:stop]), list(states.xdot_ref[start:stop])
        pose = list(states.base_pose[start:stop])
        dq_cmd, lower, upper = list(blk.dq_cmd), list(blk.lower), list(blk.upper)
        x, xdot_task = list(blk.x_world), list(blk.xdot_task)
        n_rows, n_active = blk.n_rows.tolist(), blk.n_active.tolist()
        iters, residual = blk.iterations.tolist(), blk.residual.tolist()
        relaxed, ke = blk.relaxed.tolist(), blk.kinetic_energy.tolist()
        solve_s = (blk.solve_ns * 1e-9).tolist()
        min_clr = blk.min_clr.tolist()
        done = blk.done.tolist()
        row_sets = blk.row_set.tolist() if self.max_rows <= 63 else None
        names_of = self._row_names
        G_all, h_all, d_all = list(blk.G), list(blk.h), list(blk.d)
        active = blk.active.tolist()
        record = CycleRecord
        for j in range(stop - start):
            if not done[j]:
                # off the compiled path: the planner's own step, with the memory it would have
                k = start + j
                ca._prev_pose = None if k == 0 else states.base_pose[k - 1].copy()
                yield planner.step(states.cycle(k))
                continue
            r = n_rows[j]
            G, h = G_all[j][:r], h_all[j][:r]
            hit = None if row_sets is None else names_of.get(row_sets[j])
            if hit is None:
                hit = self._names(blk.row_idx[j, :r])
                if row_sets is not None:
                    if len(names_of) > 4096:  # a bound on memory; the sets seen repeat a lot
                        names_of.clear()
                    names_of[row_sets[j]] = hit
            yield record(
                t=t[j],
                index=index[j],
                q=q[j],
                dq=dq[j],
                dq_cmd=dq_cmd[j],
                lower=lower[j],
                upper=upper[j],
                x=x[j],
                x_ref=x_ref[j],
                xdot_ref=xdot_ref[j],
                xdot_task=xdot_task[j],
                a_rows=G if use_rows else no_rows,
                b=h if use_rows else no_b,
                distances=d_all[j][:r],
                distance_points=hit[0].copy(),
                distance_obstacles=hit[1].copy(),
                active=active[j][: n_active[j]],
                iterations=iters[j],
                residual=residual[j],
                solve_time=solve_s[j],
                status="relaxed" if relaxed[j] else "ok",
                kinetic_energy=ke[j],
                base_pose=pose[j],
                min_clearance=min_clr[j],
                plan_velocity=_NO_PLAN,
                plan_events=[],
            )
        if done[-1]:  # as step leaves it (a step above set it otherwise)
            planner._last_command = dq_cmd[-1]


@dataclass
class _Block:
    """The compiled loop's outputs for one block (see `open_loop_block`)."""

    done: NDArray[np.bool_]
    dq_cmd: FloatArray
    lower: FloatArray
    upper: FloatArray
    x_world: FloatArray
    xdot_task: FloatArray
    n_rows: NDArray[np.int64]
    row_idx: NDArray[np.int64]
    row_set: NDArray[np.int64]
    G: FloatArray
    h: FloatArray
    d: FloatArray
    min_clr: FloatArray
    n_active: NDArray[np.int64]
    active: NDArray[np.int64]
    iterations: NDArray[np.int64]
    residual: FloatArray
    relaxed: NDArray[np.bool_]
    kinetic_energy: FloatArray
    solve_ns: NDArray[np.int64]

    @classmethod
    def empty(cls, b: int, n: int, max_rows: int) -> _Block:
        return cls(
            np.zeros(b, dtype=bool),
            np.empty((b, n)),
            np.empty((b, n)),
            np.empty((b, n)),
            np.empty((b, 3)),
            np.empty((b, 3)),
            np.zeros(b, dtype=np.int64),
            np.empty((b, max_rows), dtype=np.int64),
            np.zeros(b, dtype=np.int64),
            np.empty((b, max_rows, n)),
            np.empty((b, max_rows)),
            np.empty((b, max_rows)),
            np.empty(b),
            np.zeros(b, dtype=np.int64),
            np.empty((b, 2 * n + max_rows), dtype=np.int64),
            np.zeros(b, dtype=np.int64),
            np.empty(b),
            np.zeros(b, dtype=bool),
            np.empty(b),
            np.zeros(b, dtype=np.int64),
        )

    def out(self) -> tuple[Any, ...]:
        return tuple(self.__dict__.values())
