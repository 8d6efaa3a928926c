"""Joint position, velocity and acceleration limits merged into velocity bounds
Ω⁻ ≤ q̇_{k+1} ≤ Ω⁺, eq. (11)–(12)/(24) of the paper, plus the rule for cycles
where the three cannot all hold.

Per joint, from the measured q_k, q̇_k and the control period Δt:

    acceleration (11c):  q̇_a − q̈_max Δt   ≤ q̇ ≤ q̇_a + q̈_max Δt
    velocity     (11b):  −q̇_max            ≤ q̇ ≤ q̇_max
    position     (11a):  (q_min − q_k)/Δt  ≤ q̇ ≤ (q_max − q_k)/Δt

The acceleration band's anchor q̇_a is the measured q̇_k in the paper's form
(the `accel_band = "measured"` setting). A position servo makes the measured velocity lag the
command (first order, τ = 30 ms against Δt = 20 ms in the scenarios): a band
centred on the lagging measurement lets the command ramp by only about
a·Δt/(Δt+τ) ≈ 0.4 a per cycle, so the arm never uses its limit. With
`accel_band = "command"` the band is centred on the previous command q̇_{k} sent to
the servos instead: the command then ramps at a, and for any servo whose
velocity response to a command step is monotone (a first-order lag, the
simulator's model) the measured velocity is a weighted mean of past commands
with non-negative weights summing to one, so its change per period is at most
the commands' — the measured acceleration stays within a as well. The braking
position term below always uses the measured state (where the joint is).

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

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.jit import njit
from planner.robot.model import JointLimits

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
        return any(self.relaxed_joints.tolist())  # ndarray.any's truth, without its ~1 µs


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
    band_anchor: FloatArray | None = None,
) -> VelocityBounds:
    """Ω⁻, Ω⁺ for the next command from the measured state (eq. 12/24).

    `band_anchor` is the velocity the acceleration band is centred on (the previous command,
    see the module docstring); None centres it on the measured `dq` (the paper's form)."""
    dq_arr = np.asarray(dq, dtype=float)
    lower, upper, crossed, pv_lo, pv_hi = _bounds(
        np.asarray(q, dtype=float),
        dq_arr,
        dq_arr if band_anchor is None else np.asarray(band_anchor, dtype=float),
        limits.q_min,
        limits.q_max,
        limits.dq_max,
        limits.ddq_max,
        float(dt),
        bool(braking),
        float(margin_s),
    )
    return VelocityBounds(lower, upper, crossed, pv_lo, pv_hi)


@njit
def _bounds(
    q: FloatArray,
    dq: FloatArray,
    anchor: FloatArray,
    q_min: FloatArray,
    q_max: FloatArray,
    dq_max: FloatArray,
    ddq_max: FloatArray,
    dt: float,
    braking: bool,
    margin_s: float,
) -> tuple[FloatArray, FloatArray, BoolArray, FloatArray, FloatArray]:
    """Joint by joint, the rules of the module docstring (compiled: planner/jit.py)."""
    n = q.shape[0]
    lower = np.empty(n)
    upper = np.empty(n)
    crossed = np.zeros(n, dtype=np.bool_)
    pv_lo = np.empty(n)
    pv_hi = np.empty(n)
    _bounds_into(
        q, dq, anchor, q_min, q_max, dq_max, ddq_max, dt, braking, margin_s,
        lower, upper, crossed, pv_lo, pv_hi,
    )  # fmt: skip
    return lower, upper, crossed, pv_lo, pv_hi


@njit
def _bounds_into(
    q: FloatArray,
    dq: FloatArray,
    anchor: FloatArray,
    q_min: FloatArray,
    q_max: FloatArray,
    dq_max: FloatArray,
    ddq_max: FloatArray,
    dt: float,
    braking: bool,
    margin_s: float,
    lower: FloatArray,
    upper: FloatArray,
    crossed: BoolArray,
    pv_lo: FloatArray,
    pv_hi: FloatArray,
) -> None:
    """`_bounds` into lower, upper, crossed, pv_lo, pv_hi (n,), allocating nothing (the
    per-cycle kernels' scratch)."""
    n = q.shape[0]
    lead = dt + margin_s
    for i in range(n):
        a = ddq_max[i]
        acc_lo = anchor[i] - a * dt
        acc_hi = anchor[i] + a * dt
        to_upper = q_max[i] - q[i]
        to_lower = q[i] - q_min[i]
        if braking:
            # a lagging servo keeps moving at its measured speed for about the lead time after
            # the command changes: that travel is spent before braking starts
            to_upper -= max(dq[i], 0.0) * margin_s
            to_lower -= max(-dq[i], 0.0) * margin_s
            if to_upper >= 0.0:
                pos_hi = a * (math.sqrt(lead * lead + 2.0 * to_upper / a) - lead)
            else:
                pos_hi = to_upper / dt
            if to_lower >= 0.0:
                pos_lo = -(a * (math.sqrt(lead * lead + 2.0 * to_lower / a) - lead))
            else:
                pos_lo = -to_lower / dt
        else:
            pos_hi = to_upper / dt
            pos_lo = -to_lower / dt
        # velocity ∩ position, velocity winning when they cross (rule 1)
        v = dq_max[i]
        lo = min(max(pos_lo, -v), v)
        hi = min(max(pos_hi, -v), v)
        lo = min(lo, hi)
        pv_lo[i] = lo
        pv_hi[i] = hi
        lower[i] = max(lo, acc_lo)
        upper[i] = min(hi, acc_hi)
        if lower[i] > upper[i]:
            # rules 2–3: stay in the velocity/position interval, nearest the acceleration band
            pinned = lo if acc_hi < lo else hi
            lower[i] = pinned
            upper[i] = pinned
            crossed[i] = True
        else:
            crossed[i] = False
