"""The compiled PHR-ALM (planner/qp/solvers/alm_kernel.py) against `ALMSolver` (the reference):
from the same warm-start memory, on random QPs and on the QPs of a recorded `ke-alm` run, the same
status, the same outer and inner iteration counts, the same active set, the same point and the
same memory left for the next solve, to rounding (own loops there, BLAS/LAPACK here)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from solver_cases import drifting_sequence, infeasible_qp, random_feasible_qp

import birm_logs
from birm_logs.runs.recorded_runs import scenario_of_log
from planner.errors import InfeasibleQPError, SolverError
from planner.qp.problem import VelocityQP
from planner.qp.solvers.alm import ALMSolver
from planner.qp.solvers.alm_kernel import (
    ALM_FAILED,
    ALM_INFEASIBLE,
    ALM_OK,
    ALM_UNCOVERED,
    alm_solve,
    settings_tuple,
)

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-8
"""Rounding through one solve (seen: 3e-16 on the recorded QPs; up to 3e-9 on random QPs at
degenerate vertices, multipliers ~1e4)."""


def _compiled(solver: ALMSolver, qp: VelocityQP) -> tuple[int, int, int, dict[str, object]]:
    """`alm_solve` of qp from `solver`'s memory (which it leaves as it is)."""
    n = qp.n
    k = qp.J.shape[0] + 2 * n + qp.A.shape[0]
    x, x_alm, y = np.empty(n), np.empty(n), np.empty(k)
    code, outer, inner, rho, eq, bnd, ineq, act = alm_solve(
        qp.H,
        qp.linear,
        qp.J,
        qp.xdot,
        qp.lower,
        qp.upper,
        qp.A,
        qp.b,
        settings_tuple(solver),
        np.zeros(0) if solver._y is None else solver._y,
        (-1, -1, -1) if solver._shape is None else solver._shape,
        solver._rho,
        np.zeros(0) if solver._x is None else solver._x,
        x,
        x_alm,
        y,
    )
    got = {"dq": x, "x_alm": x_alm, "y": y, "rho": rho, "active": act.tolist()}
    got["residual"] = max(eq, bnd, ineq)
    return code, outer, inner, got


def _python(solver: ALMSolver, qp: VelocityQP) -> tuple[int, object]:
    try:
        return ALM_OK, solver.solve(qp)
    except InfeasibleQPError as exc:
        return ALM_INFEASIBLE, exc.result
    except SolverError as exc:
        return ALM_FAILED, exc.result


def _check_same(solver: ALMSolver, qp: VelocityQP, *, counts: bool = True) -> int:
    """One solve both ways from `solver`'s memory (the Python one then moves it on); the code.
    `counts`: the iteration counts and active set equal too (on every recorded QP; a random QP
    at a degenerate vertex can take another Newton piece on rounding, see below)."""
    code, outer, inner, got = _compiled(solver, qp)
    want, res = _python(solver, qp)
    assert res is not None
    if code == ALM_UNCOVERED:
        return code
    assert code == want
    if counts:
        assert outer == res.iterations  # type: ignore[attr-defined]
        assert inner == res.inner_iterations  # type: ignore[attr-defined]
        assert got["active"] == res.active  # type: ignore[attr-defined]
    np.testing.assert_allclose(got["dq"], res.dq, rtol=0, atol=TOL)  # type: ignore[attr-defined]
    assert got["residual"] == pytest.approx(res.residual, rel=0, abs=TOL)  # type: ignore[attr-defined]
    if code == ALM_OK:  # the memory the next solve starts from
        assert solver._shape == (qp.J.shape[0], qp.n, qp.A.shape[0])
        assert solver._y is not None and solver._x is not None
        if counts:
            assert got["rho"] == solver._rho
        # y moves by ρ × the residual's rounding on the same path, and by up to ρ × tol (the
        # stopping test's |Δy|/ρ ≤ 1e-10) after another number of iterations
        slack = (1e-15 if counts else 1e-9) * float(got["rho"])  # type: ignore[arg-type]
        np.testing.assert_allclose(got["y"], solver._y, rtol=1e-6, atol=1e-6 + slack)
        np.testing.assert_allclose(got["x_alm"], solver._x, rtol=0, atol=TOL)
    else:
        assert solver._shape is None  # both forget theirs
    return code


def _random_pair(seed: int, relaxed: bool, cold: bool) -> tuple[ALMSolver, VelocityQP]:
    rng = np.random.default_rng(seed)
    solver = ALMSolver()
    if not cold:
        _python(solver, random_feasible_qp(rng).qp)
    return solver, random_feasible_qp(rng, relaxed=relaxed).qp


