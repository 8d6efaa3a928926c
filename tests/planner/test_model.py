"""The URDF's kinematics against the PoE product of Table I; J against finite
differences; M against the kinetic energy of the links; torques against M."""

from __future__ import annotations

import numpy as np
import pytest

from planner.errors import ModelError
from planner.robot.model import RobotModel
from planner.robot.poe import poe_fk, poe_position_jacobian


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


def _random_q(rng: np.random.Generator) -> np.ndarray:
    q = rng.uniform(-np.pi, np.pi, 5)
    q[2] = rng.uniform(-1.5, 1.5)  # prismatic (m)
    return q


def test_fk_and_jacobian_equal_poe_at_1000_configurations(model: RobotModel) -> None:
    rng = np.random.default_rng(1)
    worst_x = worst_j = 0.0
    for _ in range(1000):
        q = _random_q(rng)
        kin = model.kinematics(q)
        worst_x = max(worst_x, float(np.abs(kin.x - poe_fk(q)).max()))
        worst_j = max(worst_j, float(np.abs(kin.J - poe_position_jacobian(q)).max()))
    assert worst_x <= 1e-10
    assert worst_j <= 1e-10


def test_jacobian_matches_finite_differences(model: RobotModel) -> None:
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(200):
        q = _random_q(rng)
        J = model.jacobian(q)
        fd = np.column_stack(
            [(model.fk(q + h * e) - model.fk(q - h * e)) / (2 * h) for e in np.eye(5)]
        )
        assert np.abs(J - fd).max() < 1e-7


def test_home_configuration_is_table_one(model: RobotModel) -> None:
    # joint 5's axis point plus the documented 0.3 m platform offset
    assert np.allclose(
        model.fk(np.zeros(5)), [0.0, 2.4585 + 0.173 - 4.52885, 0.614 - 4.03 + 0.327 + 0.3]
    )
    assert model.joint_types == ["revolute", "revolute", "prismatic", "revolute", "revolute"]


def test_mass_matrix_symmetric_positive_definite_and_gives_kinetic_energy(
    model: RobotModel,
) -> None:
    rng = np.random.default_rng(3)
    for _ in range(100):
        q, dq = _random_q(rng), rng.normal(size=5)
        M = model.mass_matrix(q)
        assert np.allclose(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        assert model.kinetic_energy(q, dq) == pytest.approx(0.5 * dq @ M @ dq)


def test_inverse_dynamics_is_mass_matrix_times_acceleration_plus_bias(model: RobotModel) -> None:
    rng = np.random.default_rng(4)
    q, dq, ddq = _random_q(rng), rng.normal(size=5), rng.normal(size=5)
    bias = model.inverse_dynamics(q, dq, np.zeros(5))
    tau = model.inverse_dynamics(q, dq, ddq)
    assert np.allclose(tau - bias, model.mass_matrix(q) @ ddq)


def test_kinetic_energy_uses_table_two_masses(model: RobotModel) -> None:
    # prismatic joint 3 alone moves links 3, 4, 5 in pure translation: K = ½ (m3+m4+m5) v²
    q = np.zeros(5)
    dq = np.array([0.0, 0.0, 1.0, 0.0, 0.0])
    assert model.kinetic_energy(q, dq) == pytest.approx(0.5 * (23.62 + 6.28 + 0.75))


def test_point_jacobian_matches_finite_differences(model: RobotModel) -> None:
    rng = np.random.default_rng(5)
    q = _random_q(rng)
    local = np.array([0.1, -0.4, 0.2])
    h = 1e-6
    for j in range(5):
        model.kinematics(q)
        R, p = model.current_joint_placement(j)
        point = R @ local + p
        Jp = model.point_jacobian_current(j, point)
        cols = []
        for e in np.eye(5):
            pl = model.joint_placements(q + h * e)[j]
            mi = model.joint_placements(q - h * e)[j]
            cols.append((pl[0] @ local + pl[1] - (mi[0] @ local + mi[1])) / (2 * h))
        assert np.abs(Jp - np.column_stack(cols)).max() < 1e-7


def test_collision_shapes_come_from_the_urdf(model: RobotModel) -> None:
    names = [s.name for s in model.collision_shapes]
    assert names == ["turret", "mast", "boom", "platform"]
    boom = model.collision_shapes[2]
    assert np.allclose(boom.a, [0, 0, 0], atol=1e-6)
    assert np.allclose(boom.b, [0, -4.52885, 0.327], atol=1e-6)


@pytest.mark.parametrize(
    ("text", "message"),
    [("<robot", "cannot parse URDF"), ('<robot name="r"><link name="a"/></robot>', "no frame")],
)
def test_bad_urdf_raises_model_error(text: str, message: str) -> None:
    with pytest.raises(ModelError, match=message):
        RobotModel(text)


def test_wrong_shape_q_raises(model: RobotModel) -> None:
    with pytest.raises(ModelError):
        model.fk(np.zeros(4))
