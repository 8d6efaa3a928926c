"""What every planner shares: the cycle input, the Planner protocol and the
common cycle (model update → bounds → constraint rows →
velocity solve → record) that concrete planners specialise.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from planner.errors import InvalidStateError, ScenarioError, SolverError
from planner.planners.cycle_record import CycleRecord, Status
from planner.robot.frames import IDENTITY_POSE, pose_rotation_translation
from planner.robot.model import JointLimits, Kinematics, RobotModel
from planner.robot.velocity_bounds import VelocityBounds, velocity_bounds
from planner.safety.rows import ConstraintRows
from planner.world.scenario import Scenario
from planner.world.scenario_schema import ACCEL_BANDS

FloatArray = NDArray[np.float64]

_IDENTITY_BYTES = IDENTITY_POSE.tobytes()
_EYE3 = np.eye(3)
_ZERO3 = np.zeros(3)
_EYE3.flags.writeable = False
_ZERO3.flags.writeable = False


@dataclass
class CycleInput:
    """The measured state and the reference for one control cycle.

    `x_ref` is x_ref(t_{k+1}) and `xdot_ref` its rate, both in the world frame
    (m, m/s); `base_pose` the platform pose in the world frame (xyz + quat xyzw).
    """

    t: float
    index: int
    q: FloatArray
    dq: FloatArray
    x_ref: FloatArray
    xdot_ref: FloatArray
    base_pose: FloatArray = field(default_factory=lambda: IDENTITY_POSE.copy())


@dataclass
class CycleContext:
    """What the common cycle computed before the velocity solve (robot-base frame)."""

    inp: CycleInput
    kin: Kinematics
    bounds: VelocityBounds
    xdot_task: FloatArray
    rows: ConstraintRows
    base_R: FloatArray
    base_p: FloatArray


@dataclass
class VelocitySolution:
    dq: FloatArray
    status: Status
    iterations: int = 0
    residual: float = 0.0
    active: list[int] = field(default_factory=list)
    kinetic_energy: float | None = None
    lower: FloatArray | None = None
    upper: FloatArray | None = None
    """The bounds the solved QP used when they differ from Ω± (a fallback dropped a limit)."""


class CycleConstraint(Protocol):
    """A constraint family that adds rows every cycle (collision dampers, …)."""

    def rows(self, model: RobotModel, kin: Kinematics, base_pose: FloatArray) -> ConstraintRows: ...


@runtime_checkable
class Planner(Protocol):
    """A velocity-level planner, called once per control cycle."""

    name: str
    solver_name: str

    def step(self, inp: CycleInput) -> CycleRecord: ...

    def reset(self) -> None: ...

    def settings(self) -> dict[str, Any]: ...


def _check_vector(name: str, value: FloatArray, n: int) -> FloatArray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise InvalidStateError(name, f"expected shape ({n},), got {arr.shape}")
    return arr


_F64 = np.dtype(np.float64)


def _check_inputs(inp: CycleInput, n: int) -> tuple[FloatArray, ...]:
    """q, q̇, x_ref, ẋ_ref, base pose as float arrays; one finiteness test for all (the
    per-field message only on the failure path)."""
    q, dq, x_ref, xdot_ref, pose = inp.q, inp.dq, inp.x_ref, inp.xdot_ref, inp.base_pose
    arrays: tuple[FloatArray, ...]
    if (
        # the usual cycle: float64 vectors of the right sizes, which np.asarray would return as
        # they are; the general path below costs ~3 µs a cycle in generator and call overhead
        type(q) is np.ndarray
        and type(dq) is np.ndarray
        and type(x_ref) is np.ndarray
        and type(xdot_ref) is np.ndarray
        and type(pose) is np.ndarray
        and q.dtype == _F64
        and dq.dtype == _F64
        and x_ref.dtype == _F64
        and xdot_ref.dtype == _F64
        and pose.dtype == _F64
        and q.shape == (n,)
        and dq.shape == (n,)
        and x_ref.shape == (3,)
        and xdot_ref.shape == (3,)
        and pose.shape == (7,)
    ):
        arrays = (q, dq, x_ref, xdot_ref, pose)
    else:
        arrays = (
            _check_vector("q", q, n),
            _check_vector("dq", dq, n),
            _check_vector("x_ref", x_ref, 3),
            _check_vector("xdot_ref", xdot_ref, 3),
            _check_vector("base_pose", pose, 7),
        )
    # one finiteness test for all: a NaN or inf anywhere makes the sum non-finite (a sum of
    # finite entries that overflows only sends the check down the per-field path, which then
    # finds nothing); plain floats cost a third of a compiled call with five array arguments
    a, b, c, d, e = arrays
    if not math.isfinite(
        sum(a.tolist()) + sum(b.tolist()) + sum(c.tolist()) + sum(d.tolist()) + sum(e.tolist())
    ):
        for name, arr in zip(("q", "dq", "x_ref", "xdot_ref", "base_pose"), arrays, strict=True):
            if not np.all(np.isfinite(arr)):
                raise InvalidStateError(name, f"contains NaN or inf: {arr.tolist()}")
    return arrays


@dataclass(frozen=True)
class CycleSettings:
    """The settings every planner's common cycle shares (see VelocityPlannerBase)."""

    kp: float = 2.0
    braking_bounds: bool = True
    braking_margin_s: float = 0.0
    accel_band: str = "measured"

    def __post_init__(self) -> None:
        if self.accel_band not in ACCEL_BANDS:
            raise ScenarioError(
                "controller.accel_band",
                f"must be one of {', '.join(ACCEL_BANDS)}, got {self.accel_band!r}",
            )

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, overrides: dict[str, Any], accel_band: str = "measured"
    ) -> CycleSettings:
        """The scenario's `[controller]` values; keys in `overrides` win and are removed.

        `accel_band` is the planner's own default, used when the scenario does not set one."""
        c = scenario.controller
        band = c.accel_band if c.accel_band is not None else accel_band
        return cls(
            kp=overrides.pop("kp", c.kp),
            braking_bounds=overrides.pop("braking_bounds", c.braking_bounds),
            braking_margin_s=overrides.pop("braking_margin_s", c.braking_margin_s),
            accel_band=str(overrides.pop("accel_band", band)),
        )


