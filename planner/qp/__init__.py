"""The velocity-level QP (21) as data, and the solvers that solve it."""
