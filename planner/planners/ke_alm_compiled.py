"""`ke-alm`'s cycle as one compiled call (planner/planners/ke_alm_kernel.py): `ke-qp`'s compiled
cycle (ke_qp_compiled.py, the same records, names and chunks) with the paper's PHR-ALM solved by
planner/qp/solvers/alm_kernel.py, and the solver's warm-start memory carried from cycle to cycle.

A `KineticEnergyPlanner` with an `ALMSolver` whose inner loop is "newton" (the default, the one
compiled) on a bridge `CompiledKeQp` takes qualifies. The memory (multipliers, ρ, q̇) stays the
`ALMSolver`'s own: each cycle reads it from the solver and, when the compiled call finishes the
cycle, writes back what `ALMSolver.solve` would have left, so a cycle on the general path (the
call returns NOT_DONE and leaves the solver as it was) continues from the same memory.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.planners.ke_alm_kernel import ke_alm_slot, memory_out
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

    KERNEL: Any = staticmethod(ke_alm_slot)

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
        res = entry(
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
            self.settings,
            (y, shape, float(solver._rho), x),
            self.accept_residual,
            self.relax_weight,
            self._out,
            self._memory,
            k,
        )
        if res[0] != NOT_DONE:
            self._commit(res, k)
        return res[:9]

    def _commit(self, res: tuple[Any, ...], k: int) -> None:
        """What `ALMSolver.solve` leaves in the solver after the cycle's last solve."""
        solver = self.solver
        if not res[9]:
            solver.reset()
            return
        if not solver.warm:
            return
        n = self.n
        m = int(res[10])
        p = int(res[1]) if self.planner.use_constraint_rows else 0
        solver._shape = (m, n, p)
        solver._y = self._memory_views[0][k][: m + 2 * n + p]
        solver._x = self._memory_views[1][k]
        solver._rho = float(res[11])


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
