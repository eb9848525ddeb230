"""The built-in PPE solvers.

- ``superlu``: SciPy's SuperLU sparse LU with COLAMD ordering; always available.
- ``pardiso``: MKL Pardiso through pypardiso, the seed's solver (§4.1); optional
  (``pip install pycpm[pardiso]``), multithreaded by MKL.
- ``gmres``: the seed's sequential baseline: SciPy restarted GMRES(50),
  preconditioned by an incomplete LU (``spilu``: drop tolerance 1e-4, fill factor
  10, no pivoting, MMD ordering of A^T + A; ``spilu``'s default, COLAMD with pivoting,
  can break down as "exactly singular" on a dam-break system: docs/performance.md, the
  seed's scaling study), relative tolerance 1e-10, warm-started from the previous pressure.
- ``amg``: PyAMG's hierarchy, cycled in parallel (``linalg.multigrid``), as the
  preconditioner of SciPy's BiCGStab, warm-started from the previous pressure,
  relative tolerance 1e-5, checked by the registry at 1e-4 instead of the direct
  solvers' 1e-8: the pressures then agree with a direct solve to 0.1 % of the largest
  over the collapse of a dam break and on its impact's systems (``tests/test_ppe.py``;
  1e-5 against 1e-6: docs/performance.md, AMG set up and cycled in parallel). The
  hierarchy (classical AMG, direct interpolation; why: ``Amg``) is rebuilt for every matrix.
- ``auto``: ``pardiso`` (``superlu`` where pypardiso does not import) below 4000
  unknowns (1000 in 3D), ``amg`` from there on (the rule and its measurements: ``Auto``).
"""

import numpy as np
import scipy.sparse.linalg

from pycpm.linalg.registry import RESIDUAL_TOLERANCE, SolverUnavailable, register


def _tolerances(own: float, limits, columns: int) -> list[float]:
    """Stopping tolerance of an iterative solver per column: its own, or a tenth of a looser accepted residual.

    ``limits`` holds the accepted relative residual per column, 0 where the solver's own applies.
    """
    if limits is None:
        return [own] * columns
    return [max(own, 0.1 * float(limit)) for limit in limits]


@register("superlu")
class SuperLU:
    name = "superlu"

    def solve(self, matrix, rhs, initial_guess=None, limits=None):
        factor = scipy.sparse.linalg.splu(matrix.tocsc(), permc_spec="COLAMD")
        return factor.solve(rhs)


@register("pardiso")
class Pardiso:
    name = "pardiso"

    def __init__(self):
        try:
            import pypardiso
        except ImportError as error:
            raise SolverUnavailable(
                f"solver 'pardiso' needs pypardiso (MKL), which does not import here ({error}); "
                "install it with `pip install pycpm[pardiso]` or use --solver superlu"
            ) from None
        self._spsolve = pypardiso.spsolve

    def solve(self, matrix, rhs, initial_guess=None, limits=None):
        return self._spsolve(matrix.tocsr(), rhs)


@register("gmres")
class Gmres:
    name = "gmres"
    restart = 50
    relative_tolerance = 1e-10
    drop_tolerance = 1e-4
    fill_factor = 10.0

    def solve(self, matrix, rhs, initial_guess=None, limits=None):
        columns = rhs.reshape(len(rhs), -1)
        guesses = [None] * columns.shape[1] if initial_guess is None else initial_guess.reshape(columns.shape).T
        tolerances = _tolerances(self.relative_tolerance, limits, columns.shape[1])
        preconditioner = self._preconditioner(matrix)
        solution = [
            self._solve(matrix, b, x0, preconditioner, tol) for b, x0, tol in zip(columns.T, guesses, tolerances)
        ]
        return np.column_stack(solution).reshape(rhs.shape)

    def _preconditioner(self, matrix):
        ilu = scipy.sparse.linalg.spilu(
            matrix.tocsc(),
            drop_tol=self.drop_tolerance,
            fill_factor=self.fill_factor,
            diag_pivot_thresh=0.0,
            permc_spec="MMD_AT_PLUS_A",
        )
        return scipy.sparse.linalg.LinearOperator(matrix.shape, ilu.solve)

    def _solve(self, matrix, rhs, initial_guess, preconditioner, tolerance):
        x, info = scipy.sparse.linalg.gmres(
            matrix,
            rhs,
            x0=initial_guess,
            rtol=tolerance,
            atol=0.0,
            restart=self.restart,
            maxiter=200,
            M=preconditioner,
        )
        if info != 0:
            raise RuntimeError(f"GMRES did not converge (info = {info})")
        return x


