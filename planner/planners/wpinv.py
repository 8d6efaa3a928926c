"""Method (1) of the paper (its ref. [9]): the inertia-weighted pseudoinverse with
a joint-limit weighting and velocity-limit scaling. No acceleration limit, no
obstacles — as the paper describes the baseline.

    q̇ = W⁻¹ Jᵀ (J W⁻¹ Jᵀ)⁻¹ ẋ,     W = D M(q) D,   D = diag(√w_i)

* M(q) makes the unweighted solution the minimum-kinetic-energy one (min ½q̇ᵀMq̇
  s.t. Jq̇ = ẋ), as the paper says all three methods use kinetic energy.
* w_i is the weighted least-norm (WLN) joint-limit weight of
  T. F. Chan and R. V. Dubey, "A weighted least-norm solution based scheme for
  avoiding joint limits for redundant joint manipulators", IEEE Trans. Robotics
  and Automation 11(2):286–292, 1995, built on the performance criterion

      H(q) = Σ_i (q_i,max − q_i,min)² / (4 (q_i,max − q_i)(q_i − q_i,min))
      ∂H/∂q_i = (q_i,max − q_i,min)² (2q_i − q_i,max − q_i,min)
                / (4 (q_i,max − q_i)² (q_i − q_i,min)²)

      w_i = 1 + |∂H/∂q_i|  if Δ|∂H/∂q_i| ≥ 0 (moving toward a limit)
      w_i = 1              otherwise (moving away: no penalty)

  w_i = 1 at the middle of the range and → ∞ at a limit, so a joint slows down
  as it approaches its limit and never reaches it in continuous time.
* Velocity-limit scaling: the whole q̇ is multiplied by
  s = min(1, min_i q̇_max,i / |q̇_i|), which keeps the direction (and so the
  end-effector path direction) and gives up only speed.

Choices where the sources are silent (documented here, tested in
tests/baselines/):
* How M and the WLN weights combine: W = D M D. It is symmetric positive
  definite, equals M when every w_i = 1 (far from the limits the planner is
  exactly the minimum-KE pseudoinverse) and, in the variables z = D q̇, is the
  kinetic energy again. Chan & Dubey use W = diag(w) alone.
* Δ|∂H/∂q| is the change since the previous cycle's measured q; on the first
  cycle of a run (no previous value) the weight is applied (the conservative
  side).
* The gradient is evaluated at q clipped a hair inside [q_min, q_max] so a
  measured position at or past a limit (servo lag, disturbance) gives a large
  finite weight instead of a division by zero or a sign flip.
* The cycle is `relaxed` when the velocity scaling was active (tracking given
  up for the velocity limit), `ok` otherwise; `iterations` = 1 (closed form);
  `residual` = ‖J q̇ − ẋ‖∞; `active` is the set of Ω± bounds (the record's
  `lower`/`upper`, which include the acceleration limit this method ignores)
  that the command touches or crosses, by the log's convention.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.planners.base import (
    CycleConstraint,
    CycleContext,
    CycleSettings,
    VelocityPlannerBase,
    VelocitySolution,
)
from planner.planners.cycle_record import Status
from planner.qp.problem import VelocityQP
from planner.robot.model import JointLimits, RobotModel

FloatArray = NDArray[np.float64]

#: fraction of a joint's range kept between the clipped position and its limit in ∂H/∂q
_EDGE = 1.0e-6


def wln_gradient(q: FloatArray, q_min: FloatArray, q_max: FloatArray) -> FloatArray:
    """∂H/∂q of Chan & Dubey's joint-limit criterion (signed; 0 at mid-range)."""
    span = q_max - q_min
    qc = np.clip(q, q_min + _EDGE * span, q_max - _EDGE * span)
    return span**2 * (2.0 * qc - q_max - q_min) / (4.0 * (q_max - qc) ** 2 * (qc - q_min) ** 2)


