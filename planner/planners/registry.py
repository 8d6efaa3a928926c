"""Planners by name: the built-in ones (builtin.py) and any added with `register_planner`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from planner.errors import UnknownPlannerError
from planner.planners.base import Planner
from planner.robot.model import RobotModel
from planner.world.scenario import Scenario


@dataclass(frozen=True)
class PlannerSpec:
    name: str
    description: str
    factory: Callable[..., Planner]


_REGISTRY: dict[str, PlannerSpec] = {}


def register_planner(
    name: str, description: str
) -> Callable[[Callable[..., Planner]], Callable[..., Planner]]:
    """Decorator for a factory `(scenario, model=None, **settings) -> Planner`."""

    def deco(factory: Callable[..., Planner]) -> Callable[..., Planner]:
        _REGISTRY[name] = PlannerSpec(name, description, factory)
        return factory

    return deco


def planner_specs() -> list[PlannerSpec]:
    _load_builtin()
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


def planner_names() -> list[str]:
    return [s.name for s in planner_specs()]


def make_planner(
    name: str, scenario: Scenario, model: RobotModel | None = None, **settings: Any
) -> Planner:
    """A fresh planner for `scenario`."""
    _load_builtin()
    if name not in _REGISTRY:
        raise UnknownPlannerError(name, list(_REGISTRY))
    return _REGISTRY[name].factory(scenario, model=model, **settings)


def _load_builtin() -> None:
    # builtin.py knows nothing of this registry; it is imported here on first use (so no import
    # cycle, and `import planner.planners.registry` does not load every planner).
    from planner.planners.builtin import BUILTIN

    for name, description, factory in BUILTIN:
        _REGISTRY.setdefault(name, PlannerSpec(name, description, factory))