@register("amg")
class Amg:
    """Classical (Ruge-Stueben) AMG with direct interpolation as the preconditioner of BiCGStab.

    The hierarchy is PyAMG's ``ruge_stuben_solver(interpolation="direct")``, built and cycled
    in parallel by ``linalg.multigrid`` (PyAMG's C/F splitting, Numba kernels for the rest).

    On the balanced systems of ``physics.pressure_system`` it takes, in 2D, fewer BiCGStab
    iterations than smoothed aggregation and less time than it or Pardiso, and in 3D less time
    than smoothed aggregation or classical interpolation (docs/performance.md, third run). The
    set-up is deterministic (no random start vector).
    """

    name = "amg"
    relative_tolerance = 1e-5
    residual_limit = 1e-4  # The registry's check for this solver (see the module docstring)
    max_iterations = 300

    def __init__(self):
        from pycpm.linalg import multigrid  # Imports PyAMG (a core dependency) only when this solver is chosen

        self._multigrid = multigrid
        self.iterations: list[int] = []  # BiCGStab iterations per right-hand side of the last solve

    def solve(self, matrix, rhs, initial_guess=None, limits=None):
        cycle = self._multigrid.VCycle(self._multigrid.classical_levels(matrix.tocsr()))
        operator = scipy.sparse.linalg.LinearOperator(matrix.shape, cycle.matvec, dtype=np.float64)
        preconditioner = scipy.sparse.linalg.LinearOperator(matrix.shape, cycle, dtype=np.float64)
        columns = rhs.reshape(len(rhs), -1)
        guesses = np.zeros_like(columns) if initial_guess is None else initial_guess.reshape(columns.shape)
        tolerances = _tolerances(self.relative_tolerance, limits, columns.shape[1])
        solution = np.zeros_like(columns)
        self.iterations = [0] * columns.shape[1]
        for k in range(columns.shape[1]):  # The registry checks each column's residual
            if columns[:, k].any():

                def count(_, k=k):
                    self.iterations[k] += 1

                solution[:, k], _ = scipy.sparse.linalg.bicgstab(
                    operator,
                    columns[:, k],
                    x0=guesses[:, k],
                    rtol=tolerances[k],
                    atol=0.0,
                    maxiter=self.max_iterations,
                    M=preconditioner,
                    callback=count,
                )
        return solution.reshape(rhs.shape)


@register("auto")
class Auto:
    """Pardiso (SuperLU where it does not import) below AMG_FROM unknowns, AMG from there on.

    On the balanced systems (``physics.pressure_system``) of dam-break runs AMG overtakes Pardiso
    between 2.7x10^3 and 6x10^3 unknowns in 2D and by 910 in 3D, whose rows (about 30 entries
    against 13 in 2D) fill in far more when factorised (docs/performance.md: the third run, and 3D).
    A system with more than ``WIDE_ROW`` entries per row therefore goes to AMG from ``AMG_FROM_WIDE``
    unknowns. A system on which AMG fails or misses its residual limit is solved again by the direct solver
    (:meth:`fallback`, counted in ``fallbacks``), so that one hard system of a violent impact does not end the run.
    """

    name = "auto"
    AMG_FROM = 4_000
    WIDE_ROW, AMG_FROM_WIDE = 20.0, 1_000

    def __init__(self):
        try:
            self._direct = Pardiso()
        except SolverUnavailable:
            self._direct = SuperLU()
        self._iterative = None
        self._last = self._direct
        self.fallbacks = 0  # Systems that AMG failed on and the direct solver took
        self.name = f"auto ({self._direct.name} below {self.AMG_FROM} unknowns, {self.AMG_FROM_WIDE} in 3D; amg above)"

    @property
    def residual_limit(self) -> float:
        """The registry's check of the solver that took the last system."""
        return getattr(self._last, "residual_limit", RESIDUAL_TOLERANCE)

    def solve(self, matrix, rhs, initial_guess=None, limits=None):
        wide = matrix.nnz > self.WIDE_ROW * matrix.shape[0]
        if matrix.shape[0] < (self.AMG_FROM_WIDE if wide else self.AMG_FROM):
            self._last = self._direct
        else:
            if self._iterative is None:
                self._iterative = Amg()
            self._last = self._iterative
        return self._last.solve(matrix, rhs, initial_guess, limits)

    def fallback(self):
        """The direct solver, for the system AMG has just failed on (counted); None where the direct solver took it
        (the registry's ``solve`` asks)."""
        if self._last is self._direct:
            return None
        self.fallbacks += 1
        self._last = self._direct
        return self._direct