def wln_weights(
    q: FloatArray,
    q_min: FloatArray,
    q_max: FloatArray,
    previous_gradient: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """(w, ∂H/∂q): w_i = 1 + |∂H/∂q_i| when |∂H/∂q_i| has not decreased since
    `previous_gradient` (or when there is none), else 1."""
    grad = wln_gradient(q, q_min, q_max)
    mag = np.abs(grad)
    if previous_gradient is None:
        toward = np.ones(q.shape, dtype=bool)
    else:
        toward = mag - np.abs(previous_gradient) >= 0.0
    return np.where(toward, 1.0 + mag, 1.0), grad


def weighted_pinv_velocity(W: FloatArray, J: FloatArray, xdot: FloatArray) -> FloatArray:
    """q̇ = W⁻¹Jᵀ(JW⁻¹Jᵀ)⁻¹ẋ: the minimiser of ½q̇ᵀWq̇ subject to Jq̇ = ẋ (W SPD, J full row rank)."""
    WiJt = np.linalg.solve(W, J.T)
    return np.asarray(WiJt @ np.linalg.solve(J @ WiJt, xdot))


def velocity_scale(dq: FloatArray, dq_max: FloatArray) -> float:
    """Largest s ≤ 1 with |s q̇_i| ≤ q̇_max,i for every joint."""
    mag = np.abs(dq)
    moving = mag > 0.0
    if not moving.any():
        return 1.0
    return float(min(1.0, np.min(dq_max[moving] / mag[moving])))


class WeightedPinvPlanner(VelocityPlannerBase):
    """Method (1): inertia × WLN weighted pseudoinverse with velocity scaling."""

    solver_name = "wpinv-closed-form"

    def __init__(
        self,
        model: RobotModel,
        limits: JointLimits,
        dt: float,
        name: str = "wpinv",
        cycle: CycleSettings | None = None,
        joint_limit_weighting: bool = True,
        constraints: list[CycleConstraint] | None = None,
    ) -> None:
        # collision rows are measured for the record but never used (use_constraint_rows=False)
        super().__init__(model, limits, dt, cycle, constraints, use_constraint_rows=False)
        self.name = name
        self.joint_limit_weighting = bool(joint_limit_weighting)
        self._prev_grad: FloatArray | None = None
        self.last_weights: FloatArray = np.ones(model.n)
        self.last_scale: float = 1.0

    def reset(self) -> None:
        super().reset()
        self._prev_grad = None
        self.last_weights = np.ones(self.model.n)
        self.last_scale = 1.0

    def settings(self) -> dict[str, Any]:
        out = super().settings()
        out["joint_limit_weighting"] = self.joint_limit_weighting
        out["scheme"] = "W = D M D, D = diag(sqrt(w)), w: Chan & Dubey 1995 WLN; velocity scaling"
        return out

    def solve_velocity(self, ctx: CycleContext) -> VelocitySolution:
        lim = self.limits
        q = ctx.kin.q
        if self.joint_limit_weighting:
            w, grad = wln_weights(q, lim.q_min, lim.q_max, self._prev_grad)
            self._prev_grad = grad
        else:
            w = np.ones(self.model.n)
        d = np.sqrt(w)
        W = d[:, None] * ctx.kin.M * d[None, :]
        J = ctx.kin.J
        dq = weighted_pinv_velocity(W, J, ctx.xdot_task)
        s = velocity_scale(dq, lim.dq_max)
        dq = s * dq
        self.last_weights = w
        self.last_scale = s
        status: Status = "relaxed" if s < 1.0 else "ok"
        residual = float(np.max(np.abs(J @ dq - ctx.xdot_task)))
        record_bounds = VelocityQP(
            H=ctx.kin.M, J=J, xdot=ctx.xdot_task, lower=ctx.bounds.lower, upper=ctx.bounds.upper
        )
        return VelocitySolution(dq, status, 1, residual, record_bounds.active_set(dq))
