"""QP solvers of the planner: the paper's PHR-ALM and direct calls of reference solvers.

from planner.qp.solvers import make_solver
solver = make_solver("alm")          # or "alm-lbfgs", "daqp", "proxsuite"
result = solver.solve(qp)            # SolveResult, or raises InfeasibleQPError / SolverError
"""

from planner.qp.solvers.base import QPSolver, SolveResult
from planner.qp.solvers.registry import make_solver, register_solver, solver_names

__all__ = ["QPSolver", "SolveResult", "make_solver", "register_solver", "solver_names"]
