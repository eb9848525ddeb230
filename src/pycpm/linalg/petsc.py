"""PETSc's solvers for the PPE through petsc4py (optional: ``make setup-mpi``).

- ``petsc-hypre``: BiCGStab preconditioned by hypre's BoomerAMG (PETSc's defaults for it),
  on the right, so that it stops on the true relative residual ||b - A x|| / ||b||.
- ``petsc-gamg``: the same BiCGStab preconditioned by PETSc's smoothed-aggregation GAMG.
- ``petsc-mumps``: MUMPS sparse LU (KSP ``preonly``), the direct solver.

The iterative two stop at the relative residual 1e-5 and are checked at 1e-4, as the built-in
``amg`` is (``linalg.solvers``: the accuracy the pressures need); MUMPS is checked at the direct
solvers' 1e-8. Each is warm-started from the previous pressure where one is given.

Every solve goes through :meth:`PetscSolver.solve_rows`, which takes one process's block of
consecutive rows (global column indices) on a communicator: ``COMM_SELF`` and the whole matrix for
the one-process stepper (``solve``), ``COMM_WORLD`` and each rank's rows for a distributed system
(a ``MatMPIAIJ``). The options in the environment variable ``PETSC_OPTIONS`` (e.g.
``-ksp_type gmres``, ``-pc_hypre_boomeramg_strong_threshold 0.5``) are applied at every solve over
these settings, but for the tolerances and the initial guess, which each right-hand side sets.
"""

import numpy as np

from pycpm.linalg.registry import RESIDUAL_TOLERANCE, SolverUnavailable, register


def petsc_module():
    """petsc4py's ``PETSc``, or SolverUnavailable saying how to install it."""
    try:
        from petsc4py import PETSc
    except ImportError as error:
        raise SolverUnavailable(
            f"the PETSc solvers need petsc4py, which does not import here ({error}); "
            "install MPI, PETSc and petsc4py with `make setup-mpi` or use --solver amg"
        ) from None
    return PETSc


class PetscSolver:
    """A KSP of ``ksp_type`` with the preconditioner ``pc_type``; subclasses name them."""

    name = ""
    ksp_type = "bcgs"
    pc_type = ""
    relative_tolerance = 1e-5
    residual_limit = 1e-4  # The registry's check for this solver (see the module docstring)
    max_iterations = 300

    def __init__(self):
        self._petsc = petsc_module()
        self.iterations: list[int] = []  # KSP iterations per right-hand side of the last solve

    def solve(self, matrix, rhs, initial_guess=None, limits=None):
        """The one-process solve: all rows on ``COMM_SELF``; rhs (n,) or (n, k)."""
        return self.solve_rows(matrix, rhs, 0, initial_guess, limits, self._petsc.COMM_SELF)

    def solve_rows(self, rows, rhs, first_row: int, initial_guess=None, limits=None, comm=None):
        """Solve the system whose rows ``first_row ..`` this process holds; returns this process's unknowns.

        ``rows`` is a CSR matrix (local rows x all columns, global column indices); the ranks of
        ``comm`` hold consecutive blocks of rows in rank order. Raises RuntimeError where the KSP
        does not converge (``registry.solve`` names the solver and what to try).
        """
        PETSc = self._petsc
        comm = PETSc.COMM_WORLD if comm is None else comm
        local, total = rows.shape
        rows = rows.tocsr()
        if not rows.has_sorted_indices:  # PETSc takes each row's columns in order
            rows = rows.copy()
            rows.sort_indices()
        if comm.getSize() > 1:
            world = comm.tompi4py()
            start = world.exscan(local) or 0
            if world.allreduce(start != first_row):  # Every rank raises, or none
                raise ValueError(f"rows start at {first_row} on rank {world.rank}, but the ranks before hold {start}")
        elif first_row != 0:
            raise ValueError(f"rows start at {first_row}, but one process holds them all")
        matrix = PETSc.Mat().createAIJ(
            size=((local, total), (local, total)),
            csr=(
                rows.indptr.astype(PETSc.IntType, copy=False),
                rows.indices.astype(PETSc.IntType, copy=False),
                rows.data,
            ),
            comm=comm,
        )
        ksp = self._ksp(matrix, comm)
        columns = rhs.reshape(local, 1 if rhs.ndim == 1 else rhs.shape[1])  # A rank may hold no row
        guesses = None if initial_guess is None else initial_guess.reshape(columns.shape)
        wanted = [0.0] * columns.shape[1] if limits is None else list(limits)
        solution = np.zeros_like(columns, dtype=np.float64)
        x, b = matrix.createVecs()
        self.iterations = []
        try:
            for k in range(columns.shape[1]):
                b.setArray(columns[:, k])
                ksp.setInitialGuessNonzero(guesses is not None and self.ksp_type != "preonly")  # MUMPS: none
                if guesses is None:
                    x.set(0.0)
                else:
                    x.setArray(guesses[:, k])
                ksp.setTolerances(rtol=max(self.relative_tolerance, 0.1 * wanted[k]), atol=0.0)
                ksp.solve(b, x)
                reason = ksp.getConvergedReason()
                self.iterations.append(ksp.getIterationNumber())
                if reason < 0:
                    raise RuntimeError(f"KSP did not converge (reason {reason}, {self.iterations[-1]} iterations)")
                solution[:, k] = x.getArray()
        finally:
            for item in (ksp, matrix, x, b):
                item.destroy()
        return solution.reshape(rhs.shape)

    def _ksp(self, matrix, comm):
        PETSc = self._petsc
        ksp = PETSc.KSP().create(comm)
        ksp.setOperators(matrix)
        ksp.setType(self.ksp_type)
        ksp.setTolerances(rtol=self.relative_tolerance, atol=0.0, max_it=self.max_iterations)
        self._precondition(ksp.getPC())
        if self.ksp_type != "preonly":
            ksp.setPCSide(PETSc.PC.Side.RIGHT)
            ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
        ksp.setFromOptions()
        return ksp

    def _precondition(self, pc):
        pc.setType(self.pc_type)


@register("petsc-hypre")
class PetscHypre(PetscSolver):
    name = "petsc-hypre"
    pc_type = "hypre"

    def _precondition(self, pc):
        pc.setType("hypre")
        pc.setHYPREType("boomeramg")


@register("petsc-gamg")
class PetscGamg(PetscSolver):
    name = "petsc-gamg"
    pc_type = "gamg"


@register("petsc-mumps")
class PetscMumps(PetscSolver):
    name = "petsc-mumps"
    ksp_type = "preonly"
    residual_limit = RESIDUAL_TOLERANCE

    def _precondition(self, pc):
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
