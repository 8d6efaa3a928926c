"""The acceleration-aware approach-speed profile of the velocity damper (17).

`approach_speed_limit(gap, δ, a)` is s(g): δ g for g ≤ a/δ², √(2 a g − a²/δ²) beyond (a braking
curve, C¹ at the joint), never above δ g, so the classic damper's guarantee (the gap decays no
faster than e^{−δ t}) still holds; below d_s (g < 0) it is δ g. The budget is a = κ a_n with
a_n = Σ_i |G_i| q̈_max,i (`normal_acceleration`, m/s²) and κ = `braking_share`; rows with
κ a_n < `min_accel` keep δ g. Why and how it was chosen: docs/safety.md, tests/safety/SWEEP.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

DEFAULT_BRAKING_SHARE = 0.1
"""κ: the share of a row's achievable normal acceleration given to braking the approach (chosen
by the safety sweep, tests/safety/SWEEP.md)."""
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
