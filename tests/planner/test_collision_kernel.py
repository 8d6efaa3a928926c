"""The compiled collision path (planner/safety/collision_kernel.py) against the numpy path it
replaces
in the cycle: joint frames against pinocchio, and every distance, normal, witness point, row and
bound of `CollisionAvoidance` on random configurations and moving platforms, on both bridges."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from planner.robot.frames import pose_from_xy_yaw
from planner.robot.model import RobotModel
from planner.safety.collision import CollisionAvoidance
from planner.safety.collision_kernel import chain_frames
from planner.world.scenario import load_scenario


def test_chain_frames_equal_pinocchio() -> None:
    model = RobotModel()
    chain = model.serial_chain()
    assert chain is not None
    rng = np.random.default_rng(0)
    for _ in range(1000):
        q = rng.uniform(-3.0, 3.0, model.n)
        pin.forwardKinematics(model.model, model.data, q)
        R, p = chain_frames(
            q, chain.parent, chain.place_R, chain.place_p, chain.axis, chain.prismatic
        )
        for k in range(model.n):
            np.testing.assert_allclose(R[k], model.data.oMi[k + 1].rotation, atol=1e-14)
            np.testing.assert_allclose(p[k], model.data.oMi[k + 1].translation, atol=1e-13)


def _pair(name: str) -> tuple[RobotModel, CollisionAvoidance, CollisionAvoidance]:
    sc = load_scenario(name)
    model = sc.model()
    return (
        model,
        CollisionAvoidance.from_scenario(sc, model),
        CollisionAvoidance.from_scenario(sc, model),
    )


@pytest.mark.parametrize("scenario", ["bridge-i", "bridge-ii"])
def test_compiled_rows_equal_the_numpy_rows(scenario: str) -> None:
    model, fast, ref = _pair(scenario)
    lim = model.limits(np.ones(model.n))
    rng = np.random.default_rng(3)
    compared = fell_back = fed = 0
    for it in range(3000):
        if it % 40 == 0:  # a new run: no previous pose, then a platform drifting and turning
            fast.reset()
            ref.reset()
            v = rng.uniform(-0.01, 0.01, 3)
        k = it % 40
        pose = pose_from_xy_yaw(v[0] * k, v[1] * k, v[2] * k)
        if it % 40 == 20:
            pose = pose_from_xy_yaw(5.0, 0.0, 0.0)  # a jump: no obstacle velocity
        q = rng.uniform(lim.q_min, lim.q_max)
        model.kinematics(q)
        got = fast._compiled_rows(model, q, pose)
        want = ref._numpy_rows(model, pose)
        if got is None:  # a pair that meets a prism or leaves its x-range: the numpy path
            fell_back += 1
            fast._prev_pose = pose.copy()
            continue
        compared += 1
        fed += int(k > 0 and it % 40 != 20 and it % 40 != 21)
        np.testing.assert_allclose(got.distances, want.distances, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.G, want.G, rtol=0, atol=1e-10)
        np.testing.assert_allclose(got.h, want.h, rtol=0, atol=1e-12)
        assert got.points == want.points and got.obstacles == want.obstacles
        assert got.min_clearance == pytest.approx(want.min_clearance, abs=1e-12)
        assert fast.last is not None and ref.last is not None
        for attr in ("normal", "robot_point", "obstacle_point"):
            np.testing.assert_allclose(
                getattr(fast.last, attr), getattr(ref.last, attr), rtol=0, atol=1e-10
            )
    assert compared > 500 and fell_back > 0 and fed > 300


def test_rows_fall_back_to_the_numpy_path_when_a_capsule_meets_a_member() -> None:
    sc = load_scenario("bridge-i")
    model = sc.model()
    ca = CollisionAvoidance.from_scenario(sc, model)
    ref = CollisionAvoidance.from_scenario(sc, model)  # (construction evaluates the model at q0)
    lim = model.limits(np.ones(model.n))
    rng = np.random.default_rng(11)
    for _ in range(2000):
        q = rng.uniform(lim.q_min, lim.q_max)
        kin = model.kinematics(q)
        pose = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        if ca._compiled_rows(model, q, pose) is None:
            rows = ca.rows(model, kin, pose)  # the public entry answers through the numpy path
            want = ref._numpy_rows(model, pose)
            np.testing.assert_allclose(rows.distances, want.distances, rtol=0, atol=0)
            if rows.min_clearance < 0.0:
                return  # a penetrating configuration: its depth came from the numpy path
    pytest.fail("no penetrating configuration among 2000 random ones")
