"""Scenarios: the bridge, the path, the limits, Δt, the controller and the
platform disturbance of one run, as a TOML file a user can copy and edit.

Built-in scenarios live in `planner/world/scenarios/NAME.toml` and carry a comment
on every value the paper does not give. `load_scenario("bridge-i")` takes a
built-in name or a path to a TOML file.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.errors import ScenarioError
from planner.robot.model import JointLimits, RobotModel, default_urdf_text
from planner.world.bridge import BridgeMember, build_bridge
from planner.world.path import WaypointPath
from planner.world.toml_values import toml_number

FloatArray = NDArray[np.float64]

BUILTIN_URDF = "builtin:birm"


def builtin_scenario_names() -> list[str]:
    folder = resources.files("planner.world").joinpath("scenarios")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_scenario_text(name: str) -> str:
    if name not in builtin_scenario_names():
        raise ScenarioError(
            "name",
            f"no built-in scenario '{name}' (built-in: {', '.join(builtin_scenario_names())})",
        )
    return (
        resources.files("planner.world")
        .joinpath(f"scenarios/{name}.toml")
        .read_text(encoding="utf-8")
    )


@dataclass(frozen=True)
class ControllerSettings:
    kp: float
    """Task-space position feedback gain (1/s): ẋ_task = ẋ_ref + kp (x_ref − x)."""
    servo_tau: float
    """Time constant (s) of the simulated joints' first-order velocity servo."""
    braking_bounds: bool
    """Use the braking-aware position term in Ω± (True) or the paper's (11a) as is (False)."""
    relax_weight: float
    """Weight (kg·s²/… relative to M) of the task term when tracking is given up for safety."""
    braking_margin_s: float = 0.0
    """Lead time (s) for the servo lag in the braking-aware position bound."""


@dataclass(frozen=True)
class SafetySettings:
    d_s: float
    """Minimum stop distance of the velocity damper (17) (m)."""
    delta: float
    """Damper gain δ (1/s)."""
    influence: float
    """Pairs closer than this (m) get a damper row; farther ones are only measured."""


@dataclass(frozen=True)
class PlatformDrift:
    """Seeded disturbance of the platform pose (section III.C): a smooth random
    lateral offset (m) and heading (rad), band-limited by `period` (s)."""

    lateral_m: float
    heading_rad: float
    period_s: float
    along_m: float = 0.0
    accel_max_mps2: float | None = None
    """Bound on the platform's acceleration (m/s², `planner.world.disturbance`); None: unbounded."""


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    dt: float
    q0: FloatArray
    limits: JointLimits
    path: WaypointPath
    controller: ControllerSettings
    safety: SafetySettings
    drift: PlatformDrift
    bridge: list[BridgeMember]
    urdf_text: str
    ee_frame: str
    source_text: str
    """The TOML text the scenario was read from (logged verbatim)."""
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def cycles(self) -> int:
        return math.floor(self.path.duration / self.dt + 1e-9)

    def model(self) -> RobotModel:
        return RobotModel(self.urdf_text, self.ee_frame)


