"""QP solvers of the planner: the paper's PHR-ALM and direct calls of reference solvers.

from planner.solvers import make_solver
solver = make_solver("alm")          # or "alm-lbfgs", "daqp", "proxsuite"
result = solver.solve(qp)            # SolveResult, or raises InfeasibleQPError / SolverError
"""

from planner.solvers.base import (
    QPSolver,
    SolveResult,
    make_solver,
    register_solver,
    solver_names,
)

__all__ = ["QPSolver", "SolveResult", "make_solver", "register_solver", "solver_names"]
