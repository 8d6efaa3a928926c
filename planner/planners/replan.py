"""Online re-planning for `ke-plan`: a new path-layer plan from the measured state when the
world has moved away from what the current plan assumed (platform drift, a disturbance).

When: at most every `period_s`, and only if the platform pose moved more than
`pose_tolerance_m` from the plan's, or a joint is more than `joint_tolerance` from the plan's
position. A nominal run therefore keeps its first plan.

Where (`mode`):
- `"sync"` — in the cycle that asks, before its QP: deterministic, so a simulation or a
  closed-loop replay gives the same log every time (the default: every run of this project is
  a simulation or a replay). The cycle that re-plans is slow; its record says so.
- `"thread"` — a worker thread; the cycle never waits, it uses the newest finished plan. The
  worker holds the interpreter lock while it runs Python code, and a cycle that wants the lock
  back (after its sleep, and after each compiled kernel or daqp call, which release it) waits
  up to the interpreter's switch interval for it: CPython's 5 ms gave busy cycles a p99 of
  5.4 ms (tests/benchmarks/RESULTS.md). While the worker lives the switch interval is
  `thread_switch_interval_s` (restored by `close()`). That bounds the wait only while the worker
  runs: on a loaded machine the OS can preempt the worker while it holds the lock, and the cycle
  then waits until the worker is scheduled again (measured beside a CPU-bound Python worker at
  load 15–19, median over 380 paced cycles: the cycle started 11–13 ms later than with no worker
  at CPython's 5 ms, still 3–9 ms later at 1 ms or 0.25 ms; beside the same worker in a process,
  no later at all).
- `"process"` — a worker process (its own interpreter: nothing the worker does can delay a
  cycle); the plan comes back as arrays. What a live controller should use.

Under drift the plan does not assume the platform stands still: the re-planner measures the
platform's rate over the last `rate_window_s` (from the poses the cycles see) and the plan
assumes that rate for `prediction_s`, then the pose reached (path_plan.PathPlan.pose_at). The
plan then moves the arm toward where the bridge will be instead of absorbing the drift cycle by
cycle in whichever joint is cheapest at that moment — on Bridge-I that is joint 5, which then
cannot be stopped within its acceleration limit before it winds to its limit at ±π (measured:
seed 1 at 0.1 m drift, 33 mm and 880 relaxed cycles with a standing-platform plan). Whether
the world moved away from the plan is judged against the pose the plan predicted for now.

A plan is accepted only when it follows the path (`accept_task_error_m` at the nodes from
`accept_after_s` on: an offset at the start can take the arm's acceleration limit a few
seconds to take up, the cycle layer tracks the path meanwhile) and keeps
the bridge at least `accept_clearance_m` away; otherwise the previous plan stays. When the
world has been away from the plan for longer than `max_age_s` without a new plan arriving, the
plan is `stale` (or `failed`, if the newest attempt failed) and the cycle runs the paper's QP
alone — the hard bounds and damper rows never depend on the plan, so this is safe.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import sys
import threading
from collections import deque
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.planners.base import CycleInput
from planner.planners.ke_plan import PlanView
from planner.planners.path_plan import PathPlan, PathPlanner, PathPlanSettings
from planner.planners.plan_tracking_kernel import plan_deviation
from planner.robot.platform_motion import ZERO_RATE, pose_rate

FloatArray = NDArray[np.float64]

REPLAN_MODES = ("off", "sync", "thread", "process")


@dataclass(frozen=True)
class ReplanSettings:
    mode: str = "sync"
    period_s: float = 2.0
    """Shortest time between two re-plan requests (s): the path layer's node spacing."""
    pose_tolerance_m: float = 0.005
    """Platform displacement (m; heading × 1 m) from the plan's pose that asks for a new plan."""
    joint_tolerance: float = 0.05
    """Joint deviation from the plan (rad; m for a prismatic joint) that asks for a new plan
    (a nominal Bridge-I run stays within 0.02 of its plan)."""
    max_age_s: float = 10.0
    """How long (s) a plan is still followed after the world moved away from it."""
    iterations: int = 6
    """SQP iterations per re-plan, warm-started from the current plan."""
    accept_task_error_m: float = 0.005
    accept_after_s: float = 6.0
    accept_clearance_m: float = 0.05
    rate_window_s: float = 1.0
    """The platform's rate is measured over this long (s)."""
    prediction_s: float = 10.0
    """How long (s) a plan assumes the measured platform rate to last (0: a standing platform)."""
    thread_switch_interval_s: float = 2.5e-4
    """`thread` mode: the interpreter's switch interval (sys.setswitchinterval) while the worker
    lives, i.e. the longest a cycle waits for the lock the worker holds (module docstring)."""

    def __post_init__(self) -> None:
        if self.mode not in REPLAN_MODES:
            raise ValueError(f"replan mode must be one of {', '.join(REPLAN_MODES)}")

    @classmethod
    def from_settings(cls, overrides: dict[str, Any]) -> ReplanSettings:
        """From `overrides` keys `replan` (the mode) and `replan_<field>`; used keys removed."""
        values: dict[str, Any] = {}
        if "replan" in overrides:
            values["mode"] = str(overrides.pop("replan"))
        for name in cls.__dataclass_fields__:
            key = f"replan_{name}"
            if key in overrides:
                values[name] = overrides.pop(key)
        return replace(cls(), **values)


