"""`replan = "process"`: the re-plan runs in a worker process, the cycle that asked does not
wait for it, a plan from the worker is followed once it arrives, and plans the worker keeps
failing degrade to the cycle layer flagged `failed`, never blocking a cycle."""

from __future__ import annotations

import itertools
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from planner.planners.cycle_record import CycleRecord, ListSink
from planner.planners.registry import make_planner
from planner.robot.frames import IDENTITY_POSE
from planner.sim.simulator import simulate
from planner.world.scenario import Scenario
from tests.planner.test_ke_plan import _short_scenario

CYCLES = 600
"""12 s of the short path: the platform stands 3 cm off its nominal pose from the start."""


@pytest.fixture(scope="module")
def short() -> Scenario:
    return _short_scenario()


def _run(planner: Any, scenario: Scenario) -> tuple[list[CycleRecord], bool]:
    """The offset run; the pose source (the world, not the planner) waits at cycle 1 for the
    worker's first plan, so the test does not depend on how fast the worker starts. Returns
    the records and whether that plan was still pending when cycle 0 had returned."""
    pose = IDENTITY_POSE.copy()
    pose[1] = 0.03
    pending_after_first_cycle = []

    def poses(k: int, _t: float) -> np.ndarray:
        if k == 1:
            future = planner.source._pending[0]
            pending_after_first_cycle.append(not future.done())
            future.result(timeout=300)
        return pose

    sink = ListSink()
    simulate(scenario, planner, sink, cycles=CYCLES, base_poses=poses)
    return sink.records, pending_after_first_cycle == [True]


def test_process_mode_replans_without_blocking_and_flags_failed_plans(short: Scenario) -> None:
    planner = make_planner("ke-plan", short, replan="process")
    try:
        records, asked_without_waiting = _run(planner, short)
        events = planner.source.events  # type: ignore[attr-defined]
        assert asked_without_waiting
        first = events[0]
        assert first.accepted and first.reason == "pose"
        assert first.t_request == 0.0 and first.t_done == records[1].t
        # cycle 0 ran on the initial plan; the worker's plan is followed from cycle 1 on
        assert records[0].plan_version == 1 and records[1].plan_version == first.version == 2
        assert {r.plan_status for r in records} == {"ok"}
        settled = [(a, b) for a, b in itertools.pairwise(records) if a.t > 10.0]
        assert {b.status for _, b in settled} == {"ok"}
        assert max(np.linalg.norm(b.x - a.x_ref) for a, b in settled) < 1e-3

        # the same worker, now with plans it can never get accepted
        source = planner.source  # type: ignore[attr-defined]
        assert source.wait_for_pending(300.0)
        source.config = replace(source.config, accept_clearance_m=10.0, max_age_s=4.0)
        records, asked_without_waiting = _run(planner, short)
        events = source.events
        assert asked_without_waiting and events and not any(e.accepted for e in events)
        early = [r for r in records if r.t <= 4.0]
        late = [r for r in records if r.t > 4.0 + short.dt]
        assert {r.plan_status for r in early} == {"ok"} and {r.plan_version for r in early} == {1}
        assert late and {r.plan_status for r in late} == {"failed"}
        assert {r.plan_version for r in late} == {0}
        assert all(np.all(np.isnan(r.plan_velocity)) for r in late)
        # the paper's QP alone keeps every bound
        assert all(
            np.all(r.dq_cmd >= r.lower - 1e-9) and np.all(r.dq_cmd <= r.upper + 1e-9)
            for r in records
        )
    finally:
        planner.close()  # type: ignore[attr-defined]
