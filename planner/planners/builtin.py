"""The built-in planners, registered by name (`birm planners` lists them)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from planner.planners.base import CycleConstraint, CycleSettings, Planner
from planner.planners.ke import KineticEnergyPlanner
from planner.planners.ke_plan import PlanTrackingPlanner, TrackingSettings
from planner.planners.pdnn import PDNNPlanner
from planner.planners.wpinv import WeightedPinvPlanner
from planner.qp.solvers.registry import make_solver
from planner.robot.model import RobotModel
from planner.world.scenario import Scenario

BUILTIN: list[tuple[str, str, Callable[..., Planner]]] = []
"""(name, description, factory) of each built-in planner, in the order defined here."""


def register_planner(
    name: str, description: str
) -> Callable[[Callable[..., Planner]], Callable[..., Planner]]:
    """Decorator for a built-in factory `(scenario, model=None, **settings) -> Planner`; the
    registry (registry.py) collects BUILTIN on first use."""

    def deco(factory: Callable[..., Planner]) -> Callable[..., Planner]:
        BUILTIN.append((name, description, factory))
        return factory

    return deco


def scenario_constraints(scenario: Scenario, model: RobotModel) -> list[CycleConstraint]:
    """The collision dampers (17)–(20) for the scenario's bridge."""
    from planner.safety.collision import CollisionAvoidance

    return [CollisionAvoidance.from_scenario(scenario, model)]


def _ke(
    name: str, solver: str, scenario: Scenario, model: RobotModel | None, **settings: Any
) -> KineticEnergyPlanner:
    model = model or scenario.model()
    collision = bool(settings.pop("collision", True))
    solver_settings = settings.pop("solver_settings", {})
    return KineticEnergyPlanner(
        model,
        scenario.limits,
        scenario.dt,
        make_solver(solver, **solver_settings),
        name=name,
        cycle=CycleSettings.from_scenario(scenario, settings),
        relax_weight=settings.pop("relax_weight", scenario.controller.relax_weight),
        constraints=scenario_constraints(scenario, model),
        use_constraint_rows=collision,
        **settings,
    )


@register_planner("ke-alm", "the paper's planner: kinetic-energy QP (21) solved by PHR-ALM (25)")
def ke_alm(
    scenario: Scenario, model: RobotModel | None = None, **settings: Any
) -> KineticEnergyPlanner:
    return _ke("ke-alm", "alm", scenario, model, **settings)


@register_planner("ke-qp", "the same QP solved by the daqp active-set solver (reference)")
def ke_qp(
    scenario: Scenario, model: RobotModel | None = None, **settings: Any
) -> KineticEnergyPlanner:
    return _ke("ke-qp", "daqp", scenario, model, **settings)


# -- the paper's baselines (Method 1, Method 2): no collision rows, distances still measured --


def _baseline_common(
    scenario: Scenario, model: RobotModel, settings: dict[str, Any]
) -> dict[str, Any]:
    settings.pop("collision", None)  # the baselines never use collision rows
    return {
        "cycle": CycleSettings.from_scenario(scenario, settings),
        "constraints": scenario_constraints(scenario, model),
    }


@register_planner(
    "wpinv", "Method (1): inertia x WLN joint-limit weighted pseudoinverse, velocity scaling"
)
def wpinv(
    scenario: Scenario, model: RobotModel | None = None, **settings: Any
) -> WeightedPinvPlanner:
    model = model or scenario.model()
    common = _baseline_common(scenario, model, settings)
    return WeightedPinvPlanner(model, scenario.limits, scenario.dt, **common, **settings)


@register_planner("pnn", "Method (2): LVI primal-dual neural network, fixed steps per cycle")
def pnn(scenario: Scenario, model: RobotModel | None = None, **settings: Any) -> PDNNPlanner:
    model = model or scenario.model()
    common = _baseline_common(scenario, model, settings)
    return PDNNPlanner(model, scenario.limits, scenario.dt, **common, **settings)


KE_PLAN_CYCLE_SOLVER = "daqp"
"""The QP solver of ke-plan's cycle layer (setting `cycle_solver`: any name of
planner.qp.solvers.registry; "alm" is the paper's PHR-ALM). daqp by measurement: on this
5-variable dense QP its active set gives the exact minimiser (primal_tol 1e-9) in ~25 µs, where
the ALM (semismooth Newton, then a KKT polish) takes ~210 µs to the same point (one Bridge-I
drift cycle, best of 3 × 3000 solves); the QP, its hard bounds and its damper rows are the same
whichever solves it, so the safety guarantee does not depend on the choice."""


@register_planner(
    "ke-plan",
    "kinetic-energy plan over the whole known path (SQP), tracked by the paper's QP (ours)",
)
def ke_plan(scenario: Any, model: RobotModel | None = None, **settings: Any) -> PlanTrackingPlanner:
    from planner.planners.path_plan import PathPlanner, PathPlanSettings
    from planner.planners.replan import Replanner, ReplanSettings
    from planner.robot.frames import IDENTITY_POSE

    model = model or scenario.model()
    cycle_solver = str(settings.pop("cycle_solver", KE_PLAN_CYCLE_SOLVER))
    solver_settings = settings.pop("solver_settings", {})
    plan_settings = PathPlanSettings.from_settings(settings)
    replan_settings = ReplanSettings.from_settings(settings)
    tracking = TrackingSettings(
        plan_weight=float(settings.pop("plan_weight", TrackingSettings.plan_weight)),
        plan_position_gain=float(
            settings.pop("plan_position_gain", TrackingSettings.plan_position_gain)
        ),
        plan_inertia_floor=float(
            settings.pop("plan_inertia_floor", TrackingSettings.plan_inertia_floor)
        ),
        platform_feedforward=bool(
            settings.pop("platform_feedforward", TrackingSettings.platform_feedforward)
        ),
    )
    cycle = CycleSettings.from_scenario(scenario, settings, accel_band="command")
    relax_weight = settings.pop("relax_weight", scenario.controller.relax_weight)
    collision = bool(settings.pop("collision", True))
    path_planner = PathPlanner.from_scenario(scenario, plan_settings)
    plan = path_planner.plan(0.0, scenario.q0, np.zeros(model.n), IDENTITY_POSE)
    return PlanTrackingPlanner(
        model,
        scenario.limits,
        scenario.dt,
        make_solver(cycle_solver, **solver_settings),
        Replanner(scenario, path_planner, plan, replan_settings),
        tracking,
        cycle=cycle,
        relax_weight=relax_weight,
        constraints=scenario_constraints(scenario, model),
        use_constraint_rows=collision,
        **settings,
    )