@dataclass(frozen=True)
class ReplanEvent:
    """One finished re-plan attempt (what the log's event channel carries)."""

    t_request: float
    """Cycle time (s) of the state it planned from."""
    t_done: float
    """Cycle time (s) at which the cycle layer first saw the result."""
    version: int
    """The new plan's version, 0 when rejected."""
    accepted: bool
    reason: str
    """Why it was asked for (`pose`, `joints`) and, if rejected, why."""
    solve_time_s: float
    iterations: int
    task_error_max_m: float
    clearance_min_m: float


@dataclass(frozen=True)
class _Request:
    t: float
    q: FloatArray
    dq: FloatArray
    base_pose: FloatArray
    warm: PathPlan
    iterations: int
    base_rate: FloatArray
    prediction_s: float


_LOCAL = threading.local()


def _worker_init(scenario_text: str, urdf_text: str, settings: dict[str, Any]) -> None:
    """Builds the worker's own path planner (pinocchio data is not shared between threads)."""
    from planner.world.scenario import parse_scenario

    scenario = parse_scenario(scenario_text, urdf_text=urdf_text)
    _LOCAL.planner = PathPlanner.from_scenario(scenario, PathPlanSettings(**settings))


def _plan(planner: PathPlanner, req: _Request) -> PathPlan:
    return planner.plan(
        req.t,
        req.q,
        req.dq,
        req.base_pose,
        req.warm,
        req.iterations,
        req.base_rate,
        req.prediction_s,
    )


def _worker_plan(req: _Request) -> PathPlan:
    return _plan(_LOCAL.planner, req)


def _pose_distance(a: FloatArray, b: FloatArray) -> float:
    """Translation plus the rotation angle × 1 m between two poses (xyz + quat xyzw); in plain
    floats (asked every cycle)."""
    ax, ay, az, *qa = a.tolist()
    bx, by, bz, *qb = b.tolist()
    dot = min(1.0, abs(qa[0] * qb[0] + qa[1] * qb[1] + qa[2] * qb[2] + qa[3] * qb[3]))
    dx, dy, dz = ax - bx, ay - by, az - bz
    return math.sqrt(dx * dx + dy * dy + dz * dz) + 2.0 * math.acos(dot)


