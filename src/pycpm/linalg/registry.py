"""The solver registry: each solver is a class registered by name; optional ones import lazily.

``solve`` runs a solver and checks its answer: a result that is not finite, or
whose relative residual ||A x - b|| / ||b|| exceeds ``RESIDUAL_TOLERANCE``, raises
:class:`SolverError` naming the solver, the residual and what to try instead.
"""

from collections.abc import Callable

import numpy as np
import scipy.sparse

#: Largest relative residual accepted from any solver.
RESIDUAL_TOLERANCE = 1e-8

_REGISTRY: dict[str, Callable] = {}


class SolverError(RuntimeError):
    """A linear solve that failed or returned an inaccurate answer."""


class SolverUnavailable(RuntimeError):
    """A registered solver whose backend cannot be imported here."""


def register(name: str):
    def decorate(factory):
        _REGISTRY[name] = factory
        return factory

    return decorate


def registered_solvers() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def get_solver(name: str):
    """An instance of the named solver; raises SolverUnavailable (with the reason) if it cannot run."""
    _load_builtin()
    if name not in _REGISTRY:
        raise SolverUnavailable(f"unknown solver '{name}'; registered: {', '.join(registered_solvers())}")
    return _REGISTRY[name]()


def available_solvers() -> dict[str, str]:
    """Each registered solver with '' if it runs here, else the reason it does not."""
    status = {}
    for name in registered_solvers():
        try:
            get_solver(name)
            status[name] = ""
        except SolverUnavailable as reason:
            status[name] = str(reason)
    return status


def solve(solver, matrix: scipy.sparse.csr_matrix, rhs: np.ndarray, initial_guess=None, limits=None) -> np.ndarray:
    """Solve ``matrix x = rhs`` with ``solver`` and check the residual; rhs (n,) or (n, k), one column per system.

    ``limits`` (one per column, None for the solver's own) loosens the accepted relative
    residual of a column that needs less accuracy; an iterative solver then stops earlier.
    A solver with a ``fallback()`` (``auto``) is asked for another solver where its answer fails,
    and that one's answer is checked in turn.
    """
    if matrix.shape[0] == 0 and not getattr(solver, "collective", False):  # A collective solver's ranks all call it
        return np.zeros(rhs.shape)
    columns = 1 if rhs.ndim == 1 else rhs.shape[1]
    wanted = np.array([0.0 if w is None else float(w) for w in ([None] * columns if limits is None else limits)])
    try:
        return _checked(solver, matrix, rhs, initial_guess, wanted)
    except SolverError:
        other = getattr(solver, "fallback", lambda: None)()
        if other is None:
            raise
        return _checked(other, matrix, rhs, initial_guess, wanted)


def _checked(solver, matrix, rhs: np.ndarray, initial_guess, wanted: np.ndarray) -> np.ndarray:
    """``solver``'s answer, SolverError where it fails or its residual exceeds the accepted one."""
    try:
        x = solver.solve(matrix, rhs, initial_guess, wanted)
    except (RuntimeError, ValueError, ArithmeticError) as error:
        raise SolverError(
            f"solver '{solver.name}' failed on a {matrix.shape[0]}-unknown PPE: {error}; {_advice(solver)}"
        ) from error
    # The solver's own limit (for ``auto``: of the solver that took this system), loosened where asked.
    accepted = np.maximum(getattr(solver, "residual_limit", RESIDUAL_TOLERANCE), wanted)
    residual = getattr(solver, "relative_residual", relative_residual)(matrix, x, rhs)
    if not np.all(np.isfinite(x)) or not np.all(residual <= accepted):
        worst = int(np.argmax(residual / accepted))
        raise SolverError(
            f"solver '{solver.name}' returned relative residual {residual[worst]:.3g} (limit {accepted[worst]:g}) "
            f"on a {matrix.shape[0]}-unknown PPE; {_advice(solver)}"
        )
    return x


def relative_residual(matrix, x: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """||A x - b|| / ||b|| per column (1 for a zero b). A solver whose rows are spread over processes measures it
    instead over each process's own rows, summed over the processes (its own ``relative_residual``)."""
    scale = np.linalg.norm(rhs.reshape(len(rhs), -1), axis=0)
    return np.linalg.norm((matrix @ x - rhs).reshape(len(rhs), -1), axis=0) / np.where(scale > 0, scale, 1.0)


def _advice(solver) -> str:
    """What to try after ``solver`` failed: SuperLU, the direct solver that is always there, unless it was SuperLU."""
    if solver.name == "superlu":
        return "the system is singular or nearly so: try a smaller time step (time_step.cfl or time_step.max)"
    return "try another solver (--solver superlu) or a smaller time step"


def _load_builtin() -> None:
    from pycpm.linalg import petsc, solvers  # noqa: F401  (register the built-in and the PETSc solvers)
