"""Joint position, velocity and acceleration limits merged into velocity bounds
Ω⁻ ≤ q̇_{k+1} ≤ Ω⁺, eq. (11)–(12)/(24) of the paper, plus the rule for cycles
where the three cannot all hold.

Per joint, from the measured q_k, q̇_k and the control period Δt:

    acceleration (11c):  q̇_k − q̈_max Δt   ≤ q̇ ≤ q̇_k + q̈_max Δt
    velocity     (11b):  −q̇_max            ≤ q̇ ≤ q̇_max
    position     (11a):  (q_min − q_k)/Δt  ≤ q̇ ≤ (q_max − q_k)/Δt

The paper's position term lets a joint arrive at its limit at a speed it can
no longer shed with the acceleration limit, so the next cycle's bounds cross.
With `braking=True` (the default; the paper's exact form is `braking=False`)
the position term is tightened to the speed from which the joint can still
stop inside its range: v (Δt + t_m) + v²/(2 q̈_max) ≤ q_max − q_k, i.e.
v ≤ q̈_max (−T + √(T² + 2 (q_max − q_k)/q̈_max)) with T = Δt + t_m, which implies
(11a). t_m (`margin_s`) is a lead time for the servo's lag; the distance the
lagging joint still travels at its measured speed, |q̇_k| t_m, is taken off
the remaining range first (without it joint 5 overshot its limit by up to
5e-7 rad in the closed loop).

When the bounds still cross for a joint (a joint already past its limit, a
measured velocity outside the acceleration band after a disturbance), the
documented rule is, in order of priority:
1. the actuator's velocity limit is never exceeded;
2. the position limit (braking or returning) wins over the acceleration limit;
3. the joint is pinned to the point of the velocity/position interval closest
   to the acceleration band (the hardest deceleration toward it).
Such a joint is reported in `relaxed_joints` and the cycle is flagged `relaxed`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.model import JointLimits

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class VelocityBounds:
    lower: FloatArray
    upper: FloatArray
    relaxed_joints: BoolArray
    """Joints whose three limits could not all hold; their bounds are pinned by the rule above."""
    safe_lower: FloatArray
    safe_upper: FloatArray
    """The velocity ∩ position interval alone (acceleration dropped): what a cycle falls back
    to when the collision rows cannot be met within the acceleration band."""

    @property
    def relaxed(self) -> bool:
        return bool(self.relaxed_joints.any())


def position_speed_limit(
    distance: FloatArray, ddq_max: FloatArray, dt: float, margin_s: float = 0.0
) -> FloatArray:
    """Largest speed v toward a limit `distance` away (≥ 0) that can still stop before it:
    v (Δt + t_m) + v²/(2 q̈_max) ≤ distance, where t_m (s) covers the servo's lag behind
    the command (a lagging joint keeps moving at its old speed for about its time constant)."""
    d = np.maximum(distance, 0.0)
    lead = dt + margin_s
    return ddq_max * (np.sqrt(lead * lead + 2.0 * d / ddq_max) - lead)


def velocity_bounds(
    q: FloatArray,
    dq: FloatArray,
    limits: JointLimits,
    dt: float,
    braking: bool = True,
    margin_s: float = 0.0,
) -> VelocityBounds:
    """Ω⁻, Ω⁺ for the next command from the measured state (eq. 12/24)."""
    acc_lo = dq - limits.ddq_max * dt
    acc_hi = dq + limits.ddq_max * dt
    to_upper = limits.q_max - q
    to_lower = q - limits.q_min
    if braking:
        # a lagging servo keeps moving at its measured speed for about the lead time after the
        # command changes: that travel is spent before braking starts
        to_upper = to_upper - np.maximum(dq, 0.0) * margin_s
        to_lower = to_lower - np.maximum(-dq, 0.0) * margin_s
        pos_hi = np.where(
            to_upper >= 0.0,
            position_speed_limit(to_upper, limits.ddq_max, dt, margin_s),
            to_upper / dt,
        )
        pos_lo = np.where(
            to_lower >= 0.0,
            -position_speed_limit(to_lower, limits.ddq_max, dt, margin_s),
            -to_lower / dt,
        )
    else:
        pos_hi = to_upper / dt
        pos_lo = -to_lower / dt
    # velocity ∩ position, velocity winning when they cross (rule 1)
    pv_lo = np.clip(pos_lo, -limits.dq_max, limits.dq_max)
    pv_hi = np.clip(pos_hi, -limits.dq_max, limits.dq_max)
    pv_lo = np.minimum(pv_lo, pv_hi)
    lower = np.maximum(pv_lo, acc_lo)
    upper = np.minimum(pv_hi, acc_hi)
    crossed = lower > upper
    if crossed.any():
        # rules 2–3: stay in the velocity/position interval, nearest the acceleration band
        pinned = np.where(acc_hi < pv_lo, pv_lo, pv_hi)
        lower = np.where(crossed, pinned, lower)
        upper = np.where(crossed, pinned, upper)
    return VelocityBounds(lower, upper, crossed, pv_lo, pv_hi)
