"""Ω± of eq. (11)–(12)/(24) and the rule for crossed bounds."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.robot.model import JointLimits
from planner.robot.velocity_bounds import position_speed_limit, velocity_bounds

LIM = JointLimits(
    q_min=np.full(5, -1.0), q_max=np.full(5, 1.0), dq_max=np.full(5, 0.5), ddq_max=np.full(5, 0.1)
)
DT = 0.02


def test_paper_form_is_the_max_and_min_of_the_three_terms() -> None:
    q = np.array([0.0, 0.99, -0.99, 0.5, 0.0])
    dq = np.array([0.0, 0.3, -0.3, 0.49, -0.49])
    b = velocity_bounds(q, dq, LIM, DT, braking=False)
    lo = np.maximum.reduce([dq - 0.1 * DT, (LIM.q_min - q) / DT, -LIM.dq_max])
    hi = np.minimum.reduce([dq + 0.1 * DT, (LIM.q_max - q) / DT, LIM.dq_max])
    ok = lo <= hi
    assert np.allclose(b.lower[ok], lo[ok]) and np.allclose(b.upper[ok], hi[ok])
    assert not b.relaxed_joints[ok].any()


def test_braking_term_lets_the_joint_stop_inside_its_range() -> None:
    # from the braking speed, decelerating at ddq_max stops within the remaining distance
    for distance in [1e-4, 0.01, 0.3, 1.9]:
        v = float(position_speed_limit(np.array([distance]), np.array([0.1]), DT)[0])
        assert v * DT + v * v / (2 * 0.1) <= distance + 1e-12
        assert v <= distance / DT + 1e-12  # implies the paper's (11a)


def test_crossed_bounds_pin_to_position_interval_and_flag() -> None:
    # joint 0 moving fast toward its upper limit, too close to brake within the acceleration limit
    q = np.array([0.999, 0, 0, 0, 0.0])
    dq = np.array([0.4, 0, 0, 0, 0.0])
    b = velocity_bounds(q, dq, LIM, DT)
    assert b.relaxed_joints[0] and not b.relaxed_joints[1:].any()
    assert b.lower[0] == b.upper[0]
    assert b.upper[0] <= b.safe_upper[0] + 1e-15  # position wins over acceleration
    assert b.upper[0] < dq[0] - LIM.ddq_max[0] * DT  # and it decelerates harder than the limit


def test_joint_past_its_limit_is_driven_back_within_velocity_limit() -> None:
    q = np.array([1.5, -1.5, 0, 0, 0.0])
    b = velocity_bounds(q, np.zeros(5), LIM, DT)
    assert b.upper[0] < 0 and b.lower[1] > 0
    assert np.all(np.abs(b.lower) <= LIM.dq_max) and np.all(np.abs(b.upper) <= LIM.dq_max)


@settings(max_examples=300, deadline=None)
@given(
    q=st.lists(st.floats(-3, 3), min_size=5, max_size=5),
    dq=st.lists(st.floats(-2, 2), min_size=5, max_size=5),
    braking=st.booleans(),
)
def test_bounds_are_ordered_finite_and_within_velocity_limits(
    q: list[float], dq: list[float], braking: bool
) -> None:
    b = velocity_bounds(np.array(q), np.array(dq), LIM, DT, braking=braking)
    assert np.all(np.isfinite(b.lower)) and np.all(np.isfinite(b.upper))
    assert np.all(b.lower <= b.upper)
    assert np.all(b.upper <= LIM.dq_max) and np.all(b.lower >= -LIM.dq_max)
    assert np.all(b.safe_lower <= b.lower + 1e-15) and np.all(b.upper <= b.safe_upper + 1e-15)
    inside = ~b.relaxed_joints
    assert np.all(b.upper[inside] <= np.array(dq)[inside] + LIM.ddq_max[inside] * DT + 1e-15)
    assert np.all(b.lower[inside] >= np.array(dq)[inside] - LIM.ddq_max[inside] * DT - 1e-15)


def _bounds_numpy(q, dq, lim, dt, braking, margin_s):  # type: ignore[no-untyped-def]
    """The module docstring's rules written with numpy (the oracle of the compiled version)."""
    acc_lo, acc_hi = dq - lim.ddq_max * dt, dq + lim.ddq_max * dt
    to_upper, to_lower = lim.q_max - q, q - lim.q_min
    if braking:
        to_upper = to_upper - np.maximum(dq, 0.0) * margin_s
        to_lower = to_lower - np.maximum(-dq, 0.0) * margin_s
        pos_hi = np.where(
            to_upper >= 0,
            position_speed_limit(to_upper, lim.ddq_max, dt, margin_s),
            to_upper / dt,
        )
        pos_lo = np.where(
            to_lower >= 0,
            -position_speed_limit(to_lower, lim.ddq_max, dt, margin_s),
            -to_lower / dt,
        )
    else:
        pos_hi, pos_lo = to_upper / dt, -to_lower / dt
    pv_lo = np.clip(pos_lo, -lim.dq_max, lim.dq_max)
    pv_hi = np.clip(pos_hi, -lim.dq_max, lim.dq_max)
    pv_lo = np.minimum(pv_lo, pv_hi)
    lower, upper = np.maximum(pv_lo, acc_lo), np.minimum(pv_hi, acc_hi)
    crossed = lower > upper
    pinned = np.where(acc_hi < pv_lo, pv_lo, pv_hi)
    return (
        np.where(crossed, pinned, lower),
        np.where(crossed, pinned, upper),
        crossed,
        pv_lo,
        pv_hi,
    )


def test_compiled_bounds_equal_the_numpy_formulas() -> None:
    rng = np.random.default_rng(7)
    crossed_seen = 0
    for k in range(5000):
        # positions inside, at and beyond the limits; velocities inside and outside dq_max
        q = rng.uniform(-1.3, 1.3, 5)
        dq = rng.uniform(-0.8, 0.8, 5)
        braking = bool(k % 2)
        margin = float(rng.choice([0.0, 0.06]))
        got = velocity_bounds(q, dq, LIM, DT, braking, margin)
        want = _bounds_numpy(q, dq, LIM, DT, braking, margin)
        for g, w in zip(
            (got.lower, got.upper, got.relaxed_joints, got.safe_lower, got.safe_upper),
            want,
            strict=True,
        ):
            np.testing.assert_allclose(g, w, rtol=1e-14, atol=1e-15)
        crossed_seen += int(got.relaxed_joints.sum())
    assert crossed_seen > 1000  # the crossed-bounds rule was exercised, not only the easy case
