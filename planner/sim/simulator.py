"""Closed-loop simulation of the position-servo-based discrete-time planner
(Fig. 4–5): every Δt the planner reads the measured state and the reference at
t_{k+1}, commands q̇_{k+1}, and simulated joint servos follow that command.

ASSUMPTION (paper silent on the servo): each joint's velocity follows its
command as a first-order lag with time constant τ_i (the scenario's
`servo_tau`, varied by ±10 % per joint from the seed), integrated exactly over
the period, so the measured state differs from the command. Acceleration seen
by the joint is then a fraction (1 − e^{−Δt/τ}) of the commanded change.

The planner package does no I/O: each cycle's record goes to the sink.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.planners.base import CycleInput, Planner
from planner.planners.cycle_block import CycleBlock
from planner.planners.cycle_record import CycleSink
from planner.robot.frames import IDENTITY_POSE
from planner.sim.closed_loop_block import ClosedLoopBlocks
from planner.world.disturbance import PlatformDisturbance, make_disturbance
from planner.world.scenario import Scenario
from planner.world.scenario_schema import check_run_cycles, check_seed

FloatArray = NDArray[np.float64]
PoseSource = Callable[[int, float], FloatArray]
"""(cycle index, t in s) → platform pose in the world frame (xyz + quat xyzw)."""


@dataclass
class FirstOrderServo:
    tau: FloatArray
    """Per-joint time constants (s)."""
    dt: float

    def __post_init__(self) -> None:
        self._decay = np.exp(-self.dt / self.tau)
        self._gain = self.tau * (1.0 - self._decay)
        self._per_joint = list(zip(self._gain.tolist(), self._decay.tolist(), strict=True))

    def step(self, q: FloatArray, dq: FloatArray, cmd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Exact integration of dv/dt = (cmd − v)/τ, dq/dt = v over one period.

        In plain floats, joint by joint: the same IEEE operations as the array expressions
        q + cmd Δt + (q̇ − cmd) g and cmd + (q̇ − cmd) d, without seven numpy calls on n-vectors."""
        dt = self.dt
        q_next = []
        v_next = []
        for qi, vi, ci, (g, d) in zip(
            q.tolist(), dq.tolist(), cmd.tolist(), self._per_joint, strict=True
        ):
            diff = vi - ci
            q_next.append(qi + ci * dt + diff * g)
            v_next.append(ci + diff * d)
        return np.array(q_next), np.array(v_next)


def servo_for(scenario: Scenario, seed: int) -> FirstOrderServo:
    rng = np.random.default_rng([seed, 7])
    tau = scenario.controller.servo_tau * (
        1.0 + 0.1 * rng.uniform(-1.0, 1.0, scenario.limits.q_min.size)
    )
    return FirstOrderServo(tau, scenario.dt)


def disturbance_for(
    scenario: Scenario, seed: int, lateral_m: float | None = None
) -> PlatformDisturbance:
    d = scenario.drift
    return make_disturbance(
        seed,
        scenario.path.duration,
        d.lateral_m if lateral_m is None else lateral_m,
        d.heading_rad,
        d.along_m,
        d.period_s,
        d.accel_max_mps2,
    )


@dataclass
class SimulationResult:
    cycles: int
    q: FloatArray
    dq: FloatArray
    status_counts: dict[str, int] = field(default_factory=dict)
    block_cycles: int = 0
    """Cycles run in compiled blocks (planner/sim/closed_loop_block.py); the rest by `step`."""