class VelocityPlannerBase:
    """The common cycle. Subclasses implement `solve_velocity(ctx)`.

    `kp` (1/s) is the task-space position feedback, in the base frame:
    ẋ_task = ẋ_ref + kp (x_ref(t_k) − x_k) with x_ref(t_k) ≈ x_ref(t_{k+1}) − ẋ_ref Δt.
    `constraints` add rows A q̇ ≤ B; with `use_constraint_rows=False` they are still
    evaluated for the record (distances) but their rows are not given to the solver
    (the baselines, which ignore obstacles, still log their clearance).
    """

    name = "base"
    solver_name = "none"

    def __init__(
        self,
        model: RobotModel,
        limits: JointLimits,
        dt: float,
        cycle: CycleSettings | None = None,
        constraints: list[CycleConstraint] | None = None,
        use_constraint_rows: bool = True,
    ) -> None:
        cycle = cycle or CycleSettings()
        self.model = model
        self.limits = limits
        self.dt = float(dt)
        self.kp = float(cycle.kp)
        self.braking_bounds = bool(cycle.braking_bounds)
        self.braking_margin_s = float(cycle.braking_margin_s)
        self.accel_band = cycle.accel_band
        self._last_command: FloatArray | None = None
        """The command of the previous cycle (the acceleration band's anchor with
        `accel_band = "command"`); None before the first cycle of a run."""
        self.constraints = list(constraints or [])
        self.use_constraint_rows = use_constraint_rows

    def reset(self) -> None:
        """Forget warm-start state and the constraints' memory (a new run)."""
        self._last_command = None
        for c in self.constraints:
            reset = getattr(c, "reset", None)
            if callable(reset):
                reset()

    def settings(self) -> dict[str, Any]:
        return {
            "kp": self.kp,
            "braking_bounds": self.braking_bounds,
            "braking_margin_s": self.braking_margin_s,
            "accel_band": self.accel_band,
            "collision_rows": self.use_constraint_rows and bool(self.constraints),
        }

    # -- the cycle ---------------------------------------------------------------
    def prepare(self, inp: CycleInput) -> CycleContext:
        q, dq, x_ref, xdot_ref, pose = _check_inputs(inp, self.model.n)
        kin = self.model.kinematics(q)
        if pose.tobytes() == _IDENTITY_BYTES:  # the platform on its nominal pose
            R, p = _EYE3, _ZERO3
            x_ref_base, xdot_ref_base = x_ref, xdot_ref
        else:
            R, p = pose_rotation_translation(pose)
            x_ref_base = R.T @ (x_ref - p)
            xdot_ref_base = R.T @ xdot_ref
        # x_ref is the target at t_{k+1}; the feedback compares the arm with the reference at
        # t_k (x_ref(t_{k+1}) − ẋ_ref Δt, first order), so the arm neither leads nor lags by a cycle
        # (in plain floats: the same IEEE operations element by element as the array expression
        # ẋ_ref + kp (x_ref − ẋ_ref Δt − x), without five numpy calls on 3-vectors)
        xr, xd, x = x_ref_base.tolist(), xdot_ref_base.tolist(), kin.x.tolist()
        kp, dt = self.kp, self.dt
        xdot_task = np.array(
            [
                xd[0] + kp * (xr[0] - xd[0] * dt - x[0]),
                xd[1] + kp * (xr[1] - xd[1] * dt - x[1]),
                xd[2] + kp * (xr[2] - xd[2] * dt - x[2]),
            ]
        )
        bounds = velocity_bounds(
            q,
            dq,
            self.limits,
            self.dt,
            self.braking_bounds,
            self.braking_margin_s,
            self._band_anchor(),
        )
        rows = self._constraint_rows(kin, pose)
        return CycleContext(inp, kin, bounds, xdot_task, rows, R, p)

    def _band_anchor(self) -> FloatArray | None:
        """The acceleration band's centre: the previous command (servo-aware), or None for the
        measured velocity (the paper's form, and the first cycle of a run)."""
        if self.accel_band == "command":
            return self._last_command
        return None

    def _constraint_rows(self, kin: Kinematics, pose: FloatArray) -> ConstraintRows:
        if not self.constraints:
            return ConstraintRows(np.zeros((0, self.model.n)), np.zeros(0))
        parts = [c.rows(self.model, kin, pose) for c in self.constraints]
        if len(parts) == 1:
            return parts[0]
        return ConstraintRows(
            np.vstack([r.G for r in parts]),
            np.concatenate([r.h for r in parts]),
            np.concatenate([r.distances for r in parts]),
            [s for r in parts for s in r.points],
            [s for r in parts for s in r.obstacles],
            min(r.min_clearance for r in parts),
        )

    def solve_velocity(self, ctx: CycleContext) -> VelocitySolution:
        raise NotImplementedError

    def step(self, inp: CycleInput) -> CycleRecord:
        ctx = self.prepare(inp)
        t0 = time.perf_counter()
        try:
            sol = self.solve_velocity(ctx)
        except SolverError:
            # a solver failure the planner could not recover from: the cycle is logged as
            # `error` with the braking command below, and the loop goes on
            sol = VelocitySolution(np.full(self.model.n, np.nan), "error")
        solve_time = time.perf_counter() - t0
        dq_cmd = sol.dq
        status = sol.status
        # a NaN or inf entry makes the sum non-finite either way; the sum of the list costs a
        # fifth of ndarray.sum (the two differ only for finite entries summing past 1e308)
        if not math.isfinite(sum(dq_cmd.tolist())):
            # never hand a NaN to the servos: hold the safest command the bounds allow
            dq_cmd = np.clip(np.zeros(self.model.n), ctx.bounds.lower, ctx.bounds.upper)
            status = "error"
        self._last_command = dq_cmd
        M = ctx.kin.M
        ke = (
            sol.kinetic_energy
            if sol.kinetic_energy is not None
            else float(0.5 * dq_cmd @ M @ dq_cmd)
        )
        G = ctx.rows.G if self.use_constraint_rows else np.zeros((0, self.model.n))
        h = ctx.rows.h if self.use_constraint_rows else np.zeros(0)
        return CycleRecord(
            t=float(inp.t),
            index=int(inp.index),
            q=ctx.kin.q,
            dq=np.asarray(inp.dq, dtype=float),
            dq_cmd=dq_cmd,
            lower=ctx.bounds.lower if sol.lower is None else sol.lower,
            upper=ctx.bounds.upper if sol.upper is None else sol.upper,
            x=ctx.kin.x if ctx.base_R is _EYE3 else ctx.base_R @ ctx.kin.x + ctx.base_p,
            x_ref=np.asarray(inp.x_ref, dtype=float),
            xdot_ref=np.asarray(inp.xdot_ref, dtype=float),
            xdot_task=ctx.xdot_task,
            a_rows=G,
            b=h,
            distances=ctx.rows.distances,
            distance_points=ctx.rows.points,
            distance_obstacles=ctx.rows.obstacles,
            active=sol.active,
            iterations=sol.iterations,
            residual=sol.residual,
            solve_time=solve_time,
            status=status,
            kinetic_energy=ke,
            base_pose=np.asarray(inp.base_pose, dtype=float),
            min_clearance=ctx.rows.min_clearance,
        )
