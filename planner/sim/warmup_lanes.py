"""The warm-up's cold compile in worker processes, side by side (planner/sim/warmup.py).

numba compiles one function at a time per process, holding a process-wide lock, so the first run
on a machine used one core for the whole compile. Its on-disk cache (`cache=True`) is shared by
processes: each entry is written to a temporary file and renamed into place, so a reader sees a
whole entry or none, and two processes compiling the same function with the same types write the
same entry. So `compile_in_parallel` starts one process per lane, each running its lane's steps
(its kernels then sit in the cache), and the caller loads them from there. The lanes split
ke-alm's compiled cycle (its ALM solver in one, ke-qp's cycle, whose QP setup ke-alm's reuses, in
the other) so that neither waits long for the other.

A worker (`python -m planner.sim.warmup`) ignores SIGINT (a Ctrl-C reaches the whole terminal
process group; the caller decides, through `stop`, and ends the workers) and exits when the
process that started it is gone.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence

LANES: tuple[tuple[str, ...], ...] = (
    ("alm-solver", "ke-alm", "ke-plan"),
    ("ke-qp", "ke-qp block", "ke-alm general", "ke-qp general"),
)
"""Steps of `warmup.LANE_STEPS` per worker process (measured cold, 2 cores: about equal halves). A
step may also be named "module:function", a function of the scenario (a caller's own step)."""

POLL_S = 0.05


def cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _cached(dispatcher: object) -> bool | None:
    """Whether numba's cache holds a fresh entry for `dispatcher` (its index exists and matches
    the source); None when that cannot be told (NUMBA_DISABLE_JIT, another numba's internals)."""
    try:
        index = dispatcher._cache._cache_file._load_index()  # type: ignore[attr-defined]
    except (AttributeError, OSError, ValueError, EOFError):
        return None
    return bool(index)


def worth_compiling_in_parallel() -> bool:
    """Two or more cores and a kernel of the warm-up missing from the cache. (When the cache
    cannot be asked, no: the warm-up then runs in this process, as without workers.)"""
    if cores() < 2:
        return False
    from planner.planners.ke_alm_kernel import ke_alm_block
    from planner.planners.ke_qp_kernel import ke_qp_slot
    from planner.qp.solvers.alm_kernel import alm_solve
    from planner.sim.closed_loop_kernel import ke_qp_block

    states = [_cached(k) for k in (ke_alm_block, ke_qp_slot, ke_qp_block, alm_solve)]
    return None not in states and not all(states)


def compile_in_parallel(
    stop: Callable[[], bool] = lambda: False, lanes: Sequence[Sequence[str]] = LANES
) -> bool:
    """Run each lane's warm-up steps in a worker process of its own, all at once; True when
    they all ended, False when `stop` said yes first (the workers are then ended). A worker that
    fails leaves its kernels to the caller's own warm-up, which compiles what is not cached."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "planner.sim.warmup", str(os.getpid()), *lane],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for lane in lanes
    ]
    try:
        while any(p.poll() is None for p in procs):
            if stop():
                return False
            time.sleep(POLL_S)
        return True
    finally:  # stopped, or an exception here (a KeyboardInterrupt not deferred)
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            p.wait()
