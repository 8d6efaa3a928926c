"""`ke-plan` on a moving platform: the platform's rate from two poses, the pose it predicts, the
path layer planning in the predicted base frame, and the cycle layer's platform feedforward
(without it the arm lags a moving platform by |ṗ|/k_p)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.path_plan import PathPlanner
from planner.planners.registry import make_planner
from planner.robot.frames import pose_from_xy_yaw, pose_rotation_translation
from planner.robot.platform_motion import pose_rate, predicted_pose
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario
from tests.planner.test_ke_plan import _short_scenario

SPEED_MPS = 0.005
YAW_RATE = 2.0e-4


@pytest.fixture(scope="module")
def short() -> Scenario:
    return _short_scenario()


def _moving(t: float) -> np.ndarray:
    """The platform at constant speed sideways and a slow constant turn (the rate is constant
    from t = 0)."""
    return pose_from_xy_yaw(0.3 * SPEED_MPS * t, SPEED_MPS * t, YAW_RATE * t)


RAMP_S = 4.0


def _ramped(t: float) -> np.ndarray:
    """The same motion reached smoothly: the speed ramps up over RAMP_S (as a drift does)."""
    if t >= RAMP_S:
        return _moving(t - 0.5 * RAMP_S)
    s = t * t / (2.0 * RAMP_S)  # ∫ of a linear speed ramp
    return _moving(s)


def test_rate_and_prediction_invert_each_other() -> None:
    start = pose_from_xy_yaw(0.2, -0.1, 0.3)
    rate = np.array([0.004, -0.002, 0.001, 0.0, 0.0, 0.003])
    later = predicted_pose(start, rate, 2.0)
    np.testing.assert_allclose(pose_rate(start, later, 2.0), rate, rtol=1e-5, atol=1e-12)
    # a turn about z: the yaw grows by ω τ
    R0, _ = pose_rotation_translation(start)
    R1, p1 = pose_rotation_translation(later)
    yaw = np.arctan2((R1 @ R0.T)[1, 0], (R1 @ R0.T)[0, 0])
    assert yaw == pytest.approx(0.006, rel=1e-9)
    np.testing.assert_allclose(p1, start[:3] + 2.0 * rate[:3])


def test_the_path_layer_plans_in_the_predicted_base_frame(short: Scenario) -> None:
    planner = PathPlanner.from_scenario(short)
    rate = pose_rate(_moving(0.0), _moving(1.0), 1.0)
    prediction_s = 10.0
    plan = planner.plan(0.0, short.q0, np.zeros(5), _moving(0.0), None, 30, rate, prediction_s)
    # the arm starts at rest under a platform already moving: the first nodes take that up
    assert plan.task_error_max_m < 1e-3
    model = short.model()
    for j in range(3, plan.q.shape[0]):
        t = j * plan.h
        pose = plan.pose_at(t)
        np.testing.assert_allclose(pose, _moving(min(t, prediction_s)), atol=1e-9)
        R, p = pose_rotation_translation(pose)
        x_ref, _ = short.path.sample(t)
        x = model.fk(plan.q[j])
        assert np.linalg.norm(x - R.T @ (x_ref - p)) < 5e-4
        # not the frame of a platform that stays where it was (≥ 1 cm away from node 3 on)
        assert np.linalg.norm(x - (x_ref - _moving(0.0)[:3])) > 0.01


def _run(short: Scenario, feedforward: bool) -> list[CycleRecord]:
    planner = make_planner("ke-plan", short, replan="off", platform_feedforward=feedforward)
    sink = ListSink()
    simulate(short, planner, sink, cycles=500, base_poses=lambda _k, t: _ramped(t))
    return sink.records


def test_the_cycle_layer_follows_a_moving_platform_with_its_feedforward(short: Scenario) -> None:
    errors = {}
    for feedforward in (True, False):
        records = _run(short, feedforward)
        assert {r.status for r in records} == {"ok"}
        settled = [(a, b) for a, b in itertools.pairwise(records) if a.t > 6.0]
        errors[feedforward] = max(np.linalg.norm(b.x - a.x_ref) for a, b in settled)
    kp = short.controller.kp
    # without it: the lag |ṗ|/k_p (≈ 2.6 mm here); with it, a small fraction of that
    assert errors[False] > 0.8 * SPEED_MPS / kp
    assert errors[True] < 0.1 * errors[False]
