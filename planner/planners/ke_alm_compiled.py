"""`ke-alm`'s cycle as one compiled call (planner/planners/ke_alm_kernel.py): `ke-qp`'s compiled
cycle (ke_qp_compiled.py, the same records, names and chunks) with the paper's PHR-ALM solved by
planner/qp/solvers/alm_kernel.py, and the solver's warm-start memory carried from cycle to cycle.

A `KineticEnergyPlanner` with an `ALMSolver` whose inner loop is "newton" (the default, the one
compiled) on a bridge `CompiledKeQp` takes qualifies. The memory (multipliers, ρ, q̇) stays the
`ALMSolver`'s own: each call reads it from the solver and, after the cycles it finishes, writes
back what `ALMSolver.solve` would have left after the last, so a cycle on the general path (the
call returns NOT_DONE for it) continues from the same memory. One compiled entry,
`ke_alm_block`, runs both the one cycle `step` gives and the closed-loop blocks of
planner/sim/closed_loop_block.py (`run_block`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.planners.closed_loop_parts import NO_DRIFT, NO_PATH, NO_TABLE, POSE_GIVEN
from planner.planners.ke_alm_kernel import MEMORY_KEPT, MEMORY_RESET, ke_alm_block, memory_out
from planner.planners.ke_qp_compiled import (
    CHUNK_CYCLES,
    CompiledKeQp,
    FloatArray,
    compiled_constraint,
)
from planner.planners.ke_qp_kernel import NOT_DONE
from planner.qp.solvers.alm import ALMSolver
from planner.qp.solvers.alm_kernel import settings_tuple

_NO_MEMORY = (-1, -1, -1)
_EMPTY = np.zeros(0)
_F64 = np.dtype(np.float64)
_PLAIN_FLAGS = 0x1 | 0x100 | 0x400  # C-contiguous, aligned, writeable (ke_qp_compiled's)


class CompiledKeAlm(CompiledKeQp):
    """The compiled cycle of one `ke-alm` planner (a `KineticEnergyPlanner` with `ALMSolver`)."""

    KERNEL: Any = staticmethod(ke_alm_block)

    @classmethod
    def of(cls, planner: Any) -> CompiledKeAlm | None:
        """The compiled cycle of `planner`, or None when its cycles must take the general path."""
        solver = getattr(planner, "solver", None)
        if type(solver) is not ALMSolver or solver.inner != "newton":
            return None
        ca = compiled_constraint(planner)
        if ca is None:
            return None
        return cls(planner, ca, settings_tuple(solver))

    def __init__(self, planner: Any, ca: Any, settings: Any) -> None:
        super().__init__(planner, ca, settings)
        n = self.n
        self._one_cycle = (
            0,
            1,
            float(planner.dt),
            True,  # the band's centre is the anchor `step` gives
            NO_PATH,
            POSE_GIVEN,
            NO_DRIFT,
            NO_TABLE,
            (np.zeros(n), np.zeros(n)),
            self.bodies,
            tuple(np.zeros((1, w)) for w in (n, n, 3, 3, 7)),
            np.zeros(n),
            np.zeros(n),
        )
        """`ke_alm_block`'s loop argument for the one cycle `step` gives (its path, drift, pose
        table, servo and inputs not read; of the types a block's are, so one compiled version)."""
        self._given = (np.zeros(3), np.zeros(3), np.zeros(7), np.zeros((n, n)))
        """The given x_ref, ẋ_ref, pose and M(q) `ke_alm_block` does not read in a block."""

    def _solver_setup(self, settings: Any) -> None:
        self.settings = settings
        self.solver: ALMSolver = self.planner.solver
        self.accept_residual = float(self.planner.accept_residual)
        self._memory: tuple[FloatArray, FloatArray] = (_EMPTY, _EMPTY)
        self._memory_views: tuple[list[Any], list[Any]] = ([], [])

    def _new_chunk(self) -> None:
        super()._new_chunk()
        memory = memory_out(CHUNK_CYCLES, self.n, self.max_rows)
        self._memory = memory
        self._memory_views = (list(memory[0]), list(memory[1]))

    def memory_in(self) -> tuple[FloatArray, tuple[int, int, int], float, FloatArray]:
        """The solver's warm-start memory as `ke_alm_block` takes it: (y, (m, n, p) or
        (−1, −1, −1) for none, ρ, q̇ or an empty array)."""
        solver = self.solver
        y, shape, x = solver._y, solver._shape, solver._x
        if y is None or shape is None:
            y, shape = _EMPTY, _NO_MEMORY
        elif not _plain(y):
            y = np.array(y, dtype=np.float64)  # the kept overload takes plain vectors only
        if x is None:
            x = _EMPTY
        elif not _plain(x):
            x = np.array(x, dtype=np.float64)
        return y, shape, float(solver._rho), x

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
        res = self._call(
            entry, (q, dq, anchor, x_ref, xdot_ref, pose, before, has_prev, M), self._out,
            self._memory, k, self._one_cycle,
        )  # fmt: skip
        if res[0] != NOT_DONE:
            self.commit(res[10:], self._memory_views)
        return res[:9]

    def run_block(
        self,
        q: FloatArray,
        dq: FloatArray,
        anchor: FloatArray,
        before: FloatArray,
        has_prev: bool,
        out: tuple[Any, ...],
        loop: tuple[Any, ...],
    ) -> int:
        """`ke_alm_block` over a closed-loop block (loop: its argument of that name, the cycles
        into slots 0 … of `out`, a `block_out`) from the measured q, q̇ and the planner's memory
        (anchor: its previous command or q̇, before: its previous pose, read when has_prev); the
        cycles done. The solver's memory is then what it is after the last of them cycle by
        cycle."""
        memory = memory_out(len(out[0]), self.n, self.max_rows)
        x_ref, xdot_ref, pose, M = self._given
        res = self._call(
            self.KERNEL, (q, dq, anchor, x_ref, xdot_ref, pose, before, has_prev, M), out,
            memory, 0, loop,
        )  # fmt: skip
        self.commit(res[10:], memory)
        return int(res[9])

    def _call(
        self,
        entry: Any,
        cycle: tuple[Any, ...],
        out: tuple[Any, ...],
        memory: tuple[FloatArray, FloatArray],
        k: int,
        loop: tuple[Any, ...],
    ) -> Any:
        """`entry` (`ke_alm_block` or its kept overload) on cycle = (q, q̇, anchor, x_ref, ẋ_ref,
        pose, before, has_prev, M), this planner's tables and the solver's memory."""
        return entry(
            *cycle,
            self.model_args,
            self.cycle_args,
            self.collision_args,
            self.settings,
            self.memory_in(),
            self.accept_residual,
            self.relax_weight,
            out,
            memory,
            k,
            loop,
        )

    def commit(self, memory: tuple[int, int, int, float], slots: Any) -> None:
        """What `ALMSolver.solve` leaves in the solver after the last cycle `ke_alm_block` did:
        memory = (source, m, p, ρ) as it returns them, the y and q̇ rows in slots."""
        source, m, p, rho = memory
        if source == MEMORY_KEPT:
            return
        solver = self.solver
        if source == MEMORY_RESET:
            solver.reset()
            return
        n = self.n
        solver._shape = (int(m), n, int(p))
        solver._y = slots[0][source][: m + 2 * n + p]
        solver._x = slots[1][source]
        solver._rho = float(rho)


def _plain(a: Any) -> bool:
    return bool(
        type(a) is np.ndarray
        and a.ndim == 1
        and a.dtype == _F64
        and a.flags.num & _PLAIN_FLAGS == _PLAIN_FLAGS
    )


def compiled_cycle(planner: Any) -> CompiledKeQp | None:
    """The compiled cycle of a `KineticEnergyPlanner` (`ke-qp`'s or `ke-alm`'s), or None."""
    return CompiledKeQp.of(planner) or CompiledKeAlm.of(planner)
