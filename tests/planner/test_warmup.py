"""`warm_up` reaches every compiled inner loop of a cycle (so a CLI job's progress bar never
waits on a compile)."""

from __future__ import annotations

import pytest

from planner.planners import ke_alm_kernel
from planner.qp.solvers import alm_kkt, residuals
from planner.robot import velocity_bounds as bounds
from planner.safety import collision_kernel
from planner.sim import closed_loop_kernel
from planner.sim.warmup import warm_up


def test_warm_up_compiles_every_kernel_a_cycle_uses() -> None:
    assert warm_up() > 0.0
    kernels = [
        collision_kernel.damper_cycle,
        bounds._bounds,
        residuals.point_residuals,
        residuals.mu_from_signed,
        residuals.qp_data_finite,
        alm_kkt.independent_rows,
        ke_alm_kernel.ke_alm_slot,
        closed_loop_kernel.ke_qp_block,
    ]
    for k in kernels:
        assert k.signatures, f"{k.__name__} was not compiled by warm_up"  # type: ignore[attr-defined]


def test_warm_up_stops_between_its_runs_when_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C on a cold cache: the CLI's `stop` says yes, and no further run starts."""
    from planner.sim import warmup

    runs: list[int] = []
    monkeypatch.setattr(warmup, "simulate", lambda *a, **k: runs.append(1))
    warm_up(stop=lambda: True)
    assert runs == []
    asked: list[int] = []

    def stop_after_two() -> bool:
        asked.append(1)
        return len(asked) > 2

    warm_up(stop=stop_after_two)
    assert runs == [1, 1]
    warm_up()
    assert len(runs) == 2 + 5  # four planners' runs and the block run
