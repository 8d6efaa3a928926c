"""`simulate`'s cycles in compiled blocks for the planners that have a compiled cycle (`ke-qp`:
planner/planners/ke_qp_compiled.py, and `ke-alm`: ke_alm_compiled.py), the path, drift and servo
included (planner/sim/closed_loop_kernel.py `ke_qp_block`, planner/planners/ke_alm_kernel.py
`ke_alm_block`).

A simulation is not real time, so computing up to `BLOCK_CYCLES` cycles in one call and then
handing them to the sink in order gives the sink what the per-cycle loop gives it: as a
`CycleBlock` of arrays to a sink that takes one (planner/planners/cycle_block.py; the MCAP
recorder), else as one record per cycle. A cycle the compiled code does not finish ends the
block; `simulate` runs that one through `planner.step` (the general path) and starts the next
block after it. The planner's memory (previous command, previous pose, query count, and ke-alm's
solver memory: multipliers, ρ, q̇) is left as its own step leaves it.

The records are those of the per-cycle loop to rounding: M(q) comes from the chain's bodies here,
from `pin.crba` there (tests/planner/test_closed_loop_block.py; for ke-alm, whose statuses and
iteration counts stay the same, tests/planner/test_ke_alm_blocks.py, which also shows them equal
bit for bit when the per-cycle step is given the chain's M).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.planners.base import Planner
from planner.planners.closed_loop_parts import (
    NO_DRIFT,
    NO_TABLE,
    POSE_DRIFT,
    POSE_IDENTITY,
    POSE_TABLE,
)
from planner.planners.cycle_block import CycleBlock
from planner.planners.cycle_record import CycleRecord, Status
from planner.planners.ke import KineticEnergyPlanner
from planner.planners.ke_alm_compiled import CompiledKeAlm, compiled_cycle
from planner.planners.ke_qp_compiled import CHUNK_CYCLES, CompiledKeQp, views_of
from planner.planners.ke_qp_kernel import DONE_OK, block_out
from planner.sim.closed_loop_kernel import block_inputs, ke_qp_block
from planner.world.disturbance import DriftSignal, PlatformDisturbance
from planner.world.path import WaypointPath

FloatArray = NDArray[np.float64]

BLOCK_CYCLES = CHUNK_CYCLES
"""Cycles per compiled call. The records of a block share its output arrays (as the per-cycle
step's chunks do), and the gap before a block's first record holds the whole block's compute
(about 4 ms): with 256 cycles a block that is 0.4 % of the cycles, below a p99's reach."""


class PoseTable:
    """Recorded platform poses as a `simulate` pose source: row k for cycle k, the last row after
    the end (closed-loop replay). Being a table, not a function, the blocks read it directly."""

    def __init__(self, poses: FloatArray) -> None:
        # writeable and C-ordered: the records hold rows of it, and the recorder's compiled
        # encoder refuses read-only vectors
        self.poses = np.array(poses, dtype=np.float64, order="C")
        if self.poses.ndim != 2 or self.poses.shape[1] != 7 or self.poses.shape[0] == 0:
            raise ValueError(f"a pose table is (rows ≥ 1, 7), got {self.poses.shape}")

    def __call__(self, k: int, _t: float) -> FloatArray:
        return self.poses[min(k, len(self.poses) - 1)]  # type: ignore[no-any-return]


def _path_tables(path: Any) -> tuple[FloatArray, ...] | None:
    if type(path) is not WaypointPath:
        return None
    starts: FloatArray = np.array(path._start_list, dtype=np.float64)  # type: ignore[attr-defined]
    w = _plain(path.waypoints, copy=True)
    return (starts, _plain(w[:-1], copy=True), np.diff(w, axis=0), _plain(path.durations, True), w)


def _plain(a: Any, copy: bool = False) -> FloatArray:
    """`a` as the one array type the block kernel is compiled for (float64, C-ordered, writeable):
    another layout or a read-only array would make numba compile another version of it, seconds
    inside a run. As it is when it already is one (and `copy` is not asked for)."""
    if (
        not copy
        and type(a) is np.ndarray
        and a.dtype == np.float64
        and a.flags.c_contiguous
        and a.flags.writeable
    ):
        return a
    return np.array(a, dtype=np.float64, order="C")


def _signal_rows(signals: tuple[DriftSignal, ...]) -> tuple[FloatArray, ...] | None:
    """The drift tables of `drift_pose` (along, lateral, heading), or None when a moving signal
    has other than the four drawn terms (its Python value then sums with np.sum)."""
    rows = []
    for sig in signals:
        if sig.scale != 0.0 and sig._terms is None:  # type: ignore[attr-defined]
            return None
        if sig.amplitudes.size == 4:
            rows.append((sig.amplitudes, sig.periods, sig.phases))
        else:  # a still signal: its terms are never evaluated
            rows.append((np.zeros(4), np.ones(4), np.zeros(4)))
    return (
        np.array([float(s.scale) for s in signals]),
        np.array([r[0] for r in rows], dtype=float),
        np.array([r[1] for r in rows], dtype=float),
        np.array([r[2] for r in rows], dtype=float),
        np.array([float(s._at_zero) for s in signals]),  # type: ignore[attr-defined]
        np.array([float(s.ramp_s) for s in signals]),
    )


class ClosedLoopBlocks:
    """The closed loop of one `ke-qp` run in compiled blocks (see the module docstring);
    `KeAlmBlocks` for `ke-alm`'s."""

    def __init__(
        self,
        fast: CompiledKeQp,
        path: tuple[FloatArray, ...],
        pose_mode: int,
        drift: tuple[FloatArray, ...],
        table: FloatArray,
        servo: tuple[FloatArray, FloatArray],
        dt: float,
    ) -> None:
        self.fast = fast
        self.path = path
        self.pose_mode = pose_mode
        self.drift = drift
        self.table = table
        self.servo = servo
        self.dt = dt
        self.command_anchor = fast.planner.accel_band == "command"
        self.cycles_done = 0
        """Cycles these blocks finished (the rest of a run went through `planner.step`)."""
        self.fallbacks = 0
        """Blocks ended early by a cycle the compiled code does not finish."""
        self.finished_block = False
        """The last `run` did every cycle it was asked for."""
        self.q_next, self.dq_next = np.empty(0), np.empty(0)

    @classmethod
    def of(
        cls,
        planner: Planner,
        path: Any,
        drift: PlatformDisturbance | None,
        base_poses: Callable[[int, float], FloatArray] | None,
        servo: Any,
        dt: float,
    ) -> ClosedLoopBlocks | None:
        """The blocks of this run, or None when a cycle of it must go through `planner.step`:
        another planner, a model with armature, another path type, another pose source than the
        seeded drift or a `PoseTable`, a drift signal of other than four terms."""
        if type(planner) is not KineticEnergyPlanner or not planner.compiled_cycle:
            return None
        fast = compiled_cycle(planner)
        tables = _path_tables(path)
        if fast is None or fast.has_armature or tables is None:
            return None
        if base_poses is None:
            assert drift is not None
            signals = (drift.along, drift.lateral, drift.heading)
            rows = _signal_rows(signals)
            if rows is None:
                return None
            moving = any(s.scale for s in signals)
            mode, table = (POSE_DRIFT if moving else POSE_IDENTITY), NO_TABLE
        elif type(base_poses) is PoseTable:
            mode, rows, table = POSE_TABLE, NO_DRIFT, base_poses.poses
        else:
            return None
        gain = np.array([g for g, _ in servo._per_joint], dtype=float)
        decay = np.array([d for _, d in servo._per_joint], dtype=float)
        kind = KeAlmBlocks if isinstance(fast, CompiledKeAlm) else ClosedLoopBlocks
        return kind(fast, tables, mode, rows, table, (gain, decay), dt)

    def run(self, k0: int, todo: int, q: FloatArray, dq: FloatArray) -> CycleBlock | None:
        """The block of cycles k0 … from the measured q, q̇ (at most `todo`); fewer when a cycle
        is left to `planner.step`, None when it is the first. `q_next`, `dq_next`: the state
        after the last one."""
        fast = self.fast
        planner, ca, n = fast.planner, fast.ca, fast.n
        b = min(todo, BLOCK_CYCLES)
        out = block_out(b, n, fast.max_rows)
        inputs = block_inputs(b, n)
        self.q_next, self.dq_next = np.empty(n), np.empty(n)
        last = planner._last_command
        prev = ca._prev_pose
        q, dq = _plain(q), _plain(dq)
        done = self._cycles(
            k0,
            b,
            q,
            dq,
            dq if last is None else _plain(last),
            q[:0] if prev is None else _plain(prev),
            prev is not None,
            out,
            inputs,
        )
        self.cycles_done += done
        self.finished_block = done == b
        if done < b:
            self.fallbacks += 1
        if done == 0:
            return None
        # the planner's memory as its own step leaves it after the last of these cycles
        planner._last_command = out[1][done - 1]
        ca._prev_pose = inputs[4][done - 1].copy()
        ca.queries += ca._n_pair_rows * done
        ca._last = None
        return _cycle_block(fast, out, inputs, k0, done, self.dt)

    def _cycles(
        self,
        k0: int,
        b: int,
        q: FloatArray,
        dq: FloatArray,
        anchor: FloatArray,
        before: FloatArray,
        has_prev: bool,
        out: tuple[Any, ...],
        inputs: tuple[Any, ...],
    ) -> int:
        """The compiled call of cycles k0 … k0 + b − 1 into `out` and `inputs`; the cycles done
        (anchor: the previous command or q̇, before: the previous pose, read when has_prev)."""
        fast = self.fast
        return int(
            ke_qp_block(
                k0,
                b,
                self.dt,
                q,
                dq,
                anchor,
                self.command_anchor,
                before,
                has_prev,
                self.path,
                self.pose_mode,
                self.drift,
                self.table,
                self.servo,
                fast.bodies,
                fast.model_args,
                fast.cycle_args,
                fast.collision_args,
                fast.settings_address,
                fast.check_tol,
                fast.relax_weight,
                out,
                inputs,
                self.q_next,
                self.dq_next,
            )
        )


class KeAlmBlocks(ClosedLoopBlocks):
    """The closed loop of one `ke-alm` run in compiled blocks: the same loop, the cycle that of
    ke_alm_kernel.py, the solver's warm-start memory carried through each block and committed to
    the `ALMSolver` after its last cycle done (`CompiledKeAlm.run_block`), so a cycle left to
    `planner.step` starts from the memory the per-cycle path would give it."""

    fast: CompiledKeAlm

    def _cycles(
        self,
        k0: int,
        b: int,
        q: FloatArray,
        dq: FloatArray,
        anchor: FloatArray,
        before: FloatArray,
        has_prev: bool,
        out: tuple[Any, ...],
        inputs: tuple[Any, ...],
    ) -> int:
        loop = (
            k0,
            b,
            self.dt,
            self.command_anchor,
            self.path,
            self.pose_mode,
            self.drift,
            self.table,
            self.servo,
            self.fast.bodies,
            inputs,
            self.q_next,
            self.dq_next,
        )
        return self.fast.run_block(q, dq, anchor, before, has_prev, out, loop)


_SCALARS = (0, 6, 8, 12, 13, 15, 16, 17, 18)
"""The `block_out` arrays of `CompiledKeQp.record`'s scalars, in its order."""
_STATUS_NAMES: tuple[Status, ...] = ("ok", "relaxed")
"""A block cycle's status: "ok" when its code is DONE_OK, else "relaxed" (`record`'s rule)."""


def _cycle_block(
    fast: CompiledKeQp,
    out: tuple[Any, ...],
    inputs: tuple[Any, ...],
    k0: int,
    done: int,
    dt: float,
) -> CycleBlock:
    """The block of cycles k0 … k0 + done − 1 from the kernel's outputs and inputs; its records
    are `fast.record`'s, made only when asked for."""
    index = np.arange(k0, k0 + done, dtype=np.int64)
    t = (index * dt).astype(np.float64, copy=False)  # (k0 + j) * dt, the per-cycle loop's floats
    arrays = (out[1], out[2], out[3], out[4], out[5], out[9], out[10], out[11], out[7], out[14])
    q_in, dq_in, xref_in, xdref_in, pose_in = inputs
    n_rows = out[6]
    row_set = out[8][:done]
    if fast.max_rows <= 63:  # the row set names the rows (see CompiledKeQp.names)
        changed = np.flatnonzero(row_set[1:] != row_set[:-1]) + 1
        name_changes = np.concatenate((np.zeros(1, np.int64), changed))
    else:
        name_changes = np.arange(done, dtype=np.int64)

    def record(j: int) -> CycleRecord:
        scalars = tuple(out[i].item(j) for i in _SCALARS)
        return fast.record(
            arrays, j, scalars, (k0 + j) * dt, k0 + j, q_in[j], dq_in[j], xref_in[j],
            xdref_in[j], pose_in[j],
        )  # fmt: skip

    def all_records() -> list[CycleRecord]:
        views = views_of(out)
        scalars = zip(*(out[i][:done].tolist() for i in _SCALARS), strict=True)
        q, dq, xr, xdr, pose = (list(a) for a in inputs)
        make = fast.record
        return [
            make(views, j, s, (k0 + j) * dt, k0 + j, q[j], dq[j], xr[j], xdr[j], pose[j])
            for j, s in zip(range(done), scalars, strict=False)
        ]

    def names(j: int) -> tuple[list[str], list[str]]:
        return fast.names(int(row_set[j]), out[7][j], int(n_rows[j]))

    return CycleBlock(
        count=done,
        t=t,
        index=index,
        q=q_in,
        dq=dq_in,
        dq_cmd=out[1],
        lower=out[2],
        upper=out[3],
        x=out[4],
        x_ref=xref_in,
        xdot_ref=xdref_in,
        xdot_task=out[5],
        base_pose=pose_in,
        a_rows=out[9],
        b=out[10],
        n_rows=n_rows if fast.planner.use_constraint_rows else np.zeros(done, np.int64),
        distances=out[11],
        n_distances=n_rows,
        active=out[14],
        n_active=out[13],
        iterations=out[15],
        residual=out[16],
        solve_time=out[18][:done] * 1e-9,
        status=(out[0][:done] != DONE_OK).astype(np.int64),
        status_names=_STATUS_NAMES,
        kinetic_energy=out[17],
        min_clearance=out[12],
        name_changes=name_changes,
        names=names,
        record=record,
        all_records=all_records,
    )
