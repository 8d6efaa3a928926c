"""The compiled residuals and multiplier mapping (planner/qp/solvers/residuals.py) against the
VelocityQP methods and the numpy formula they replace."""

from __future__ import annotations

import numpy as np

from planner.qp.problem import VelocityQP
from planner.qp.solvers.residuals import (
    ACTIVE_TOL,
    mu_from_signed,
    point_residuals,
    point_residuals_into,
    qp_data_finite,
)


def _random_qp(rng: np.random.Generator, m: int, p: int) -> VelocityQP:
    n = 5
    L = rng.normal(size=(n, n))
    lower = rng.uniform(-1.0, 0.0, n)
    return VelocityQP(
        H=L @ L.T + np.eye(n),
        J=rng.normal(size=(m, n)),
        xdot=rng.normal(size=m),
        lower=lower,
        upper=lower + rng.uniform(0.0, 1.0, n),
        A=rng.normal(size=(p, n)),
        b=rng.normal(size=p),
    )


def test_point_residuals_equal_the_qp_methods() -> None:
    rng = np.random.default_rng(5)
    active_seen = 0
    for k in range(2000):
        qp = _random_qp(rng, m=(0, 3)[k % 2], p=int(rng.integers(0, 20)))
        x = rng.uniform(-1.2, 1.2, qp.n)
        if k % 3 == 0:  # put some coordinates exactly on a bound, some rows exactly tight
            x[:2] = qp.lower[:2]
        eq, bnd, ineq, active = point_residuals(
            x, qp.lower, qp.upper, qp.J, qp.xdot, qp.A, qp.b, ACTIVE_TOL
        )
        assert eq == qp.equality_residual(x) or abs(eq - qp.equality_residual(x)) < 1e-14
        assert bnd == qp.bound_violation(x)
        assert abs(ineq - qp.inequality_violation(x)) < 1e-14
        assert active.tolist() == qp.active_set(x, ACTIVE_TOL)
        active_seen += len(active)
    assert active_seen > 1000


def test_point_residuals_into_writes_what_point_residuals_returns() -> None:
    """The allocation-free form the compiled ke-qp cycle uses: the same residuals bit for bit and
    the same active set, into reused scratch whose old contents (here garbage) do not leak in."""
    rng = np.random.default_rng(9)
    flags = np.ones(2 * 5 + 20, dtype=np.bool_)
    active = np.full(2 * 5 + 20, -7, dtype=np.int64)
    for k in range(500):
        qp = _random_qp(rng, m=3, p=int(rng.integers(0, 20)))
        x = rng.uniform(-1.2, 1.2, qp.n)
        if k % 3 == 0:
            x[:2] = qp.lower[:2]
        args = (x, qp.lower, qp.upper, qp.J, qp.xdot, qp.A, qp.b, ACTIVE_TOL)
        eq, bnd, ineq, want = point_residuals(*args)
        got = point_residuals_into(*args, flags, active)
        assert got[:3] == (eq, bnd, ineq)
        assert active[: got[3]].tolist() == want.tolist() == qp.active_set(x, ACTIVE_TOL)
        flags[:] = k % 2 == 0  # stale flags either way
        active[:] = -7


def test_mu_from_signed_maps_daqp_signs() -> None:
    rng = np.random.default_rng(6)
    n, m, p = 5, 3, 7
    lam = rng.normal(size=n + m + p)
    mu = mu_from_signed(lam, n, m)
    want = np.concatenate(
        (np.maximum(-lam[:n], 0), np.maximum(lam[:n], 0), np.maximum(lam[n + m :], 0))
    )
    np.testing.assert_array_equal(mu, want)


def test_qp_data_finite_sees_every_array() -> None:
    rng = np.random.default_rng(8)
    qp = _random_qp(rng, 3, 4)
    arrays = [qp.H, qp.linear, qp.J, qp.xdot, qp.A, qp.b, qp.lower, qp.upper]
    assert qp_data_finite(*arrays)
    for i in range(len(arrays)):
        for bad in (np.nan, np.inf, -np.inf):
            broken = [a.copy() for a in arrays]
            broken[i].flat[-1] = bad
            assert not qp_data_finite(*broken)
