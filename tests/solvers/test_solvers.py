"""Contract tests of the QP solvers: PHR-ALM against daqp (and daqp against proxsuite)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from solver_cases import (
    Case,
    compare,
    drifting_sequence,
    infeasible_qp,
    random_feasible_qp,
)

from planner.errors import InfeasibleQPError, SolverError, UnknownPlannerError
from planner.qp.problem import VelocityQP
from planner.qp.solvers import QPSolver, SolveResult, make_solver, solver_names

GAP = 1e-6
EQ = 1e-8
BOUND = 1e-9


def _cases(seed: int, count: int) -> list[Case]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        out.append(random_feasible_qp(rng, relaxed=(i % 10 == 9)))
    return out


def _reference(qp: VelocityQP) -> SolveResult | None:
    """daqp; proxsuite where daqp gives up (near-singular J); None if both do."""
    for name in ("daqp", "proxsuite"):
        try:
            return make_solver(name).solve(qp)
        except SolverError:
            continue
    return None


def _kkt(qp: VelocityQP, res: SolveResult) -> float:
    """‖H q̇ + f + Jᵀλ + Σ μ ∇g‖∞ with the package's multiplier convention."""
    assert res.multipliers is not None and res.eq_multipliers is not None
    n = qp.n
    mu = res.multipliers
    grad = qp.H @ res.dq + qp.linear + qp.J.T @ res.eq_multipliers
    grad = grad - mu[:n] + mu[n : 2 * n] + qp.A.T @ mu[2 * n :]
    return float(np.abs(grad).max())


# ---------------------------------------------------------------- the 10k contract


def test_alm_matches_reference_on_10k_random_qps() -> None:
    cases = _cases(seed=20240601, count=10_000)
    alm = make_solver("alm", warm=False)
    gaps, eqs, bnds, ineqs = [], [], [], []
    no_reference = 0
    kinds: dict[str, int] = {}
    for case in cases:
        qp = case.qp
        ref = _reference(qp)
        res = alm.solve(qp)
        assert res.status == "ok"
        assert np.all(np.isfinite(res.dq))
        if ref is None:
            no_reference += 1
            assert res.residual <= EQ
            continue
        c = compare(qp, res, ref)
        gaps.append(c.gap)
        eqs.append(c.eq_residual)
        bnds.append(c.bound_violation)
        ineqs.append(c.ineq_violation)
        kinds[case.kind] = kinds.get(case.kind, 0) + 1
    print(
        f"\n10k: compared {len(gaps)} ({kinds}), no reference {no_reference}; "
        f"max gap {max(gaps):.2e}, max eq {max(eqs):.2e}, max bound {max(bnds):.2e}, "
        f"max rows {max(ineqs):.2e}"
    )
    assert len(gaps) >= 9_900
    # A handful of degenerate vertices (8 active rows on 5 joints, multipliers ~1e3) turn the
    # 1e-10 residual allowed by the termination test into a KE gap of a few 1e-6 on a small K
    # (ALM's K is then *below* the reference's: it is the infeasibility, not suboptimality).
    over = sum(g > GAP for g in gaps)
    assert over <= 5, f"{over} QPs with gap > {GAP}"
    assert max(gaps) <= 1e-5
    assert max(eqs) <= EQ
    assert max(bnds) <= BOUND
    assert max(ineqs) <= EQ


def test_warm_alm_on_unrelated_qps_still_converges() -> None:
    # warm state from an unrelated QP (wrong multipliers, high ρ) must not hurt correctness
    alm = make_solver("alm")
    dq = make_solver("daqp")
    for case in _cases(seed=7, count=300):
        if case.kind == "near-singular J":
            continue
        ref = dq.solve(case.qp)
        c = compare(case.qp, alm.solve(case.qp), ref)
        assert c.gap <= GAP and c.eq_residual <= EQ and c.bound_violation <= BOUND


