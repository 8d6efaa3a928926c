"""`warm_up` reaches every compiled inner loop of a cycle (so a CLI job's progress bar never
waits on a compile), each for one set of argument types, and stops when asked, its worker
processes (planner/sim/warmup_lanes.py) included."""

from __future__ import annotations

import subprocess
from typing import Any

import pytest

from planner.jit import njit
from planner.planners import ke_alm_kernel, ke_qp_kernel
from planner.qp.solvers import alm_kernel, alm_kkt, residuals
from planner.robot import velocity_bounds as bounds
from planner.safety import collision_kernel
from planner.sim import closed_loop_kernel, warmup, warmup_lanes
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
        alm_kernel.alm_solve,
        ke_alm_kernel.ke_alm_block,
        ke_qp_kernel.ke_qp_slot,
        closed_loop_kernel.ke_qp_block,
    ]
    for k in kernels:
        sigs = k.signatures  # type: ignore[attr-defined]
        assert sigs, f"{k.__name__} was not compiled by warm_up"
        # a constant passed as a literal (a global tuple of Python ints) compiles a second copy
        # of the callee for it: `alm_solve` was built twice, once for (-1, -1, -1)
        assert not any("Literal" in str(s) for s in sigs), (k.__name__, sigs)
    # the cache now holds them: a later warm-up loads them here, with no worker processes
    assert not warmup_lanes.worth_compiling_in_parallel()


def test_warm_up_stops_between_its_steps_when_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C on a cold cache: the CLI's `stop` says yes, and no further step starts."""
    ran: list[str] = []
    steps = {name: (lambda _sc, name=name: ran.append(name)) for name in warmup.STEPS}
    monkeypatch.setattr(warmup, "STEPS", steps)
    warm_up(stop=lambda: True, parallel=False)
    assert ran == []
    asked: list[int] = []

    def stop_after_two() -> bool:
        asked.append(1)
        return len(asked) > 2

    warm_up(stop=stop_after_two, parallel=False)
    assert ran == list(steps)[:2]
    ran.clear()
    warm_up(parallel=False)
    assert ran == list(steps)


class _Started:
    """`subprocess.Popen`, remembering each process it starts."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[Any]] = []
        self._popen = subprocess.Popen  # (the one patched is the module's own)

    def __call__(self, *args: Any, **kwargs: Any) -> subprocess.Popen[Any]:
        p = self._popen(*args, **kwargs)
        self.procs.append(p)
        return p


def test_parallel_compile_ends_its_workers_when_stopped(monkeypatch: pytest.MonkeyPatch) -> None:
    started = _Started()
    monkeypatch.setattr(warmup_lanes.subprocess, "Popen", started)
    assert not warmup_lanes.compile_in_parallel(stop=lambda: True)
    assert len(started.procs) == len(warmup_lanes.LANES)
    assert all(p.returncode is not None for p in started.procs)


def test_a_worker_runs_its_lane_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    started = _Started()
    monkeypatch.setattr(warmup_lanes.subprocess, "Popen", started)
    assert warmup_lanes.compile_in_parallel(lanes=[("ke-qp general",), ("no such step",)])
    ok, unknown = started.procs
    assert ok.returncode == 0
    assert unknown.returncode != 0  # (its kernels would be left to the caller's warm-up)


@njit
def _never_called(x: float) -> float:
    return x + 1.0


def test_the_cold_cache_check(monkeypatch: pytest.MonkeyPatch) -> None:
    assert warmup_lanes._cached(_never_called) is False
    assert warmup_lanes._cached(lambda: 0) is None  # not a dispatcher (NUMBA_DISABLE_JIT=1)
    monkeypatch.setattr(warmup_lanes, "cores", lambda: 1)
    assert not warmup_lanes.worth_compiling_in_parallel()  # one core: no workers
