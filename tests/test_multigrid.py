"""The parallel V-cycle against PyAMG's own, on one thread and two."""

import numba
import numpy as np
import pyamg
import pytest
import scipy.sparse
import scipy.sparse.linalg

from pycpm.linalg import multigrid
from pycpm.linalg.multigrid import VCycle


def _system(n: int = 120, seed: int = 0):
    """A nonsymmetric Poisson-like matrix (5-point Laplacian with a convection term) and a right-hand side."""
    laplacian = pyamg.gallery.poisson((n, n), format="csr")
    upwind = scipy.sparse.diags([1.0, -1.0], [0, -1], shape=laplacian.shape)
    matrix = (laplacian + 0.3 * upwind).tocsr()
    return matrix, np.random.default_rng(seed).standard_normal(n * n)


def test_one_block_is_pyamgs_cycle(monkeypatch):
    matrix, b = _system()
    monkeypatch.setattr(multigrid, "BLOCK_ROWS", matrix.shape[0])  # Plain Gauss-Seidel on every level
    hierarchy = pyamg.ruge_stuben_solver(matrix, interpolation="direct")
    assert len(hierarchy.levels) >= 3
    expected = hierarchy.aspreconditioner() @ b
    np.testing.assert_allclose(VCycle(hierarchy)(b), expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_blocks_converge_as_plain_gauss_seidel(monkeypatch):
    matrix, b = _system()
    hierarchy = pyamg.ruge_stuben_solver(matrix, interpolation="direct")
    assert matrix.shape[0] > 5 * multigrid.BLOCK_ROWS

    def iterations(cycle):
        count = [0]
        preconditioner = scipy.sparse.linalg.LinearOperator(matrix.shape, cycle)
        x, info = scipy.sparse.linalg.bicgstab(
            matrix, b, rtol=1e-8, atol=0.0, M=preconditioner, callback=lambda _: count.__setitem__(0, count[0] + 1)
        )
        assert info == 0 and np.linalg.norm(matrix @ x - b) < 1e-8 * np.linalg.norm(b)
        return count[0]

    blocked = iterations(VCycle(hierarchy))
    monkeypatch.setattr(multigrid, "BLOCK_ROWS", matrix.shape[0])
    plain = iterations(VCycle(hierarchy))
    assert plain <= blocked <= plain + 1


def test_the_cycle_and_product_do_not_depend_on_the_thread_count():
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one core only")
    matrix, b = _system()
    cycle = VCycle(pyamg.ruge_stuben_solver(matrix, interpolation="direct"))
    results = []
    for threads in (1, 2):
        numba.set_num_threads(threads)
        results.append((cycle(b), cycle.matvec(b)))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
    np.testing.assert_allclose(results[0][1], matrix @ b, rtol=1e-13, atol=1e-13)