def test_alm_lbfgs_inner_matches_reference() -> None:
    lb = make_solver("alm-lbfgs", warm=False)
    dq = make_solver("daqp")
    rng = np.random.default_rng(11)
    for _ in range(60):
        qp = random_feasible_qp(rng, near_singular=False).qp
        res = lb.solve(qp)
        c = compare(qp, res, dq.solve(qp))
        assert c.gap <= GAP and c.eq_residual <= EQ and c.bound_violation <= BOUND
        assert res.inner_iterations >= res.iterations


def test_daqp_matches_proxsuite() -> None:
    dq = make_solver("daqp")
    px = make_solver("proxsuite")
    rng = np.random.default_rng(3)
    compared = 0
    for _ in range(1_000):
        qp = random_feasible_qp(rng, near_singular=False).qp
        a = dq.solve(qp)
        try:
            b = px.solve(qp)
        except SolverError:
            continue  # proxsuite's false "infeasible" on degenerate vertices (reference.py)
        compared += 1
        c = compare(qp, b, a)
        assert c.gap <= 1e-6
        assert a.residual <= 1e-9 and b.residual <= 1e-8
    print(f"\ndaqp vs proxsuite: compared {compared} of 1000")
    assert compared >= 900


def test_kkt_and_active_set_conventions() -> None:
    rng = np.random.default_rng(5)
    for _ in range(300):
        qp = random_feasible_qp(rng, near_singular=False).qp
        for name in ("alm", "daqp", "proxsuite"):
            try:
                res = make_solver(name).solve(qp)
            except SolverError:
                assert name == "proxsuite"  # see test_daqp_matches_proxsuite
                continue
            assert res.multipliers is not None
            assert res.multipliers.shape == (2 * qp.n + qp.A.shape[0],)
            assert np.all(res.multipliers >= -1e-9), name
            assert _kkt(qp, res) <= 1e-6 * max(1.0, float(np.abs(res.multipliers).max())), name
            if name == "alm":
                assert res.active == qp.active_set(res.dq)


# ---------------------------------------------------------------- special structure


@pytest.mark.parametrize("name", ["alm", "alm-lbfgs", "daqp"])
def test_pinned_variable(name: str) -> None:
    rng = np.random.default_rng(8)
    for _ in range(20):
        case = random_feasible_qp(rng, pinned=True, near_singular=False)
        qp = case.qp
        j = int(np.flatnonzero(qp.lower == qp.upper)[0])
        res = make_solver(name).solve(qp)
        assert abs(res.dq[j] - qp.lower[j]) <= 1e-9
        c = compare(qp, res, make_solver("daqp").solve(qp))
        assert c.gap <= GAP and c.eq_residual <= EQ


def test_bounds_crossed_by_rounding_pin_the_joint() -> None:
    rng = np.random.default_rng(9)
    qp = random_feasible_qp(rng, p=0, near_singular=False, pinned=False).qp
    lower = qp.lower.copy()
    lower[1] = qp.upper[1] + 1e-14
    dq = np.clip(0.5 * (qp.lower + qp.upper), qp.lower, qp.upper)
    dq[1] = qp.upper[1]
    qp2 = dataclasses.replace(qp, lower=lower, xdot=qp.J @ dq)
    res = make_solver("alm").solve(qp2)
    assert abs(res.dq[1] - qp.upper[1]) <= 1e-12


@pytest.mark.parametrize("name", ["alm", "daqp"])
def test_empty_A(name: str) -> None:
    rng = np.random.default_rng(10)
    for _ in range(200):
        qp = random_feasible_qp(rng, p=0, near_singular=False).qp
        assert qp.A.shape == (0, 5)
        res = make_solver(name).solve(qp)
        ref = _reference(qp) if name != "daqp" else make_solver("alm").solve(qp)
        assert ref is not None
        c = compare(qp, res, ref)
        assert c.gap <= GAP and c.eq_residual <= EQ and c.bound_violation <= BOUND
        assert all(i < 2 * qp.n for i in res.active)


