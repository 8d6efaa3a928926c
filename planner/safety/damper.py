"""The acceleration-aware approach-speed profile of the velocity damper (17).

The classic damper lets a pair's gap g = d − d_s close at s(g) = δ g. Followed along its
boundary that profile asks the arm to slow its approach at ṡ = δ ġ = −δ² g: at the damper's
gain δ = 0.2 /s and g = 0.5 m that is 0.02 m/s² of normal acceleration, more than the BIRM can
give with the literal 0.25 deg/s² joint limit (a_n = Σ_i |nᵀJ_p,i| q̈_max,i ≈ 0.02 m/s² for the
boom, far less for the shapes near the base). The QP then has no point inside the acceleration
band and the planner's second fallback drops the acceleration limit (planner/planners/ke.py).

With an acceleration budget `a` (m/s²) for the arm's braking of the approach, the profile here is

    s(g) = δ g                          for g ≤ g₁ = a / δ²
    s(g) = √(2 a g − a² / δ²)           for g > g₁           (a braking curve, C¹ at g₁)

Along s(g) the approach slows at s·s′ = δ² g ≤ a (linear part) and exactly a (braking part).
s(g) ≤ δ g for every g ((δ g − a/δ)² ≥ 0), so every guarantee of the classic damper (the gap
decays no faster than e^{−δ t}) still holds; below d_s (g < 0) the profile is the classic δ g.

The budget is a share of the row's own achievable normal acceleration, a = κ a_n (κ =
`braking_share`): the rest, (1 − κ) a_n, is left for the obstacle's own acceleration in the base
frame (platform drift, fed forward as nᵀv_obs) and for the other rows and the task. A row the arm
can barely move along (κ a_n < `min_accel`: the shapes turned only by joint 1 about their own
normal) keeps the classic profile — a tighter row would be no easier to meet.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

DEFAULT_BRAKING_SHARE = 0.1
"""κ: the share of a row's achievable normal acceleration given to braking the approach.
Measured on the 7 rows-on sweep runs that broke the acceleration limit (tests/safety/SWEEP.md):
κ = 0.5, 0.25 barely change them (the braking part then starts at g₁ = κ a_n/δ² ≈ 0.1–0.3 m,
inside the region where the classic profile binds anyway); κ = 0.1 cuts their violating cycles
from 706 to 238 and their below-floor cycles from 65 to 0; κ = 0.05 made one of them collide."""
DEFAULT_MIN_ACCEL = 1e-3
"""m/s²: rows with κ a_n below this keep the classic damper δ (d − d_s)."""


def normal_acceleration(G: FloatArray, ddq_max: FloatArray) -> FloatArray:
    """a_n = Σ_i |G_i| q̈_max,i for rows G (…, n): the fastest the row's G q̇ can change (m/s²)."""
    return np.asarray(np.abs(G) @ np.asarray(ddq_max, dtype=float))


def approach_speed_limit(
    gap: FloatArray,
    delta: float,
    accel: FloatArray,
    min_accel: float = DEFAULT_MIN_ACCEL,
) -> FloatArray:
    """s(g) of the module docstring, elementwise; `accel` is the braking budget a (m/s²)."""
    g = np.asarray(gap, dtype=float)
    a = np.broadcast_to(np.asarray(accel, dtype=float), g.shape)
    classic = delta * g
    braking = np.sqrt(np.maximum(2.0 * a * g - a * a / (delta * delta), 0.0))
    use = (a >= min_accel) & (g * delta * delta > a)
    return np.where(use, braking, classic)