def _table(data: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    value = data.get(key)
    if not isinstance(value, Mapping):
        raise ScenarioError(key, "table is missing")
    return value


def _number(data: Mapping[str, Any], key: str, where: str, positive: bool = False) -> float:
    return toml_number(data, key, f"{where}{key}", positive)


def _vector(data: Mapping[str, Any], key: str, where: str, n: int) -> FloatArray:
    value = data.get(key)
    if not isinstance(value, list) or len(value) != n:
        raise ScenarioError(f"{where}{key}", f"must be a list of {n} numbers")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{where}{key}", "must be a list of numbers") from exc
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{where}{key}", "must be finite numbers")
    return arr


def parse_scenario(
    text: str, base_dir: Path | None = None, urdf_text: str | None = None
) -> Scenario:
    """Build a Scenario from TOML text; every bad value raises ScenarioError naming its key.

    `urdf_text` overrides the scenario's `robot.urdf` (a log replays with the model it carries)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("<file>", f"not valid TOML: {exc}") from exc

    name = str(data.get("name", "custom"))
    dt = _number(data, "dt", "", positive=True)
    robot = _table(data, "robot")
    urdf_ref = str(robot.get("urdf", BUILTIN_URDF))
    if urdf_text is not None:
        pass
    elif urdf_ref == BUILTIN_URDF:
        urdf_text = default_urdf_text()
    else:
        urdf_path = (base_dir or Path.cwd()) / urdf_ref
        try:
            urdf_text = urdf_path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ScenarioError("robot.urdf", f"cannot read {urdf_path}: {exc.strerror}") from exc
    ee_frame = str(robot.get("ee_frame", "ee"))
    model = RobotModel(urdf_text, ee_frame)
    n = model.n
    q0 = _vector(robot, "q0", "robot.", n)

    lim = _table(data, "limits")
    ddq = _vector(lim, "ddq_max", "limits.", n)
    if np.any(ddq <= 0):
        raise ScenarioError("limits.ddq_max", "must be > 0")
    q_min, q_max, dq_max = model.urdf_limits()
    if "q_min" in lim:
        q_min = _vector(lim, "q_min", "limits.", n)
    if "q_max" in lim:
        q_max = _vector(lim, "q_max", "limits.", n)
    if "dq_max" in lim:
        dq_max = _vector(lim, "dq_max", "limits.", n)
    if np.any(q_max <= q_min):
        raise ScenarioError("limits.q_max", "must exceed q_min for every joint")
    if np.any(dq_max <= 0):
        raise ScenarioError("limits.dq_max", "must be > 0")
    limits = JointLimits(q_min, q_max, dq_max, ddq)
    if np.any(q0 < q_min) or np.any(q0 > q_max):
        raise ScenarioError("robot.q0", "lies outside the joint position limits")

    p = _table(data, "path")
    waypoints = p.get("waypoints")
    if not isinstance(waypoints, list):
        raise ScenarioError("path.waypoints", "must be a list of [x, y, z] points")
    try:
        wp = np.array(waypoints, dtype=float)
        durations = np.array(p.get("durations", []), dtype=float)
    except (TypeError, ValueError) as exc:
        raise ScenarioError("path", "waypoints and durations must be numbers") from exc
    path = WaypointPath(
        wp,
        durations,
        _number(p, "hold_start", "path.") if "hold_start" in p else 0.0,
        _number(p, "hold_end", "path.") if "hold_end" in p else 0.0,
    )

    c = _table(data, "controller")
    controller = ControllerSettings(
        kp=_number(c, "kp", "controller."),
        servo_tau=_number(c, "servo_tau", "controller.", positive=True),
        braking_bounds=bool(c.get("braking_bounds", True)),
        relax_weight=_number(c, "relax_weight", "controller.", positive=True)
        if "relax_weight" in c
        else 1.0e4,
        braking_margin_s=_number(c, "braking_margin_s", "controller.")
        if "braking_margin_s" in c
        else 0.0,
    )
    if controller.kp < 0:
        raise ScenarioError("controller.kp", "must be ≥ 0")

    s = _table(data, "safety")
    safety = SafetySettings(
        d_s=_number(s, "d_s", "safety."),
        delta=_number(s, "delta", "safety.", positive=True),
        influence=_number(s, "influence", "safety.", positive=True),
    )
    if safety.d_s < 0:
        raise ScenarioError("safety.d_s", "must be ≥ 0 m")

    d = data.get("platform", {})
    if not isinstance(d, Mapping):
        raise ScenarioError("platform", "must be a table")
    drift = PlatformDrift(
        lateral_m=_number(d, "drift_lateral_m", "platform.") if "drift_lateral_m" in d else 0.0,
        heading_rad=_number(d, "drift_heading_rad", "platform.")
        if "drift_heading_rad" in d
        else 0.0,
        period_s=_number(d, "drift_period_s", "platform.", positive=True)
        if "drift_period_s" in d
        else 20.0,
        along_m=_number(d, "drift_along_m", "platform.") if "drift_along_m" in d else 0.0,
        accel_max_mps2=_number(d, "drift_accel_max_mps2", "platform.", positive=True)
        if "drift_accel_max_mps2" in d
        else None,
    )
    if drift.lateral_m < 0 or drift.heading_rad < 0 or drift.along_m < 0:
        raise ScenarioError("platform", "drift magnitudes must be ≥ 0")

    bridge = build_bridge(_table(data, "bridge"))
    return Scenario(
        name=name,
        description=str(data.get("description", "")),
        dt=dt,
        q0=q0,
        limits=limits,
        path=path,
        controller=controller,
        safety=safety,
        drift=drift,
        bridge=bridge,
        urdf_text=urdf_text,
        ee_frame=ee_frame,
        source_text=text,
        raw=data,
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (`bridge-i`, `bridge-ii`) or a TOML file."""
    text_name = str(name_or_path)
    if text_name in builtin_scenario_names():
        return parse_scenario(builtin_scenario_text(text_name))
    path = Path(name_or_path)
    if not path.exists():
        raise ScenarioError(
            "<file>",
            f"'{text_name}' is neither a built-in scenario ({', '.join(builtin_scenario_names())})"
            " nor an existing TOML file",
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError("<file>", f"cannot read {path}: {exc}") from exc
    return parse_scenario(text, base_dir=path.parent)
