"""The parallel multigrid against PyAMG's: its set-up and V-cycle, on one thread and two."""

import numba
import numpy as np
import pyamg
import pytest
import scipy.sparse
import scipy.sparse.linalg
from pyamg.classical.interpolate import direct_interpolation
from pyamg.classical.split import RS
from pyamg.strength import classical_strength_of_connection

from pycpm.linalg import multigrid
from pycpm.linalg.multigrid import VCycle, classical_levels


def _system(n: int = 120, seed: int = 0):
    """A nonsymmetric matrix like the PPE's and a right-hand side.

    A 5-point Laplacian with a convection term and, as the Taylor Laplacian has, positive
    couplings: weak ones to the next row's neighbour (which fine points lump into their
    diagonal) and strong ones two columns on.
    """
    laplacian = pyamg.gallery.poisson((n, n), format="csr")
    upwind = scipy.sparse.diags([0.3, -0.3], [0, -1], shape=laplacian.shape)
    positive = scipy.sparse.diags([0.03, 0.4], [n + 1, 2], shape=laplacian.shape)
    matrix = (laplacian + upwind + positive).tocsr()
    return matrix, np.random.default_rng(seed).standard_normal(n * n)


def test_the_set_up_is_pyamgs():
    # Strength (theta 0.25), splitting, direct interpolation and Galerkin product against PyAMG's.
    matrix, _ = _system()
    strength = classical_strength_of_connection(matrix, theta=0.25)
    splitting = RS(strength)
    off_diagonal = strength.copy()
    off_diagonal.setdiag(0.0)
    off_diagonal.eliminate_zeros()
    ours = multigrid.strength(matrix)
    assert ours.nnz == off_diagonal.nnz and abs(ours - (off_diagonal != 0)).sum() == 0
    np.testing.assert_array_equal(multigrid.ruge_stueben_splitting(ours), splitting)
    expected = direct_interpolation(matrix, strength, splitting)
    P = multigrid.direct_interpolation(matrix, ours, splitting)
    assert (expected.data > 0).any() and (expected.data < 0).any()  # Both kinds of coupling interpolated
    assert P.nnz == expected.nnz and abs(P - expected).max() < 1e-14
    coarse = multigrid.product(P.T.tocsr(), multigrid.product(matrix, P))
    galerkin = P.T @ matrix @ P
    assert abs(coarse - galerkin).max() < 1e-13 * abs(galerkin).max()
    # The whole hierarchy: the first coarse level alike; deeper ones may split ties otherwise, as
    # our products keep each row's columns in order of first appearance, SciPy's in another order.
    levels, theirs = classical_levels(matrix), pyamg.ruge_stuben_solver(matrix, interpolation="direct").levels
    assert len(levels) >= 4 and [level.A.shape for level in levels[:2]] == [level.A.shape for level in theirs[:2]]


def test_one_block_is_pyamgs_cycle(monkeypatch):
    matrix, b = _system()
    monkeypatch.setattr(multigrid, "BLOCK_ROWS", matrix.shape[0])  # Plain Gauss-Seidel on every level
    hierarchy = pyamg.ruge_stuben_solver(matrix, interpolation="direct")
    assert len(hierarchy.levels) >= 3
    expected = hierarchy.aspreconditioner() @ b
    np.testing.assert_allclose(VCycle(hierarchy.levels)(b), expected, rtol=0, atol=1e-12 * np.abs(expected).max())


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

    blocked = iterations(VCycle(hierarchy.levels))
    ours = iterations(VCycle(classical_levels(matrix)))
    monkeypatch.setattr(multigrid, "BLOCK_ROWS", matrix.shape[0])
    plain = iterations(VCycle(hierarchy.levels))
    assert plain <= blocked <= plain + 1
    assert abs(ours - blocked) <= 1


def test_the_set_up_cycle_and_product_do_not_depend_on_the_thread_count():
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one core only")
    matrix, b = _system()
    results = []
    for threads in (1, 2):
        numba.set_num_threads(threads)
        levels = classical_levels(matrix)
        cycle = VCycle(levels)
        results.append((levels[1].A.toarray(), levels[-1].A.toarray(), cycle(b), cycle.matvec(b)))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for one, two in zip(*results):
        np.testing.assert_array_equal(one, two)
    np.testing.assert_allclose(results[0][3], matrix @ b, rtol=1e-13, atol=1e-13)
