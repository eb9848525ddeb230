"""The PETSc solvers (``linalg.petsc``): one process, rows distributed over MPI ranks, and their absence.

Where petsc4py does not import they are skipped, unless PYCPM_REQUIRE_MPI=1 (set by CI, which
installs them with ``make setup-mpi``): then their absence fails.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse.linalg

from pycpm.case import load_case
from pycpm.generation.builder import build_particles
from pycpm.linalg import SolverUnavailable, available_solvers, get_solver, solve
from pycpm.stepping import stepper_for

PETSC = ("petsc-hypre", "petsc-gamg", "petsc-mumps")
REQUIRED = os.environ.get("PYCPM_REQUIRE_MPI") == "1"
AVAILABLE = all(available_solvers()[name] == "" for name in PETSC)
needs_petsc = pytest.mark.skipif(not (AVAILABLE or REQUIRED), reason="petsc4py not installed (make setup-mpi)")


@pytest.fixture(scope="module")
def system():
    case = load_case("dam-break", ["particle_spacing=0.005"]).case
    stepper = stepper_for(case, build_particles(case), "superlu")
    for _ in range(40):
        stepper.step(0.002)
    return stepper.last_system


def test_the_petsc_solvers_run_where_ci_installed_them():
    if not REQUIRED:
        pytest.skip("PYCPM_REQUIRE_MPI is not set")
    assert {name: available_solvers()[name] for name in PETSC} == dict.fromkeys(PETSC, "")
    assert shutil.which("mpiexec"), "make setup-mpi installs mpiexec"


def test_without_petsc4py_the_solver_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "petsc4py", None)
    with pytest.raises(SolverUnavailable, match="make setup-mpi"):
        get_solver("petsc-hypre")


@needs_petsc
@pytest.mark.parametrize("name", PETSC)
def test_a_warm_start_from_the_solution_takes_no_iteration(system, name):
    reference = scipy.sparse.linalg.spsolve(system.matrix.tocsc(), system.rhs)
    solver = get_solver(name)
    cold = solve(solver, system.matrix, system.rhs)
    np.testing.assert_allclose(cold, reference, atol=1e-4 * np.abs(reference).max())
    assert solver.iterations[0] >= 1
    warm = solve(solver, system.matrix, system.rhs, initial_guess=reference)
    if name == "petsc-mumps":  # A direct solve takes no guess
        np.testing.assert_allclose(warm, reference, atol=1e-10 * np.abs(reference).max())
    else:
        assert solver.iterations == [0]


def mpiexec_command(ranks: int) -> tuple[list[str], dict]:
    """The mpiexec command for ``ranks`` processes on this machine, and its environment (Open MPI as root, and more
    ranks than cores)."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    env["OMPI_MCA_rmaps_base_oversubscribe"] = "1"
    return [shutil.which("mpiexec"), "-n", str(ranks)], env


@needs_petsc
@pytest.mark.parametrize("ranks", [2, 3])
def test_rows_over_ranks_solve_the_one_process_system(system, ranks, tmp_path):
    # A MatMPIAIJ from each rank's rows (3 ranks: uneven blocks) gives the direct solution: MUMPS to 1e-10,
    # the AMG-preconditioned BiCGStab to their accepted 1e-4.
    matrix = system.matrix.tocsr()
    np.savez(
        tmp_path / "system.npz",
        data=matrix.data,
        indices=matrix.indices,
        indptr=matrix.indptr,
        shape=matrix.shape,
        rhs=system.rhs,
    )
    command, env = mpiexec_command(ranks)
    script = Path(__file__).parent / "mpi" / "ppe_rows.py"
    run = subprocess.run(
        [*command, sys.executable, str(script), str(tmp_path / "system.npz"), str(tmp_path / "x.npz")],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    result = np.load(tmp_path / "x.npz")
    assert int(result["ranks"]) == ranks
    reference = scipy.sparse.linalg.spsolve(matrix.tocsc(), system.rhs)
    scale = np.abs(reference).max()
    for name in PETSC:
        x = result[name]
        residual = np.linalg.norm(matrix @ x - system.rhs) / np.linalg.norm(system.rhs)
        assert residual < (1e-10 if name == "petsc-mumps" else 1e-4), name
        np.testing.assert_allclose(x, reference, atol=(1e-10 if name == "petsc-mumps" else 1e-4) * scale, err_msg=name)
        assert result[f"{name}_iterations"].tolist()[0] >= 1
