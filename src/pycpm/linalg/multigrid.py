"""A parallel V-cycle over a PyAMG hierarchy, the preconditioner of the ``amg`` solver.

PyAMG builds the levels (its set-up) but cycles through them on one thread; this V-cycle
runs the same cycle, level by level, with the Numba kernels of
:mod:`pycpm.linalg._multigrid_kernels`: symmetric Gauss-Seidel before and after the
coarse-grid correction (PyAMG's default for classical AMG), in blocks of consecutive rows
on the finer levels, a dense pseudo-inverse on the coarsest (PyAMG's ``pinv``).
"""

import numpy as np
import scipy.sparse

from pycpm.linalg import _multigrid_kernels as kernels

#: Rows per smoother block: levels of fewer rows are smoothed by plain Gauss-Seidel.
BLOCK_ROWS = 2048


class _Csr:
    """The arrays of a CSR matrix in the kernels' types, without copying.

    Unsigned indices (the signed ones viewed as such): Numba checks a signed index for
    wrapping around from the end, which halved the speed of the product (a 2D PPE matrix
    of 8.9x10^4 rows, 1.2x10^6 entries, one thread: 1.36 ms with int64 indices, 1.69 with
    int32, 0.65 with uint32; SciPy 0.74 ms).
    """

    def __init__(self, matrix):
        matrix = scipy.sparse.csr_array(matrix)
        if not matrix.has_sorted_indices:
            matrix.sort_indices()
        unsigned = np.uint32 if matrix.indices.dtype == np.int32 else np.uint64
        self.indptr = matrix.indptr.view(unsigned)
        self.indices = matrix.indices.view(unsigned)
        self.data = matrix.data.astype(np.float64, copy=False)
        self.shape = matrix.shape

    @property
    def arrays(self):
        return self.indptr, self.indices, self.data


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
    """x = M b, one V-cycle from x = 0 over the levels of a PyAMG ``MultilevelSolver``."""

    def __init__(self, hierarchy):
        self.levels = [_Level(level) for level in hierarchy.levels[:-1]]
        self.coarsest = np.linalg.pinv(hierarchy.levels[-1].A.toarray())
        self.shape = hierarchy.levels[0].A.shape
        self._fine = _Csr(hierarchy.levels[0].A)

    def __call__(self, b: np.ndarray) -> np.ndarray:
        return self._cycle(0, np.ascontiguousarray(b, dtype=np.float64)).copy()

    def _cycle(self, depth: int, b: np.ndarray) -> np.ndarray:
        if depth == len(self.levels):
            return self.coarsest @ b
        level = self.levels[depth]
        level.x[:] = 0.0
        level.smooth(b)
        kernels.residual(*level.A.arrays, level.x, b, level.residual)
        kernels.matvec(*level.R.arrays, level.residual, level.b_coarse)
        correction = self._cycle(depth + 1, level.b_coarse)
        kernels.add_matvec(*level.P.arrays, correction, level.x)
        level.smooth(b)
        return level.x

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """A x with the finest matrix, in parallel."""
        out = np.empty(self.shape[0])
        kernels.matvec(*self._fine.arrays, np.ascontiguousarray(x, dtype=np.float64), out)
        return out
