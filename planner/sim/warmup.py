"""Have every compiled inner loop of a planner cycle ready before a long job starts.

The first run on a machine compiles them (planner/jit.py; 1–2 min on a 2-core machine); later
runs load them from numba's cache in a fraction of a second. A command with a progress bar calls
`warm_up()` first, under a status line, so the bar never sits at 0 % while code is being built.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from planner.planners.cycle_record import ListSink
from planner.planners.registry import make_planner
from planner.robot.frames import pose_from_xy_yaw
from planner.sim.closed_loop_block import PoseTable
from planner.sim.simulator import simulate
from planner.world.scenario import load_scenario


def warm_up(stop: Callable[[], bool] = lambda: False) -> float:
    """Run two cycles of `ke-alm` and `ke-qp`, each on its compiled cycle and its general path,
    with collision rows on the built-in Bridge-I and a moving platform (every compiled path a
    cycle takes), and two of `ke-qp` in a compiled block (planner/sim/closed_loop_block.py);
    seconds it took. `stop` is asked before each of these runs: when it says yes, the rest is
    left to compile when first used (a cold compile takes a minute or more)."""
    t0 = time.perf_counter()
    sc = load_scenario("bridge-i")
    for name, compiled in (("ke-alm", True), ("ke-alm", False), ("ke-qp", True), ("ke-qp", False)):
        if stop():
            return time.perf_counter() - t0
        planner = make_planner(name, sc, collision=True)
        # the general paths too: the cycles a compiled one leaves to them use other kernels
        planner.compiled_cycle = compiled  # type: ignore[attr-defined]
        simulate(
            sc,
            planner,
            ListSink(),
            cycles=2,
            base_poses=lambda k, _t: pose_from_xy_yaw(0.0, 1e-4 * k, 1e-5 * k),
        )
    if stop():
        return time.perf_counter() - t0
    poses = PoseTable(np.array([pose_from_xy_yaw(0.0, 1e-4 * k, 1e-5 * k) for k in range(2)]))
    simulate(sc, make_planner("ke-qp", sc, collision=True), ListSink(), cycles=2, base_poses=poses)
    return time.perf_counter() - t0
