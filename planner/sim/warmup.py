"""Have every compiled inner loop of a planner cycle ready before a long job starts.

The first run on a machine compiles them (planner/jit.py; worker processes compiling side by
side, planner/sim/warmup_lanes.py: the CLI's three lanes took 139 s of CPU in all, about a minute
on an idle 2-core machine); later runs load them from numba's cache in a second or two. A
command with a progress bar calls `warm_up()` first, under a status line, so the bar never sits
at 0 % while code is being built.
"""

from __future__ import annotations

import importlib
import os
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from planner.planners.cycle_record import ListSink
from planner.planners.registry import make_planner
from planner.qp.solvers.alm import ALMSolver
from planner.qp.solvers.alm_kernel import alm_solve, settings_tuple
from planner.robot.frames import pose_from_xy_yaw
from planner.sim.closed_loop_block import PoseTable
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario, load_scenario


def _alm_solver(_sc: Scenario) -> None:
    """The compiled PHR-ALM alone, on a small QP, with the argument types `ke_alm_cycle` gives it:
    the largest part of ke-alm's compiled cycle, built here so that it can be built beside
    ke-qp's (which shares the rest of ke-alm's cycle) rather than after it."""
    n, m, p = 5, 3, 2
    H = np.eye(n)
    J = np.zeros((m, n))
    J[:, :m] = np.eye(m)
    k = m + 2 * n + p
    alm_solve(
        H, np.zeros(n), J, np.full(m, 0.1), np.full(n, -1.0), np.full(n, 1.0), np.ones((p, n)),
        np.ones(p), settings_tuple(ALMSolver()), np.zeros(k), (m, n, p), 1.0, np.zeros(n),
        np.empty(n), np.empty(n), np.empty(k),
    )  # fmt: skip


def _poses(k: int, _t: float) -> np.ndarray:
    return pose_from_xy_yaw(0.0, 1e-4 * k, 1e-5 * k)


def _cycles(name: str, compiled: bool) -> Callable[[Scenario], None]:
    """Two cycles of planner `name` with collision rows and a moving platform given as a function
    (so cycle by cycle), on its compiled cycle or its general path: the cycles a compiled one
    leaves to the general path use other kernels."""

    def run(sc: Scenario) -> None:
        planner = make_planner(name, sc, collision=True)
        planner.compiled_cycle = compiled  # type: ignore[attr-defined]
        simulate(sc, planner, ListSink(), cycles=2, base_poses=_poses)

    return run


def _block(sc: Scenario) -> None:
    """Two cycles of `ke-qp` in a compiled block (planner/sim/closed_loop_block.py)."""
    poses = PoseTable(np.array([_poses(k, 0.0) for k in range(2)]))
    simulate(sc, make_planner("ke-qp", sc, collision=True), ListSink(), cycles=2, base_poses=poses)


STEPS: dict[str, Callable[[Scenario], None]] = {
    "ke-qp": _cycles("ke-qp", True),
    "alm-solver": _alm_solver,
    "ke-alm": _cycles("ke-alm", True),
    "ke-qp block": _block,
    "ke-alm general": _cycles("ke-alm", False),
    "ke-qp general": _cycles("ke-qp", False),
}
"""The warm-up's steps in the order one process runs them; each compiles (or loads) a set of
kernels. ke-qp's compiled cycle comes first: ke-alm's and ke-plan's share its QP setup
(`cycle_setup`)."""

LANE_STEPS: dict[str, Callable[[Scenario], None]] = {**STEPS, "ke-plan": _cycles("ke-plan", True)}
"""`STEPS` and those only a cold cache runs, in a worker process (warmup_lanes.py): ke-plan's
first cycle plans the whole path (1.5 s of CPU), too long to repeat before every command on a
warm cache, where its compiled cycle loads from the cache when first used (a fraction of a
second)."""


def warm_up(
    stop: Callable[[], bool] = lambda: False,
    parallel: bool | None = None,
    lanes: Sequence[Sequence[str]] | None = None,
) -> float:
    """Compile (or load from the cache) every compiled path a cycle of `ke-alm` and `ke-qp`
    takes, with collision rows on the built-in Bridge-I and a moving platform, and `ke-qp`'s
    compiled block; seconds it took. On a cold cache with two or more cores (`parallel` None:
    decided here) worker processes compile `lanes` (default `warmup_lanes.LANES`, ke-plan's
    cycle included; a caller may add steps of its own) side by side first, then `STEPS` are
    loaded here. `stop` is asked before each step, and every 50 ms while the workers compile
    (they are then ended); when it says yes, the rest is left to compile when first used."""
    from planner.sim import warmup_lanes

    t0 = time.perf_counter()
    if parallel is None:
        parallel = warmup_lanes.worth_compiling_in_parallel()
    if parallel and not warmup_lanes.compile_in_parallel(stop, lanes or warmup_lanes.LANES):
        return time.perf_counter() - t0
    sc = load_scenario("bridge-i")
    for step in STEPS.values():
        if stop():
            break
        step(sc)
    return time.perf_counter() - t0


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def main(argv: list[str]) -> int:
    """`python -m planner.sim.warmup PARENT_PID STEP...`: a worker of
    `warmup_lanes.compile_in_parallel`, running the named steps of `LANE_STEPS`."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent, names = int(argv[0]), argv[1:]
    threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()
    from planner.world.scenario import load_scenario

    sc = load_scenario("bridge-i")
    for name in names:
        if ":" in name:
            module, function = name.split(":")
            getattr(importlib.import_module(module), function)(sc)
        else:
            LANE_STEPS[name](sc)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
