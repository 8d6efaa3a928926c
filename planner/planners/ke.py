"""The paper's planner: minimise kinetic energy ½ q̇ᵀM(q)q̇ subject to the task
J q̇ = ẋ, the collision dampers A q̇ ≤ B and the merged bounds Ω± (QP 21).

When the QP has no solution the cycle falls back, in this documented order,
keeping safety before tracking:
1. `relaxed`: the task moves into the cost (½ q̇ᵀ(M + w JᵀJ)q̇ − w ẋᵀJ q̇); all
   bounds and collision rows stay hard;
2. `relaxed`: also the acceleration limit is dropped (velocity and position
   limits and collision rows stay hard) — the collision rows demand a faster
   change than the acceleration limit allows;
3. `infeasible`: even velocity/position limits and collision rows conflict; the
   command is the solver's best point clipped to the velocity/position interval.

With daqp on a prism bridge (`ke-qp`) the usual cycle, fallbacks 1–2 included, runs as one
compiled call (planner/planners/ke_qp_compiled.py), and so it does with the PHR-ALM (`ke-alm`,
planner/planners/ke_alm_compiled.py); the methods below are the general path, and the path of
every cycle that call does not finish.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.errors import InfeasibleQPError, SolverError
from planner.planners.base import (
    CycleConstraint,
    CycleContext,
    CycleInput,
    CycleSettings,
    VelocityPlannerBase,
    VelocitySolution,
)
from planner.planners.cycle_record import CycleRecord, Status
from planner.planners.ke_alm_compiled import compiled_cycle
from planner.planners.ke_qp_compiled import CompiledKeQp
from planner.qp.problem import VelocityQP
from planner.qp.solvers.base import QPSolver, SolveResult
from planner.robot.model import JointLimits, RobotModel


class KineticEnergyPlanner(VelocityPlannerBase):
    def __init__(
        self,
        model: RobotModel,
        limits: JointLimits,
        dt: float,
        solver: QPSolver,
        name: str = "ke-alm",
        cycle: CycleSettings | None = None,
        relax_weight: float = 1.0e4,
        constraints: list[CycleConstraint] | None = None,
        use_constraint_rows: bool = True,
    ) -> None:
        super().__init__(model, limits, dt, cycle, constraints, use_constraint_rows)
        self.solver = solver
        self.name = name
        self.solver_name = solver.name
        self.relax_weight = float(relax_weight)
        self.accept_residual = 1e-6
        """A solver that stops short of its tolerance still gives the command when its point
        meets the constraints to within this (rad/s, m/s); the residual is logged."""
        self.compiled_cycle = True
        """Use the compiled cycle when this planner has one; False: the general path every cycle
        (the reference tests/planner/test_ke_qp_compiled.py holds the compiled cycle to)."""
        self._compiled: CompiledKeQp | None = None
        self._compiled_looked_for = False
        """`_compiled` was looked for since the last `reset` (settings may change between runs,
        never within one); None then means this planner has no compiled cycle."""

    def reset(self) -> None:
        super().reset()
        self._compiled_looked_for = False
        reset = getattr(self.solver, "reset", None)
        if callable(reset):
            reset()

    def step(self, inp: CycleInput) -> CycleRecord:
        if not self._compiled_looked_for:
            own_cycle = type(self) is KineticEnergyPlanner  # a subclass (ke-plan) has its own
            self._compiled = compiled_cycle(self) if self.compiled_cycle and own_cycle else None
            self._compiled_looked_for = True
        fast = self._compiled
        if fast is not None:
            record = fast.step(inp)
            if record is not None:
                return record
        return super().step(inp)

    def __getstate__(self) -> dict[str, Any]:
        # the compiled cycle holds a ctypes struct (not picklable): a copy looks for its own
        state = self.__dict__.copy()
        state["_compiled"], state["_compiled_looked_for"] = None, False
        return state

    def settings(self) -> dict[str, Any]:
        out = super().settings()
        out["relax_weight"] = self.relax_weight
        solver_settings = getattr(self.solver, "settings", None)
        if callable(solver_settings):
            out["solver"] = solver_settings()
        return out

    def build_qp(self, ctx: CycleContext) -> VelocityQP:
        """QP (21) for this cycle, exactly as solved when the cycle is `ok`."""
        G = ctx.rows.G if self.use_constraint_rows else np.zeros((0, self.model.n))
        h = ctx.rows.h if self.use_constraint_rows else np.zeros(0)
        return VelocityQP(
            H=ctx.kin.M,
            J=ctx.kin.J,
            xdot=ctx.xdot_task,
            lower=ctx.bounds.lower,
            upper=ctx.bounds.upper,
            A=G,
            b=h,
        )

    def _relaxed(self, qp: VelocityQP, lower: np.ndarray, upper: np.ndarray) -> VelocityQP:
        w = self.relax_weight
        J, xdot = qp.J, qp.xdot
        return VelocityQP(
            H=qp.H + w * (J.T @ J),
            J=np.zeros((0, qp.n)),
            xdot=np.zeros(0),
            lower=lower,
            upper=upper,
            A=qp.A,
            b=qp.b,
            f=qp.linear - w * (J.T @ xdot),  # keeps a planner's own linear cost term (ke-plan)
        )

    @staticmethod
    def _solution(res: SolveResult, status: Status, qp: VelocityQP) -> VelocitySolution:
        return VelocitySolution(res.dq, status, res.iterations, res.residual, res.active)

    def solve_velocity(self, ctx: CycleContext) -> VelocitySolution:
        qp = self.build_qp(ctx)
        base_status: Status = "relaxed" if ctx.bounds.relaxed else "ok"
        try:
            res = self.solver.solve(qp)
            return self._solution(res, base_status, qp)
        except InfeasibleQPError:
            pass
        except SolverError as exc:
            # non-convergence: keep the solver's last point if it is feasible to within
            # `accept_residual` (the residual is logged); otherwise treat the cycle as infeasible
            best = exc.result
            if best is not None and np.all(np.isfinite(best.dq)):
                dq = np.clip(best.dq, qp.lower, qp.upper)
                residual = max(qp.equality_residual(dq), qp.inequality_violation(dq))
                if residual <= self.accept_residual:
                    return VelocitySolution(
                        dq, base_status, best.iterations, residual, qp.active_set(dq)
                    )
        relaxed = self._relaxed(qp, qp.lower, qp.upper)
        try:
            return self._solution(self.solver.solve(relaxed), "relaxed", relaxed)
        except SolverError:
            pass
        lo, hi = ctx.bounds.safe_lower, ctx.bounds.safe_upper
        safe = self._relaxed(qp, lo, hi)
        try:
            sol = self._solution(self.solver.solve(safe), "relaxed", safe)
        except SolverError as exc:
            best = getattr(exc.result, "dq", None)
            guess = np.zeros(qp.n) if best is None else np.nan_to_num(np.asarray(best, float))
            dq = np.clip(guess, lo, hi)
            sol = VelocitySolution(dq, "infeasible", 0, safe.inequality_violation(dq), [])
        sol.lower, sol.upper = lo, hi
        return sol