class Replanner:
    """A PlanSource that keeps the plan up to date (module docstring)."""

    def __init__(
        self,
        scenario: Any,
        path_planner: PathPlanner,
        initial: PathPlan,
        settings: ReplanSettings | None = None,
    ) -> None:
        self.scenario = scenario
        self.path_planner = path_planner
        self.initial = replace(initial, version=1)
        self.config = settings or ReplanSettings()
        self._path_duration = path_planner.path.duration
        self._executor: cf.Executor | None = None
        self._saved_switch_interval: float | None = None
        self.reset()

    # -- PlanSource ------------------------------------------------------------------
    def reset(self) -> None:
        self.plan = self.initial
        self.version = 1
        self.events: list[ReplanEvent] = []
        self._pending: tuple[cf.Future[PathPlan], _Request, str] | None = None
        self._last_request_t = -float("inf")
        self._last_failed = False
        self._away_since: float | None = None
        """Cycle time at which the world first moved away from the current plan."""
        self._last_t = 0.0
        self._poses: deque[tuple[float, FloatArray]] = deque()
        """(t, pose) of the cycles within `rate_window_s`."""

    def settings(self) -> dict[str, Any]:
        return {"replan": self.config.mode} | {
            f"replan_{k}": v for k, v in asdict(self.config).items() if k != "mode"
        }

    def view(self, inp: CycleInput) -> PlanView:
        s = self.config
        t = float(inp.t)
        self._last_t = t
        if s.mode == "off":
            return PlanView(self.plan, "ok")
        self._remember_pose(t, np.asarray(inp.base_pose, dtype=float))
        self._collect(t)
        reason = self._reason(inp)
        if not reason:
            self._away_since = None
        elif self._away_since is None:
            self._away_since = t
        if reason and self._pending is None and t - self._last_request_t >= s.period_s:
            self._request(inp, reason)
            if not self._reason(inp):  # a synchronous plan arrived in this cycle
                self._away_since = None
        if self._away_since is not None and t - self._away_since > s.max_age_s:
            return PlanView(None, "failed" if self._last_failed else "stale")
        return PlanView(self.plan, "ok")

    def wait_for_pending(self, timeout_s: float) -> bool:
        """Blocks until a pending re-plan is taken (tests, benchmarks; never a cycle). True when
        nothing is pending any more."""
        pending = self._pending
        if pending is None:
            return True
        cf.wait([pending[0]], timeout=timeout_s)
        self._collect(self._last_t)
        return self._pending is None

    def close(self) -> None:
        """Stops the worker (a pending plan is dropped)."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None
        if self._saved_switch_interval is not None:
            sys.setswitchinterval(self._saved_switch_interval)
            self._saved_switch_interval = None

    # -- internals -------------------------------------------------------------------
    def _remember_pose(self, t: float, pose: FloatArray) -> None:
        poses = self._poses
        if poses and t <= poses[-1][0]:
            poses.clear()  # time went back: a new run without reset
        poses.append((t, pose.copy()))
        while len(poses) > 2 and t - poses[1][0] >= self.config.rate_window_s:
            poses.popleft()

    def _base_rate(self) -> FloatArray:
        if len(self._poses) < 2:
            return ZERO_RATE
        (t0, p0), (t1, p1) = self._poses[0], self._poses[-1]
        return pose_rate(p0, p1, t1 - t0)

    def _reason(self, inp: CycleInput) -> str:
        s, plan = self.config, self.plan
        t = float(inp.t)
        if t >= self._path_duration:
            return ""
        if _pose_distance(np.asarray(inp.base_pose, float), plan.pose_at(t)) > s.pose_tolerance_m:
            return "pose"
        q = np.asarray(inp.q, dtype=float)
        if q.shape != plan.q.shape[1:]:
            raise ValueError(f"q has shape {q.shape}, the plan's joints {plan.q.shape[1:]}")
        if plan_deviation(plan.q, plan.v, plan.t0, plan.h, t, q) > s.joint_tolerance:
            return "joints"
        return ""

    def _request(self, inp: CycleInput, reason: str) -> None:
        req = _Request(
            float(inp.t),
            np.array(inp.q, dtype=float),
            np.array(inp.dq, dtype=float),
            np.array(inp.base_pose, dtype=float),
            self.plan,
            self.config.iterations,
            self._base_rate(),
            self.config.prediction_s,
        )
        self._last_request_t = req.t
        if self.config.mode == "sync":
            future: cf.Future[PathPlan] = cf.Future()
            try:
                future.set_result(_plan(self.path_planner, req))
            except Exception as exc:  # a failed plan is an event, never a failed cycle
                future.set_exception(exc)
            self._pending = (future, req, reason)
            self._collect(req.t)
            return
        self._pending = (self._worker().submit(_worker_plan, req), req, reason)

    def _worker(self) -> cf.Executor:
        if self._executor is None:
            args = (
                self.scenario.source_text,
                self.scenario.urdf_text,
                self.path_planner.settings.as_dict(),
            )
            if self.config.mode == "process":
                self._executor = cf.ProcessPoolExecutor(
                    1,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=_worker_init,
                    initargs=args,
                )
            else:
                self._saved_switch_interval = sys.getswitchinterval()
                sys.setswitchinterval(
                    min(self._saved_switch_interval, self.config.thread_switch_interval_s)
                )
                self._executor = cf.ThreadPoolExecutor(
                    1, thread_name_prefix="ke-plan", initializer=_worker_init, initargs=args
                )
        return self._executor

    def _collect(self, t: float) -> None:
        """Takes a finished plan (never waits for one)."""
        pending = self._pending
        if pending is None or not pending[0].done():
            return
        future, req, reason = pending
        self._pending = None
        s = self.config
        try:
            plan = future.result()
        except Exception as exc:
            self._reject(req, t, f"{reason}: error {type(exc).__name__}: {exc}", None)
            return
        settled = plan.task_error_m[int(np.ceil(s.accept_after_s / plan.h - 1e-9)) :]
        error = float(settled.max()) if settled.size else 0.0
        if error > s.accept_task_error_m:
            self._reject(req, t, f"{reason}: task error {error:.4f} m", plan)
            return
        if plan.clearance_min_m < s.accept_clearance_m:
            self._reject(req, t, f"{reason}: clearance {plan.clearance_min_m:.4f} m", plan)
            return
        self.version += 1
        self.plan = replace(plan, version=self.version)
        self._last_failed = False
        self._event(req, t, self.version, True, reason, plan)

    def _reject(self, req: _Request, t: float, reason: str, plan: PathPlan | None) -> None:
        self._last_failed = True
        self._event(req, t, 0, False, reason, plan)

    def _event(
        self, req: _Request, t: float, version: int, ok: bool, reason: str, plan: PathPlan | None
    ) -> None:
        self.events.append(
            ReplanEvent(
                req.t,
                t,
                version,
                ok,
                reason,
                float("nan") if plan is None else plan.solve_time_s,
                0 if plan is None else plan.iterations,
                float("nan") if plan is None else plan.task_error_max_m,
                float("nan") if plan is None else plan.clearance_min_m,
            )
        )
