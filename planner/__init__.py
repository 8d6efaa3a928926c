"""planner: the BIRM's kinetic-energy-optimal velocity planner, pure computation (no file I/O).

The stable names a user needs, importable from `planner` itself::

    load_scenario(name_or_path) -> Scenario
    make_planner(name, scenario, model=None, **settings) -> Planner  # .step(CycleInput(...))
    run_info_for(scenario, planner) -> RunInfo
    simulate(scenario, planner, sink, ...) -> SimulationResult

They are loaded on first use, so importing a small part of the package (its errors, say) does not
load the model, the solvers and the compiled kernels.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.planners.base import CycleInput
    from planner.planners.registry import make_planner
    from planner.sim.run_info import run_info_for
    from planner.sim.simulator import simulate
    from planner.world.scenario import load_scenario

_EXPORTS = {
    "CycleInput": "planner.planners.base",
    "load_scenario": "planner.world.scenario",
    "make_planner": "planner.planners.registry",
    "run_info_for": "planner.sim.run_info",
    "simulate": "planner.sim.simulator",
}

__all__ = ["CycleInput", "load_scenario", "make_planner", "run_info_for", "simulate"]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'planner' has no attribute {name!r}")