def test_relaxed_form_matches_daqp() -> None:
    rng = np.random.default_rng(12)
    alm = make_solver("alm", warm=False)
    for _ in range(300):
        qp = random_feasible_qp(rng, relaxed=True).qp
        assert qp.J.shape == (0, 5) and qp.f is not None and np.any(qp.f != 0)
        res = alm.solve(qp)
        assert res.eq_residual == 0.0 and res.eq_multipliers is not None
        c = compare(qp, res, make_solver("daqp").solve(qp))
        assert c.gap <= GAP and c.bound_violation <= BOUND and c.ineq_violation <= EQ


def test_infinite_bound_is_no_bound() -> None:
    rng = np.random.default_rng(13)
    qp = random_feasible_qp(rng, p=3, near_singular=False, pinned=False).qp
    upper = qp.upper.copy()
    upper[0] = np.inf
    lower = qp.lower.copy()
    lower[4] = -np.inf
    qp2 = dataclasses.replace(qp, upper=upper, lower=lower)
    c = compare(qp2, make_solver("alm").solve(qp2), make_solver("daqp").solve(qp2))
    assert c.gap <= GAP and c.eq_residual <= EQ


# ---------------------------------------------------------------- failures


@pytest.mark.parametrize("kind", ["task", "rows", "crossed"])
@pytest.mark.parametrize("name", ["alm", "alm-lbfgs", "daqp", "proxsuite"])
def test_infeasible_raises_with_problem_and_result(name: str, kind: str) -> None:
    qp = infeasible_qp(np.random.default_rng(1), kind)
    solver = make_solver(name)
    with pytest.raises(InfeasibleQPError) as info:
        solver.solve(qp)
    err = info.value
    assert err.problem is qp
    assert isinstance(err.result, SolveResult)
    assert err.result.status == "infeasible"
    assert np.all(np.isfinite(err.result.dq))


def test_alm_recovers_after_infeasible_cycle() -> None:
    rng = np.random.default_rng(2)
    alm = make_solver("alm")
    good = random_feasible_qp(rng, near_singular=False).qp
    alm.solve(good)
    with pytest.raises(InfeasibleQPError):
        alm.solve(infeasible_qp(rng, "task"))
    c = compare(good, alm.solve(good), make_solver("daqp").solve(good))
    assert c.gap <= GAP and c.eq_residual <= EQ