def simulate(
    scenario: Scenario,
    planner: Planner,
    sink: CycleSink,
    *,
    cycles: int | None = None,
    seed: int = 0,
    platform_drift_m: float | None = None,
    base_poses: PoseSource | None = None,
    q0: FloatArray | None = None,
    dq0: FloatArray | None = None,
    progress: Callable[[int, int], None] | None = None,
    compiled_blocks: bool = True,
) -> SimulationResult:
    """Run the closed loop for `cycles` (default: the whole path) and hand every
    cycle's record to `sink`. `base_poses` overrides the seeded disturbance
    (closed-loop replay of a recorded one; a `PoseTable` keeps the compiled blocks).

    A planner with a compiled cycle (`ke-qp`, `ke-alm`) runs its cycles in compiled blocks
    (planner/sim/closed_loop_block.py), path, drift and servo included, unless
    `compiled_blocks` is False (then cycle by cycle, as every other planner). A sink with
    `write_block` (planner/planners/cycle_block.py `BlockSink`) is handed each block whole,
    any other one record by record; `progress` is then called once per block (with the last
    count the per-record loop would report in it)."""
    n_cycles = check_run_cycles(scenario.cycles if cycles is None else cycles)
    check_seed(seed)
    dt = scenario.dt
    servo = servo_for(scenario, seed)
    drift: PlatformDisturbance | None = None
    pose_source = base_poses
    if pose_source is None:
        drift = disturbance_for(scenario, seed, platform_drift_m)
        moving = drift.lateral.scale or drift.heading.scale or drift.along.scale
        seeded = drift

        def pose_source(_k: int, t: float) -> FloatArray:
            return seeded.pose(t) if moving else IDENTITY_POSE.copy()

    q = np.array(scenario.q0 if q0 is None else q0, dtype=float)
    dq = np.zeros_like(q) if dq0 is None else np.array(dq0, dtype=float)
    planner.reset()
    blocks = (
        ClosedLoopBlocks.of(planner, scenario.path, drift, base_poses, servo, dt)
        if compiled_blocks and q.shape == dq.shape == (_joints(planner),)
        else None
    )
    counts: dict[str, int] = {}
    report_every = max(1, n_cycles // 200)
    write_block = getattr(sink, "write_block", None)
    k = 0
    while k < n_cycles:
        if blocks is not None:
            # cycles in compiled blocks; the one a block does not finish goes on below
            block = blocks.run(k, n_cycles - k, q, dq)
            if block is not None and write_block is not None:
                write_block(block)  # a BlockSink: the arrays, not a record per cycle
                _count_statuses(block, counts)
                end = k + block.count
                # the progress the per-record loop reports last among these cycles
                last = end - 1 if end == n_cycles else (end - 1) // report_every * report_every
                if progress is not None and last >= k:
                    progress(last + 1, n_cycles)
                k = end
            elif block is not None:
                for record in block.records():
                    sink.write(record)
                    counts[record.status] = counts.get(record.status, 0) + 1
                    if progress is not None and (k % report_every == 0 or k == n_cycles - 1):
                        progress(k + 1, n_cycles)
                    k += 1
            q, dq = blocks.q_next, blocks.dq_next
            if blocks.finished_block:
                continue
        t = k * dt
        x_ref, xdot_ref = scenario.path.sample(t + dt)
        record = planner.step(CycleInput(t, k, q, dq, x_ref, xdot_ref, pose_source(k, t)))
        sink.write(record)
        counts[record.status] = counts.get(record.status, 0) + 1
        q, dq = servo.step(q, dq, record.dq_cmd)
        if progress is not None and (k % report_every == 0 or k == n_cycles - 1):
            progress(k + 1, n_cycles)
        k += 1
    return SimulationResult(n_cycles, q, dq, counts, 0 if blocks is None else blocks.cycles_done)


def _count_statuses(block: CycleBlock, counts: dict[str, int]) -> None:
    """Add the block's statuses to `counts`, new ones in the order they first occur (as the
    per-record loop adds them)."""
    codes = block.status[: block.count]
    found, first, seen = np.unique(codes, return_index=True, return_counts=True)
    for i in np.argsort(first):
        name = block.status_names[int(found[i])]
        counts[name] = counts.get(name, 0) + int(seen[i])


def _joints(planner: Planner) -> int:
    model = getattr(planner, "model", None)
    return int(getattr(model, "n", -1))


def cycles_for_duration(scenario: Scenario, seconds: float) -> int:
    return math.floor(seconds / scenario.dt + 1e-9)
