"""The planner's exceptions: one root, subclasses with structured fields.

The CLI turns any `PlannerError` into one line on stderr and exit code 1.
"""

from __future__ import annotations

from typing import Any


class PlannerError(Exception):
    """Root of every error raised by the `planner` package."""


class ModelError(PlannerError):
    """The robot model (URDF) cannot be loaded or lacks what the planner needs."""


class ScenarioError(PlannerError):
    """A scenario file or value is invalid. `key` names the offending TOML key."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"scenario key '{key}': {message}")
        self.key = key
        self.message = message


class RunLimitError(PlannerError):
    """A run is asked for outside what one run may be (its cycle count, its seed).
    `what` names the argument."""

    def __init__(self, what: str, message: str) -> None:
        super().__init__(f"{what}: {message}")
        self.what = what
        self.message = message


class InvalidStateError(PlannerError):
    """The measured state handed to the planner is unusable (NaN, inf, wrong shape)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"invalid planner input '{field}': {message}")
        self.field = field


class UnknownPlannerError(PlannerError):
    """No planner or solver is registered under that name."""

    def __init__(self, name: str, known: list[str]) -> None:
        super().__init__(f"unknown planner '{name}' (known: {', '.join(sorted(known))})")
        self.name = name
        self.known = known


class SolverError(PlannerError):
    """A QP solver failed. Carries the problem and whatever result it had, so the
    planner can log the failed cycle (pink's `NoSolutionFound` pattern)."""

    def __init__(self, message: str, problem: Any = None, result: Any = None) -> None:
        super().__init__(message)
        self.problem = problem
        self.result = result


class InfeasibleQPError(SolverError):
    """The QP has no feasible point (detected by the solver)."""
