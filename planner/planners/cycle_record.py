"""One plain record per control cycle, and the sink the planner hands it to.

The `planner` package does no file I/O: a simulator or controller loop passes
each `CycleRecord` to a `CycleSink` (birm_logs provides the MCAP one). Field
names match the `birm.Cycle` protobuf message in `schemas/birm/cycle.proto`.
All values SI: s, rad (m for the prismatic joint 3), rad/s, m, J.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from planner.version import __version__

FloatArray = NDArray[np.float64]
Status = Literal["ok", "relaxed", "infeasible", "error"]
STATUSES: tuple[Status, ...] = ("ok", "relaxed", "infeasible", "error")
PlanStatus = Literal["ok", "none", "stale", "failed"]
PLAN_STATUSES: tuple[PlanStatus, ...] = ("ok", "none", "stale", "failed")
"""A plan layer's state at one cycle (planner/planners/ke_plan.py PlanView); "" in a record of a
planner without one."""


def _zeros(n: int) -> FloatArray:
    return np.zeros(n)


@dataclass
class CycleRecord:
    """Everything needed to rebuild one cycle's QP exactly (with the logged model).

    `active` convention: i = lower bound Ω⁻ of joint i active, n + i = upper bound
    Ω⁺ of joint i active, 2n + r = row r of `a_rows` active (n: the URDF's joint count).
    `a_rows` is (j, n); `b`, `distances`, `distance_points`, `distance_obstacles`
    have one entry per damper row / measured distance pair (j entries).
    `x`, `x_ref` are in the world (bridge) frame; `xdot_ref` in the world frame,
    `xdot_task` (the exact right-hand side of J q̇ = ẋ that was solved) in the
    robot-base frame. `base_pose` = platform position xyz (m) + quaternion xyzw,
    world frame.
    """

    t: float
    index: int
    q: FloatArray
    dq: FloatArray
    # what a planner adds: empty in a measured-only record (a field robot's, a user's loop)
    dq_cmd: FloatArray = field(default_factory=lambda: _zeros(0))
    lower: FloatArray = field(default_factory=lambda: _zeros(0))
    upper: FloatArray = field(default_factory=lambda: _zeros(0))
    x: FloatArray = field(default_factory=lambda: _zeros(0))
    x_ref: FloatArray = field(default_factory=lambda: _zeros(0))
    """The task-space reference; empty when the loop tracks none (tracking error undefined)."""
    xdot_ref: FloatArray = field(default_factory=lambda: _zeros(0))
    xdot_task: FloatArray = field(default_factory=lambda: _zeros(0))
    a_rows: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    b: FloatArray = field(default_factory=lambda: _zeros(0))
    distances: FloatArray = field(default_factory=lambda: _zeros(0))
    distance_points: list[str] = field(default_factory=list)
    distance_obstacles: list[str] = field(default_factory=list)
    active: list[int] = field(default_factory=list)
    iterations: int = 0
    residual: float = 0.0
    solve_time: float = 0.0
    status: Status | Literal["unspecified"] = "unspecified"
    """The solver's verdict; ``unspecified`` for a cycle no solver ran (a measured-only record,
    a user's own loop): such cycles have no solver statistics."""
    kinetic_energy: float = 0.0
    base_pose: FloatArray = field(
        default_factory=lambda: np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    )
    min_clearance: float = float("inf")
    """Smallest robot↔bridge distance of this cycle over all pairs (m), inf if none measured."""
    plan_velocity: FloatArray = field(default_factory=lambda: _zeros(0))
    """u, the velocity the cycle layer of a two-layer planner (`ke-plan`) was pulled toward
    (rad/s; m/s for a prismatic joint); NaN when it had no usable plan; empty for a planner
    without a plan layer."""
    plan_version: int = 0
    """The plan followed (1, 2, … in the order plans were made); 0: none."""
    plan_status: str = ""
    """`ok` / `none` / `stale` / `failed` (planner/planners/ke_plan.py); empty without a plan
    layer."""
    plan_events: list[str] = field(default_factory=list)
    """Re-plan attempts that finished in this cycle, one JSON object each (a recorder writes
    them as events, not as cycle fields)."""


@dataclass(frozen=True, kw_only=True)
class RunInfo:
    """What a log carries once: the model, the scenario and the settings of the run.

    Only the robot is required (``urdf``, ``dt``, ``limits``; ``ee_frame`` if not ``ee``): the
    planner's fields (planner, solver, scenario, bridge, d_s, δ, settings) are optional, for a
    log of a loop that is not a birm planner (a field robot, a user's own controller)."""

    urdf: str
    """The robot's URDF text; its moving joints, in pinocchio's order, are the order of q."""
    dt: float
    """The control period (s): the nominal spacing of the cycles' stamps."""
    limits: dict[str, list[float]]
    """`q_min`, `q_max`, `dq_max`, `ddq_max` per joint: rad, rad/s, rad/s² (m, m/s, m/s² for
    a prismatic joint)."""
    ee_frame: str = "ee"
    planner: str = ""
    solver: str = ""
    obstacles: list[dict[str, object]] = field(default_factory=list)
    """`{"name": str, "vertices": [[x, y, z], ...]}` in the world frame, metres."""
    d_s: float | None = None
    """Safety distance (m) of the planner's collision rows; None without a birm planner."""
    delta: float | None = None
    """Damper gain δ (1/s) of the collision rows; None without a birm planner."""
    scenario: str = ""
    scenario_toml: str = ""
    software_version: str = field(default_factory=lambda: __version__)
    settings: dict[str, object] = field(default_factory=dict)
    """Planner and solver settings (tolerances, gains), JSON-serialisable."""
    source: str = "planner"
    """What made the log: ``planner`` (a birm planner's loop, every cycle field written) or
    ``field`` (measurements brought in by ``birm import``: the cycles carry only what was
    measured, the planner's fields are absent)."""


class CycleSink(Protocol):
    """Where a planner loop puts each cycle (an MCAP recorder, a list, a live view)."""

    def write(self, record: CycleRecord) -> None: ...


class ListSink:
    """Keeps the records in memory (tests, notebooks)."""

    def __init__(self) -> None:
        self.records: list[CycleRecord] = []

    def write(self, record: CycleRecord) -> None:
        self.records.append(record)