@given(seed=st.integers(0, 2**32 - 1), relaxed=st.booleans(), cold=st.booleans())
@settings(max_examples=300, deadline=None, derandomize=True)
def test_random_qps_same_point_as_python(seed: int, relaxed: bool, cold: bool) -> None:
    """Random feasible BIRM-like QPs (degenerate vertices, pinned joints, near-singular J and the
    relaxed form without task rows among them), cold and from an unrelated QP's memory: the
    same status, point and memory whenever the kernel covers the QP."""
    solver, qp = _random_pair(seed, relaxed, cold)
    assert _check_same(solver, qp, counts=False) in (ALM_OK, ALM_UNCOVERED)


def test_random_qps_same_iterations_as_python() -> None:
    """The iteration counts on 2000 random QPs: equal on all but a few. Those few sit on a
    degenerate vertex where t = y + ρ r of a row is zero to rounding, so which Newton piece comes
    next is decided by rounding: the Python solver itself, given H and ẋ moved by 1e-15
    relatively, changes its counts on ~1 % of these QPs (measured: 50 of 6000)."""
    same_outer = same_inner = covered = 0
    total = 2000
    for i in range(total):
        solver, qp = _random_pair(i, relaxed=i % 4 == 3, cold=i % 2 == 0)
        code, outer, inner, _ = _compiled(solver, qp)
        want, res = _python(solver, qp)
        if code == ALM_UNCOVERED:
            continue
        covered += 1
        assert code == want
        same_outer += outer == res.iterations  # type: ignore[attr-defined]
        same_inner += inner == res.inner_iterations  # type: ignore[attr-defined]
    assert covered >= 0.97 * total  # the rest: a polish that needs lstsq or the nnls certificate
    assert same_outer >= 0.998 * covered
    assert same_inner >= 0.99 * covered


@pytest.mark.parametrize("seed", range(4))
def test_warm_sequences_same_as_python(seed: int) -> None:
    """Slowly drifting QPs solved in turn, each from the memory the previous left."""
    rng = np.random.default_rng(seed)
    solver = ALMSolver()
    for qp in drifting_sequence(rng, 60):
        assert _check_same(solver, qp) == ALM_OK


@pytest.mark.parametrize("kind", ["task", "rows"])
def test_infeasible_same_as_python(kind: str) -> None:
    rng = np.random.default_rng(3)
    solver = ALMSolver()
    _python(solver, random_feasible_qp(rng).qp)
    assert _check_same(solver, infeasible_qp(rng, kind)) == ALM_INFEASIBLE


def test_cases_left_to_python() -> None:
    """Bounds crossed beyond rounding, and an H that is not positive definite: ALM_UNCOVERED
    (the Python solver raises; the caller's general path runs it)."""
    rng = np.random.default_rng(5)
    solver = ALMSolver()
    crossed = infeasible_qp(rng, "crossed")
    assert _compiled(solver, crossed)[0] == ALM_UNCOVERED
    with pytest.raises(InfeasibleQPError):
        solver.solve(crossed)
    qp = random_feasible_qp(rng).qp
    singular = VelocityQP(qp.H * 0.0 - np.eye(qp.n), qp.J, qp.xdot, qp.lower, qp.upper, qp.A, qp.b)
    assert _compiled(solver, singular)[0] == ALM_UNCOVERED
    with pytest.raises(SolverError):
        solver.solve(singular)


@cache
def _recorded_qps(name: str) -> list[VelocityQP]:
    """QP (21) of every cycle of a recorded `ke-alm` log (M and J from the robot model at the
    recorded q; task velocity, bounds and damper rows as logged)."""
    path = ROOT / "sample_logs" / name
    cycles = birm_logs.read_cycles(path)
    model = scenario_of_log(birm_logs.read_run(path)).model()
    n = model.n

    def vec(row: object, name: str, size: int) -> np.ndarray:
        return np.array([getattr(row, f"{name}_{i}") for i in range(size)], dtype=float)

    qps = []
    for row in cycles.itertuples():
        kin = model.kinematics(vec(row, "q", n))
        # copies: the table's list cells are read-only views, and a read-only array is another
        # numba type, for which the whole compiled ALM would be compiled again (~24 s of CPU)
        # for this test alone; the planner hands it writeable arrays
        rows = np.array(row.a_rows, dtype=float).reshape(-1, n)
        qps.append(
            VelocityQP(
                H=kin.M,
                J=kin.J,
                xdot=vec(row, "xdot_task", 3),
                lower=vec(row, "lower", n),
                upper=vec(row, "upper", n),
                A=rows,
                b=np.array(row.b, dtype=float),
            )
        )
    return qps


@pytest.mark.parametrize("log", ["bridge-i.ke-alm.mcap", "bridge-i.ke-alm.drift-0.2.mcap"])
def test_recorded_qps_same_as_python(log: str) -> None:
    """A recorded run's QPs in order, warm-started as in the run."""
    solver = ALMSolver()
    codes = [_check_same(solver, qp) for qp in _recorded_qps(log)]
    assert len(codes) == 1250 and set(codes) == {ALM_OK}
