"""The acceleration-aware approach-speed profile of planner.safety.damper."""

from __future__ import annotations

import numpy as np

from planner.safety.damper import approach_speed_limit, normal_acceleration


def test_profile_is_classic_near_and_below_d_s_and_never_above_it() -> None:
    delta, a = 0.2, 0.002
    g = np.linspace(-0.05, 1.0, 2001)
    s = approach_speed_limit(g, delta, np.full_like(g, a))
    g1 = a / delta**2
    near = g <= g1
    assert np.allclose(s[near], delta * g[near])
    assert np.all(s <= delta * g + 1e-15)
    # C¹ at g₁ and the braking part needs exactly `a`: s·ds/dg = a
    far = g > g1 + 1e-3
    ds = np.gradient(s, g)
    assert np.allclose((s * ds)[far][1:-1], a, rtol=1e-2)


def test_rows_the_arm_can_barely_move_keep_the_classic_damper() -> None:
    g = np.array([0.3, 0.6])
    s = approach_speed_limit(g, 0.2, np.array([1e-4, 1e-4]))
    assert np.allclose(s, 0.2 * g)


def test_normal_acceleration_sums_the_joint_contributions() -> None:
    G = np.array([[1.0, -2.0, 0.0], [0.0, 0.0, 0.0]])
    assert np.allclose(normal_acceleration(G, np.array([0.1, 0.2, 0.3])), [0.5, 0.0])
