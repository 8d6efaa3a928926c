"""The QP solvers by name: the built-in ones (`alm`, `alm-lbfgs`, `daqp`, `proxsuite`) and any
added with `register_solver`. The built-in modules are imported on first use, not at import."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from planner.errors import UnknownPlannerError
from planner.qp.solvers.base import QPSolver

SolverFactory = Callable[..., QPSolver]
_REGISTRY: dict[str, SolverFactory] = {}


def register_solver(name: str) -> Callable[[SolverFactory], SolverFactory]:
    """Decorator: `@register_solver("alm")` on a class or factory taking keyword settings."""

    def deco(factory: SolverFactory) -> SolverFactory:
        _REGISTRY[name] = factory
        return factory

    return deco


def make_solver(name: str, **settings: Any) -> QPSolver:
    """A new solver instance; unknown name → UnknownPlannerError (lists the known names)."""
    _load_builtin()
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise UnknownPlannerError(name, solver_names()) from None
    return factory(**settings)


def solver_names() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def _load_builtin() -> None:
    # The solver modules know nothing of the registry; it imports them (so no import cycle).
    from planner.qp.solvers.alm import ALMSolver, alm_lbfgs
    from planner.qp.solvers.reference import DaqpSolver, ProxsuiteSolver

    builtin: dict[str, SolverFactory] = {
        "alm": ALMSolver,
        "alm-lbfgs": alm_lbfgs,
        "daqp": DaqpSolver,
        "proxsuite": ProxsuiteSolver,
    }
    for name, factory in builtin.items():
        _REGISTRY.setdefault(name, factory)
