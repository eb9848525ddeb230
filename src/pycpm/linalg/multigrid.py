"""Classical algebraic multigrid, built and cycled in parallel: the preconditioner of the ``amg`` solver.

The set-up (``classical_levels``) is Ruge-Stueben AMG as PyAMG's ``ruge_stuben_solver``
with direct interpolation builds it: classical strength of connection (theta 0.25),
PyAMG's Ruge-Stueben C/F splitting (first pass only), direct interpolation, Galerkin
coarse matrices R A P with R = P^T, down to 10 unknowns. The splitting is PyAMG's; the
strength, the interpolation and the products are the Numba kernels of
:mod:`pycpm.linalg._multigrid_kernels`, which PyAMG runs on one thread among SciPy
conversions.

The V-cycle (``VCycle``) is PyAMG's default for classical AMG: symmetric Gauss-Seidel
before and after the coarse-grid correction, in blocks of consecutive rows on the finer
levels, a dense pseudo-inverse on the coarsest (PyAMG's ``pinv``).
"""

from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse
from pyamg import amg_core

from pycpm.linalg import _multigrid_kernels as kernels

#: Rows per smoother block: levels of fewer rows are smoothed by plain Gauss-Seidel.
BLOCK_ROWS = 2048


def _unsigned(indices: np.ndarray) -> np.ndarray:
    """Non-negative signed indices viewed as unsigned ones of the same size (no copy)."""
    return indices.view({4: np.uint32, 8: np.uint64}[indices.dtype.itemsize])


class _Csr:
    """The arrays of a CSR matrix in the kernels' types, without copying (its columns in any order).

    Unsigned indices (the signed ones viewed as such): Numba checks a signed index for
    wrapping around from the end, which halved the speed of the product (a 2D PPE matrix
    of 8.9x10^4 rows, 1.2x10^6 entries, one thread: 1.36 ms with int64 indices, 1.69 with
    int32, 0.65 with uint32; SciPy 0.74 ms).
    """

    def __init__(self, matrix):
        matrix = scipy.sparse.csr_array(matrix)
        self.indptr, self.indices = _unsigned(matrix.indptr), _unsigned(matrix.indices)
        self.data = matrix.data.astype(np.float64, copy=False)
        self.shape = matrix.shape

    @property
    def arrays(self):
        return self.indptr, self.indices, self.data


THETA = 0.25  # Strength of connection
MAX_LEVELS, MAX_COARSE = 30, 10


@dataclass
class Level:
    """A level of the hierarchy: its matrix and, but on the coarsest, the interpolation from the next and back."""

    A: scipy.sparse.csr_array
    P: scipy.sparse.csr_array | None = None
    R: scipy.sparse.csr_array | None = None


def classical_levels(matrix) -> list[Level]:
    """The Ruge-Stueben hierarchy of ``matrix`` (see the module docstring), finest level first."""
    levels = [Level(scipy.sparse.csr_array(matrix))]
    while len(levels) < MAX_LEVELS and levels[-1].A.shape[0] > MAX_COARSE:
        A = levels[-1].A
        strong = strength(A)
        splitting = ruge_stueben_splitting(strong)
        coarse_points = int(splitting.sum())
        if coarse_points in (0, A.shape[0]):
            break
        P = direct_interpolation(A, strong, splitting)
        R = P.T.tocsr()
        levels[-1].P, levels[-1].R = P, R
        levels.append(Level(product(R, product(A, P))))
    return levels


def strength(A) -> scipy.sparse.csr_array:
    """The strong connections of A (classical measure, THETA), off the diagonal, as a pattern of ones."""
    a = _Csr(A)
    counts = np.empty(A.shape[0], dtype=np.int64)
    kernels.strong_counts(*a.arrays, THETA, counts)
    indptr = _starts(counts)
    indices = np.empty(indptr[-1], dtype=np.int32)
    kernels.strong_fill(*a.arrays, THETA, indptr, indices)
    return scipy.sparse.csr_array((np.ones(len(indices), dtype=np.int8), indices, indptr), shape=A.shape)


def ruge_stueben_splitting(strong) -> np.ndarray:
    """PyAMG's Ruge-Stueben C/F splitting (1: coarse) of a strength pattern without its diagonal.

    PyAMG's core routine, called as its ``split.RS`` calls it, without the copy that removes
    the diagonal there.
    """
    transpose = strong.T.tocsr()
    splitting = np.empty(strong.shape[0], dtype=strong.indptr.dtype)
    influence = np.zeros(strong.shape[0], dtype=strong.indptr.dtype)
    amg_core.rs_cf_splitting(
        strong.shape[0], strong.indptr, strong.indices, transpose.indptr, transpose.indices, influence, splitting
    )
    return splitting


