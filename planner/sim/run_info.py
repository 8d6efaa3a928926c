"""The run description a log carries once (RunInfo), built from a scenario and a planner."""

from __future__ import annotations

from typing import Any

from planner.planners.base import Planner
from planner.planners.cycle_record import RunInfo
from planner.version import __version__
from planner.world.scenario import Scenario


def software_version() -> str:
    return __version__


def scenario_fields(scenario: Scenario) -> dict[str, Any]:
    """The RunInfo fields a scenario fixes: the robot, Δt, the limits, the bridge, the safety
    settings and the scenario itself (a field log imported on a scenario shares them)."""
    return {
        "ee_frame": scenario.ee_frame,
        "dt": scenario.dt,
        "limits": scenario.limits.as_dict(),
        "obstacles": [{"name": m.name, "vertices": m.vertices.tolist()} for m in scenario.bridge],
        "d_s": scenario.safety.d_s,
        "delta": scenario.safety.delta,
        "scenario": scenario.name,
        "scenario_toml": scenario.source_text,
        "urdf": scenario.urdf_text,
    }


def run_info_for(
    scenario: Scenario, planner: Planner, extra: dict[str, object] | None = None
) -> RunInfo:
    settings: dict[str, object] = dict(planner.settings())
    settings.update(extra or {})
    return RunInfo(
        planner=planner.name,
        solver=planner.solver_name,
        software_version=software_version(),
        settings=settings,
        **scenario_fields(scenario),
    )
