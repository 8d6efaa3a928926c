"""`ke-plan`: the cycle layer of the two-layer look-ahead planner.

Every cycle solves the paper's QP (21) — the same task equality, the same Ω± and the same
damper rows, so the safety guarantee does not depend on the plan (nor on the QP solver, the
setting `cycle_solver`: builtin.KE_PLAN_CYCLE_SOLVER) — with the cost

    ½ q̇ᵀ M q̇ + ½ φ (q̇ − u)ᵀ W (q̇ − u),   u = v_plan(t_{k+1}) + k_q (q_plan(t_k) − q_k)

where (q_plan, v_plan) is the path layer's plan (planner/planners/path_plan.py) and W the
diagonal of each joint's self-motion inertia: the kinetic energy it costs to move joint i at
1 rad/s while the end effector stands still (`self_motion_inertia`). With W = M the plan would
be ignored: joint 5's deviation from it costs almost nothing (M₅₅ = 8e-4 kg·m²), and joint 5 is
exactly the joint the plan must hold back. W is floored at `plan_inertia_floor` (10 kg·m²) so
that under drift the cycle does not hand the platform's motion to joint 5 either. Without a
usable plan (none yet, stale, failed) the cycle is the paper's QP alone and the record says so
(`plan_status`). When the QP has to relax the task (ke.py's fallbacks) the plan term is
dropped: W reaches 10⁷ on a joint that cannot move without moving the end effector, three
orders above the relaxed task's weight, so keeping it would follow the plan instead of the
path (31 mm on Bridge-I at 0.1 m drift, measured).

Platform feedforward (`platform_feedforward`, on by default): the paper's task rate ẋ_ref is the
reference's rate in the world; in the base frame of a moving platform the target also moves by
−Rᵀ(ṗ + ω × (x_ref − p)). The cycle estimates ṗ and ω from the last two measured base poses (the
same poses the collision rows' feedforward uses), so under drift the arm does not lag the path by
|ṗ|/k_p (4–8 mm at 0.1 m drift with k_p = 2/s for every planner without it, tests/safety/SWEEP.md).

With daqp on a prism bridge the cycle, its first two fallbacks included, runs as one compiled call
(planner/planners/ke_plan_compiled.py: a paced cycle ~2.5× cheaper); the methods below are the
general path, the reference it is tested against, and the path of every cycle it does not finish.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from planner.planners import plan_tracking_kernel
from planner.planners.base import (
    CycleConstraint,
    CycleContext,
    CycleInput,
    CycleSettings,
)
from planner.planners.cycle_record import CycleRecord, PlanStatus
from planner.planners.ke import KineticEnergyPlanner
from planner.planners.ke_plan_compiled import CompiledKePlan
from planner.planners.path_plan import PathPlan
from planner.qp.problem import VelocityQP
from planner.qp.solvers.base import QPSolver
from planner.robot.model import JointLimits, RobotModel

FloatArray = NDArray[np.float64]

SELF_MOTION_INERTIA_MAX = plan_tracking_kernel.SELF_MOTION_INERTIA_MAX


def self_motion_inertia(M: FloatArray, J: FloatArray) -> FloatArray:
    """m_i = min q̇ᵀ M q̇ subject to J q̇ = 0, q̇_i = 1, for every joint i.

    With P = M⁻¹ − M⁻¹Jᵀ(J M⁻¹ Jᵀ)⁻¹ J M⁻¹ (the M⁻¹-projector onto J's null space), m_i = 1/P_ii
    (the Schur complement of the 2-constraint problem), at most SELF_MOTION_INERTIA_MAX
    (compiled: plan_tracking_kernel.py)."""
    return plan_tracking_kernel.self_motion_inertia(
        np.ascontiguousarray(M, dtype=float),
        np.ascontiguousarray(J, dtype=float),
        SELF_MOTION_INERTIA_MAX,
    )


@dataclass(frozen=True)
class PlanView:
    """What the cycle layer sees of the plan source at one cycle."""

    plan: PathPlan | None
    status: PlanStatus
    """`ok`: the plan is followed; `none`: no plan yet; `stale`: the newest plan is older than
    allowed; `failed`: the last planning attempt failed and no valid plan is left."""


class PlanSource(Protocol):
    """Where the cycle layer gets its plan (a fixed plan, or a re-planner)."""

    def view(self, inp: CycleInput) -> PlanView: ...

    def reset(self) -> None: ...

    def settings(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class TrackingSettings:
    plan_weight: float = 10.0
    """φ (dimensionless): the weight of following the plan against ½ q̇ᵀMq̇ (10 and 1000 gave the
    same run on Bridge-I in the prototype: W already dwarfs M in the directions that matter)."""
    plan_position_gain: float = 0.5
    """k_q (1/s): how fast a deviation from the plan's positions is corrected."""
    platform_feedforward: bool = True
    """Add the platform's estimated motion to the task rate (module docstring)."""
    plan_inertia_floor: float = 10.0
    """W_i is at least this (kg·m²; kg for a prismatic joint). Under drift the cycle has to
    absorb the platform's motion, and it gives it to the joint with the smallest
    (M + φW)-cost per unit of end-effector motion: without a floor that is joint 5 (W₅ ≈ 0.5,
    on a 0.3 m lever, against W₃ ≈ 29 kg direct and W₄ ≈ 90 on ~1.5 m). Joint 5 then spends
    the acceleration its swing in the plan needs, falls behind the plan and cannot catch up
    within its limit (measured: Bridge-I seed 2 at 0.1 m drift, q₅ 0.4 rad behind at 60 s,
    37 mm and 1,346 relaxed cycles from 104 s). With W₅ ≥ 10 the heavy joints take the drift
    and joint 5 keeps to the plan: 1.24 mm, ∫K 0.59 J·s. The nominal runs do not change
    (the drift is what the floor moves; ∫K 0.4903 / 0.1107 J·s either way); 100 gives the same
    as 10 there."""


class PlanTrackingPlanner(KineticEnergyPlanner):
    """The paper's QP with the plan-following cost (module docstring)."""

    def __init__(
        self,
        model: RobotModel,
        limits: JointLimits,
        dt: float,
        solver: QPSolver,
        source: PlanSource,
        tracking: TrackingSettings | None = None,
        name: str = "ke-plan",
        cycle: CycleSettings | None = None,
        relax_weight: float = 1.0e4,
        constraints: list[CycleConstraint] | None = None,
        use_constraint_rows: bool = True,
    ) -> None:
        super().__init__(
            model, limits, dt, solver, name, cycle, relax_weight, constraints, use_constraint_rows
        )
        self.source = source
        self.tracking = tracking or TrackingSettings()
        self._view = PlanView(None, "none")
        self._u: FloatArray | None = None
        self._paper_qp: VelocityQP | None = None
        self._events_seen = 0
        self._prev_pose: tuple[float, FloatArray] | None = None
        self._compiled_plan: CompiledKePlan | None = None
        self._compiled_plan_looked_for = False
        """As `KineticEnergyPlanner._compiled_looked_for`, for ke-plan's own compiled cycle."""

    def reset(self) -> None:
        super().reset()
        self.source.reset()
        self._events_seen = 0
        self._prev_pose = None
        self._compiled_plan_looked_for = False

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        state["_compiled_plan"], state["_compiled_plan_looked_for"] = None, False
        return state

    def close(self) -> None:
        """Stops the plan source's worker, if it has one."""
        close = getattr(self.source, "close", None)
        if callable(close):
            close()

    def settings(self) -> dict[str, Any]:
        out = super().settings()
        out["cycle_solver"] = self.solver_name
        out["plan_weight"] = self.tracking.plan_weight
        out["plan_position_gain"] = self.tracking.plan_position_gain
        out["platform_feedforward"] = self.tracking.platform_feedforward
        out["plan_inertia_floor"] = self.tracking.plan_inertia_floor
        out["plan_source"] = self.source.settings()
        return out

    def plan_velocity(self, ctx: CycleContext) -> FloatArray | None:
        """u for this cycle, or None without a usable plan."""
        plan = self._view.plan
        if plan is None or self._view.status != "ok":
            return None
        return plan_tracking_kernel.plan_tracking_velocity(
            plan.q,
            plan.v,
            plan.t0,
            plan.h,
            float(ctx.inp.t),
            self.dt,
            self.tracking.plan_position_gain,
            ctx.kin.q,
        )

    def prepare(self, inp: CycleInput) -> CycleContext:
        ctx = super().prepare(inp)
        pose = np.array(inp.base_pose, dtype=float)
        prev, self._prev_pose = self._prev_pose, (float(inp.t), pose)
        if not self.tracking.platform_feedforward or prev is None:
            return ctx
        span = float(inp.t) - prev[0]
        if span <= 0.0 or prev[1].tobytes() == pose.tobytes():
            return ctx
        x_ref = np.asarray(inp.x_ref, dtype=float)
        moving = plan_tracking_kernel.platform_motion_at(prev[1], pose, span, x_ref)
        return replace(ctx, xdot_task=ctx.xdot_task - ctx.base_R.T @ moving)

    def build_qp(self, ctx: CycleContext) -> VelocityQP:
        qp = super().build_qp(ctx)
        self._paper_qp = qp
        u = self.plan_velocity(ctx)
        self._u = u
        if u is None:
            return qp
        w = self.tracking.plan_weight * np.maximum(
            self_motion_inertia(ctx.kin.M, ctx.kin.J), self.tracking.plan_inertia_floor
        )
        return replace(qp, H=qp.H + np.diag(w), f=qp.linear - w * u)

    def _relaxed(self, qp: VelocityQP, lower: FloatArray, upper: FloatArray) -> VelocityQP:
        """ke.py's relaxed QP on the paper's cost: the task before the plan (module docstring)."""
        paper = self._paper_qp if self._paper_qp is not None else qp
        return super()._relaxed(replace(qp, H=paper.H, f=paper.f), lower, upper)

    def step(self, inp: CycleInput) -> CycleRecord:
        self._view = view = self.source.view(inp)
        self._u = None
        if not self._compiled_plan_looked_for:
            own_cycle = type(self) is PlanTrackingPlanner
            self._compiled_plan = (
                CompiledKePlan.of(self) if self.compiled_cycle and own_cycle else None
            )
            self._compiled_plan_looked_for = True
        fast = self._compiled_plan
        plan = view.plan
        record = None
        if fast is not None:
            # the usual cycle: one compiled call (ke_plan_kernel.py), or None and then the
            # general path below with nothing changed
            record = fast.step(inp, plan if view.status == "ok" else None)
        if record is None:
            record = super().step(inp)
            record.plan_velocity = (
                np.full(self.model.n, np.nan) if self._u is None else np.asarray(self._u, float)
            )
        record.plan_status = view.status
        record.plan_version = 0 if plan is None else plan.version
        events = getattr(self.source, "events", [])
        if len(events) > self._events_seen:
            record.plan_events = [json.dumps(asdict(e)) for e in events[self._events_seen :]]
            self._events_seen = len(events)
        return record