def direct_interpolation(A, strong, splitting) -> scipy.sparse.csr_array:
    """P of the direct interpolation (``_multigrid_kernels.interpolation_fill``) for a C/F splitting (1: coarse)."""
    is_coarse = splitting.astype(bool)
    coarse = np.where(is_coarse, np.cumsum(is_coarse) - 1, -1).astype(np.int64)
    strong_indptr, strong_indices = _unsigned(strong.indptr), _unsigned(strong.indices)
    counts = np.empty(A.shape[0], dtype=np.int64)
    kernels.interpolation_counts(strong_indptr, strong_indices, coarse, counts)
    indptr = _starts(counts)
    indices, data = np.empty(indptr[-1], dtype=np.int32), np.empty(indptr[-1])
    kernels.interpolation_fill(*_Csr(A).arrays, strong_indptr, strong_indices, coarse, indptr, indices, data)
    return scipy.sparse.csr_array((data, indices, indptr), shape=(A.shape[0], int(is_coarse.sum())))


def product(A, B) -> scipy.sparse.csr_array:
    """The sparse product A B, each row's columns in order of first appearance."""
    a, b = _Csr(A), _Csr(B)
    chunks = max(1, min(numba.get_num_threads(), A.shape[0] // 256))  # A marker array of B's columns each
    counts = np.empty(A.shape[0], dtype=np.int64)
    kernels.product_counts(a.indptr, a.indices, b.indptr, b.indices, B.shape[1], chunks, counts)
    indptr = _starts(counts)
    indices, data = np.empty(indptr[-1], dtype=np.int32), np.empty(indptr[-1])
    kernels.product_fill(*a.arrays, *b.arrays, B.shape[1], chunks, indptr, indices, data)
    return scipy.sparse.csr_array((data, indices, indptr), shape=(A.shape[0], B.shape[1]))


def _starts(counts: np.ndarray) -> np.ndarray:
    """CSR row starts from the entries of each row (32-bit, as SciPy keeps them below 2^31 entries)."""
    indptr = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    return indptr.astype(np.int32) if indptr[-1] < 2**31 else indptr


class _Level:
    def __init__(self, level):
        self.A, self.P, self.R = _Csr(level.A), _Csr(level.P), _Csr(level.R)
        rows = self.A.shape[0]
        self.blocks = kernels.block_starts(rows, BLOCK_ROWS)
        diagonal = level.A.diagonal()
        self.inverse_diagonal = np.divide(1.0, diagonal, out=np.zeros(rows), where=diagonal != 0.0)
        self.x, self.residual, self.start = np.empty(rows), np.empty(rows), np.empty(rows)
        self.b_coarse = np.empty(self.R.shape[0])

    def smooth(self, b):
        """One symmetric Gauss-Seidel sweep (forward, then backward) on self.x."""
        for forward in (True, False):
            kernels.gauss_seidel(*self.A.arrays, self.inverse_diagonal, self.x, b, self.blocks, self.start, forward)


class VCycle:
    """x = M b, one V-cycle from x = 0 over ``levels`` (``classical_levels``, or a PyAMG hierarchy's ``levels``)."""

    def __init__(self, levels):
        self.levels = [_Level(level) for level in levels[:-1]]
        self.coarsest = np.linalg.pinv(levels[-1].A.toarray())
        self.shape = levels[0].A.shape
        self._fine = _Csr(levels[0].A)

    def __call__(self, b: np.ndarray) -> np.ndarray:
        return self._cycle(0, np.ascontiguousarray(b, dtype=np.float64)).copy()

    def _cycle(self, depth: int, b: np.ndarray) -> np.ndarray:
        if depth == len(self.levels):
            return self.coarsest @ b
        level = self.levels[depth]
        level.x[:] = 0.0
        level.smooth(b)
        kernels.residual(*level.A.arrays, level.x, b, level.residual)
        kernels.matvec(*level.R.arrays, level.residual, level.b_coarse, False)
        correction = self._cycle(depth + 1, level.b_coarse)
        kernels.matvec(*level.P.arrays, correction, level.x, True)
        level.smooth(b)
        return level.x

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """A x with the finest matrix, in parallel."""
        out = np.empty(self.shape[0])
        kernels.matvec(*self._fine.arrays, np.ascontiguousarray(x, dtype=np.float64), out, False)
        return out