@pytest.mark.parametrize("field", ["H", "J", "xdot", "lower", "upper", "A", "b", "f"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.parametrize("name", ["alm", "alm-lbfgs", "daqp"])
def test_nan_or_inf_input_raises_solver_error(name: str, field: str, bad: float) -> None:
    rng = np.random.default_rng(4)
    qp = random_feasible_qp(rng, p=2, near_singular=False, pinned=False).qp
    qp = dataclasses.replace(qp, f=np.zeros(qp.n))
    arr = getattr(qp, field).copy()
    arr.flat[0] = bad
    broken = dataclasses.replace(qp, **{field: arr})
    if bad == np.inf and field in ("upper", "b"):
        # +inf on these is simply "no constraint"
        res = make_solver(name).solve(broken)
        assert np.all(np.isfinite(res.dq))
        return
    if bad == np.inf and field == "lower":
        with pytest.raises(InfeasibleQPError):  # lower = +inf: nothing is feasible
            make_solver(name).solve(broken)
        return
    with pytest.raises(SolverError) as info:
        make_solver(name).solve(broken)
    assert info.value.problem is broken


def test_alm_never_returns_nan_on_singular_hessian() -> None:
    qp = VelocityQP(
        H=np.zeros((5, 5)),
        J=np.zeros((0, 5)),
        xdot=np.zeros(0),
        lower=-np.ones(5),
        upper=np.ones(5),
        f=np.ones(5),
    )
    # bounds make every penalised piece bounded, so ALM may solve it (LP at a vertex) or fail
    # cleanly; it must never hand back a NaN
    try:
        res = make_solver("alm").solve(qp)
    except SolverError as exc:
        assert exc.problem is qp
    else:
        assert np.all(np.isfinite(res.dq))
        assert np.allclose(res.dq, -1.0, atol=1e-6)


# ---------------------------------------------------------------- warm start


def test_warm_start_reduces_iterations() -> None:
    rng = np.random.default_rng(21)
    warm_outer, cold_outer, warm_inner, cold_inner = [], [], [], []
    dq = make_solver("daqp")
    for _ in range(5):
        seq = drifting_sequence(rng, 60, drift=1e-3, p=int(rng.integers(0, 8)))
        warm = make_solver("alm")
        cold = make_solver("alm", warm=False)
        prev = None
        for k, qp in enumerate(seq):
            rw = warm.solve(qp, warm_start=prev)
            rc = cold.solve(qp)
            prev = rw.dq
            assert compare(qp, rw, dq.solve(qp)).gap <= GAP
            if k:  # the first cycle is cold for both
                warm_outer.append(rw.iterations)
                cold_outer.append(rc.iterations)
                warm_inner.append(rw.inner_iterations)
                cold_inner.append(rc.inner_iterations)
    print(
        f"\nouter warm {np.mean(warm_outer):.2f} cold {np.mean(cold_outer):.2f}; "
        f"inner warm {np.mean(warm_inner):.2f} cold {np.mean(cold_inner):.2f}"
    )
    assert np.mean(warm_outer) <= 0.5 * np.mean(cold_outer)
    assert np.mean(warm_inner) <= 0.6 * np.mean(cold_inner)
    assert np.mean(warm_outer) <= 3.5


def test_reset_forgets_state() -> None:
    rng = np.random.default_rng(22)
    qp = random_feasible_qp(rng, near_singular=False).qp
    alm = make_solver("alm")
    first = alm.solve(qp)
    again = alm.solve(qp)
    assert again.iterations < first.iterations
    alm.reset()  # type: ignore[attr-defined]
    assert alm.solve(qp).iterations == first.iterations


# ---------------------------------------------------------------- registry


def test_registry() -> None:
    names = solver_names()
    assert {"alm", "alm-lbfgs", "daqp", "proxsuite"} <= set(names)
    for name in names:
        assert isinstance(make_solver(name), QPSolver)
    with pytest.raises(UnknownPlannerError) as info:
        make_solver("no-such-solver")
    assert "alm" in info.value.known
    assert make_solver("alm", inner="lbfgs").name == "alm-lbfgs"


def test_result_fields() -> None:
    qp = random_feasible_qp(np.random.default_rng(23), near_singular=False).qp
    for name in ("alm", "alm-lbfgs", "daqp"):
        res = make_solver(name).solve(qp)
        assert res.status == "ok" and res.solver == name
        assert res.residual == max(res.eq_residual, res.bound_violation, res.ineq_violation)
        assert res.solve_time > 0 and res.iterations >= 1


def test_one_alm_instance_solves_qps_of_different_sizes() -> None:
    # its per-shape caches must key on n too (a 5-joint QP, then a 3-joint one, then 5 again)
    alm, ref = make_solver("alm"), make_solver("daqp")
    rng = np.random.default_rng(12)
    for n in (5, 3, 5, 4):
        L = rng.normal(size=(n, n))
        qp = VelocityQP(
            H=L @ L.T + np.eye(n),
            J=rng.normal(size=(2, n)),
            xdot=rng.normal(size=2) * 0.1,
            lower=np.full(n, -1.0),
            upper=np.full(n, 1.0),
            A=rng.normal(size=(1, n)),
            b=np.ones(1),
        )
        a, r = alm.solve(qp), ref.solve(qp)
        assert abs(qp.objective(a.dq) - qp.objective(r.dq)) <= 1e-8 * max(1.0, qp.objective(r.dq))
