"""compare metrics on synthetic logs with known answers (no simulation needed)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from birm_logs.analysis.metrics import compare_frame, cycle_series, logged_model
from planner.planners.cycle_record import RunInfo
from planner.robot.model import RobotModel, default_urdf_text

DT = 0.02
LIMITS = {
    "q_min": [-1.5, -0.5, -1.5, -2.0, -3.1],
    "q_max": [1.5, 1.3, 1.5, 2.0, 3.1],
    "dq_max": [0.2, 0.2, 0.2, 0.3, 0.6],
    "ddq_max": [0.01, 0.01, 0.01, 0.01, 0.01],
}
BOX = [[x, y, z] for x in (-1.0, 1.0) for y in (5.0, 6.0) for z in (-1.0, 1.0)]


def info(obstacles: list[dict[str, object]] | None = None) -> RunInfo:
    return RunInfo(
        planner="synthetic",
        solver="none",
        ee_frame="ee",
        dt=DT,
        limits=LIMITS,
        obstacles=obstacles or [],
        d_s=0.05,
        delta=0.5,
        scenario="synthetic",
        scenario_toml="",
        urdf=default_urdf_text(),
        software_version="test",
    )


def frame(q: np.ndarray, dq: np.ndarray, x_ref: np.ndarray | None = None) -> pd.DataFrame:
    n = q.shape[0]
    data: dict[str, object] = {"t": np.arange(n) * DT, "index": np.arange(n)}
    for i in range(5):
        data[f"q_{i}"] = q[:, i]
        data[f"dq_{i}"] = dq[:, i]
    xr = np.zeros((n, 3)) if x_ref is None else x_ref
    for i in range(3):
        data[f"x_ref_{i}"] = xr[:, i]
    pose = np.tile([0, 0, 0, 0, 0, 0, 1.0], (n, 1))
    for i in range(7):
        data[f"base_pose_{i}"] = pose[:, i]
    data["status"] = ["ok"] * n
    data["iterations"] = np.full(n, 3)
    data["solve_time"] = np.linspace(1e-4, 2e-4, n)
    data["min_clearance"] = np.full(n, np.inf)
    return pd.DataFrame(data)


def rest_q(n: int) -> np.ndarray:
    return np.tile([0.0, 0.4, 0.0, -0.3, 0.0], (n, 1))


def test_constant_velocity_kinetic_energy() -> None:
    """Joint 1 (the turret, vertical axis) spinning at constant speed: M(q) does not depend on
    q1, so K is constant and known; no acceleration, ∫K dt = K·N·Δt."""
    n, w = 200, 0.1
    q = rest_q(n)
    q[:, 0] = w * DT * np.arange(n)
    dq = np.zeros((n, 5))
    dq[:, 0] = w
    model = RobotModel()
    M = model.mass_matrix(q[0])
    k_expected = 0.5 * w * w * M[0, 0]
    m = compare_frame(frame(q, dq), info())
    assert m["cycles"] == n
    assert m["kinetic_energy_mean"] == pytest.approx(k_expected, rel=1e-12)
    assert m["kinetic_energy_max"] == pytest.approx(k_expected, rel=1e-12)
    assert m["kinetic_energy_integral"] == pytest.approx(k_expected * n * DT, rel=1e-12)
    assert m["acceleration_violations"] == 0
    # turning about the gravity axis at constant speed needs only the Coriolis-free torque 0
    # from joint 1 ... but gravity holds joints 2, 4, 5 still (q̇ = 0 there): no mechanical power
    assert m["mechanical_energy"] == pytest.approx(0.0, abs=1e-9)
    assert m["iterations_mean"] == 3 and m["iterations_max"] == 3
    assert m["solve_time_p50"] == pytest.approx(1.5e-4, rel=1e-6)


def test_lifting_a_joint_costs_its_potential_energy() -> None:
    """Prismatic joint 3 (mast, moves along −z) at constant speed: the mechanical energy equals
    |ΔPE| = g Σ m · |Δz| of the links it carries, computed by RNEA; joint 2 at 0.4 rad tilts
    the mast, so its vertical speed is v cos 0.4."""
    n, v = 101, 0.01
    q = rest_q(n)
    q[:, 2] = v * DT * np.arange(n)
    dq = np.zeros((n, 5))
    dq[:, 2] = v
    model = RobotModel()
    masses = [inertia.mass for inertia in model.model.inertias[3:]]
    m = compare_frame(frame(q, dq), info())
    # rectangle rule over the N − 1 cycles that have a forward-difference acceleration
    assert m["mechanical_energy"] == pytest.approx(
        9.81 * sum(masses) * v * math.cos(0.4) * (n - 1) * DT, rel=1e-9
    )


def test_planted_limit_violations_counted_once() -> None:
    n = 100
    q = rest_q(n)
    dq = np.zeros((n, 5))
    q[40, 1] = LIMITS["q_max"][1] + 1e-3  # one position violation, joint 2
    dq[60:, 3] = 0.5 * LIMITS["ddq_max"][3] * DT  # a step of half the limit: no violation
    dq[80:, 4] = dq[79, 4] + 2 * LIMITS["ddq_max"][4] * DT  # one acceleration violation, joint 5
    dq[90, 0] = 0.25  # one velocity violation of joint 1, which makes two acceleration jumps
    df = frame(q, dq)
    m = compare_frame(df, info())
    assert m["position_violations"] == 1 and m["position_violations_1"] == 1
    assert m["velocity_violations"] == 1 and m["velocity_violations_0"] == 1
    assert m["acceleration_violations_4"] == 1
    assert m["acceleration_violations_3"] == 0
    assert m["acceleration_violations_0"] == 2
    assert m["acceleration_violations"] == 3
    assert m["acceleration_limit_ratio_max"] == pytest.approx(0.25 / DT / 0.01)
    # at the limit (within the stated tolerance) is not a violation
    q2 = rest_q(n)
    q2[10, 1] = LIMITS["q_max"][1] * (1 + 5e-7)
    assert compare_frame(frame(q2, np.zeros((n, 5))), info())["position_violations"] == 0


def test_nan_and_gap_are_left_out_and_reported() -> None:
    n = 50
    q = rest_q(n)
    dq = np.zeros((n, 5))
    q[20, 3] = np.nan
    df = frame(q, dq).drop(index=[30, 31, 32]).reset_index(drop=True)  # a gap of 3 cycles
    m = compare_frame(df, info(), chunk_rows=7)
    assert m["cycles"] == n - 3
    assert m["nan_cycles"] == 1
    assert m["gaps"] == 1 and m["missing_cycles"] == 3
    assert m["position_violations"] == 0 and m["acceleration_violations"] == 0
    assert math.isfinite(m["kinetic_energy_mean"]) and m["kinetic_energy_max"] == 0.0
    s = cycle_series(df, info(), chunk_rows=7)
    assert np.isnan(s.kinetic_energy[20]) and np.isnan(s.tracking_error[20])
    assert np.isnan(s.tracking_error[21])  # its previous cycle is invalid
    assert np.isnan(s.tracking_error[30])  # first cycle after the gap
    assert np.isnan(s.tracking_error[0])  # no reference for t_0 in the log
    assert np.isfinite(s.tracking_error[[1, 19, 22, 29, 31]]).all()


def test_tracking_error_pairs_reference_with_the_next_measurement() -> None:
    """x_ref of cycle k is the target at t_{k+1}: the error at k+1 is zero when it is reached."""
    n = 30
    q = rest_q(n)
    dq = np.zeros((n, 5))
    model = RobotModel()
    x = model.fk(q[0])
    x_ref = np.tile(x, (n, 1))
    x_ref[10] += [0.0, 0.003, 0.004]  # cycle 10 asked for a point 5 mm away (at t_11)
    m = compare_frame(frame(q, dq, x_ref), info())
    assert m["tracking_error_max"] == pytest.approx(0.005, rel=1e-9)
    assert m["tracking_error_rms"] == pytest.approx(0.005 / math.sqrt(n - 1), rel=1e-9)
    s = cycle_series(frame(q, dq, x_ref), info())
    assert s.tracking_error.idxmax() == 11


def test_clearance_of_a_known_box_and_a_collision() -> None:
    """A box beside the robot: the clearance equals a direct capsule computation, and a box
    through the robot counts every cycle as a collision."""
    from planner.geometry.polytope import ConvexPolytope
    from planner.geometry.polytope_distance import capsule_polytope_distance

    n = 5
    q = rest_q(n)
    dq = np.zeros((n, 5))
    lm = logged_model(info([{"name": "box", "vertices": BOX}]))
    model = lm.robot
    placements = model.joint_placements(q[0])
    box = ConvexPolytope("box", np.array(BOX))
    want = min(
        capsule_polytope_distance(
            placements[s.joint_index][0] @ s.a + placements[s.joint_index][1],
            placements[s.joint_index][0] @ s.b + placements[s.joint_index][1],
            s.radius,
            box,
        ).distance
        for s in model.collision_shapes
    )
    m = compare_frame(frame(q, dq), info([{"name": "box", "vertices": BOX}]))
    assert m["min_clearance"] == pytest.approx(want, abs=1e-12) and m["collision_cycles"] == 0
    through = [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0.3, 0.9)]
    m = compare_frame(frame(q, dq), info([{"name": "post", "vertices": through}]))
    assert m["min_clearance"] < 0 and m["collision_cycles"] == n
    assert compare_frame(frame(q, dq), info())["min_clearance"] is None  # nothing to measure


def test_chunking_does_not_change_the_metrics() -> None:
    rng = np.random.default_rng(1)
    n = 300
    q = rest_q(n) + np.cumsum(rng.normal(0, 1e-3, (n, 5)), axis=0)
    dq = rng.normal(0, 0.01, (n, 5))
    df = frame(q, dq, rng.normal(0, 1, (n, 3)))
    inf = info([{"name": "box", "vertices": BOX}])
    a = compare_frame(df, inf, chunk_rows=1000)
    for rows in (1, 7, 64):
        b = compare_frame(df, inf, chunk_rows=rows)
        for k, v in a.items():
            if isinstance(v, float):
                assert b[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k
            else:
                assert b[k] == v, k
