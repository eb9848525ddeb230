"""Linear solvers for the PPE behind one registry (seed §4.1)."""

from pycpm.linalg.registry import (
    SolverError,
    SolverUnavailable,
    available_solvers,
    get_solver,
    registered_solvers,
    solve,
)

__all__ = ["SolverError", "SolverUnavailable", "available_solvers", "get_solver", "registered_solvers", "solve"]
