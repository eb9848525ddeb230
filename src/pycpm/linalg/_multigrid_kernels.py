"""Numba kernels of the V-cycle in :mod:`pycpm.linalg.multigrid`.

The smoother is Gauss-Seidel in blocks of consecutive rows: within a block each row uses its
block's newest values, across blocks the values of the sweep's start. The blocks depend on the
row count only, so the result is the same on any number of threads.
"""

import numba
import numpy as np


@numba.njit(cache=True, parallel=True)
def matvec(indptr, indices, data, x, out):
    """out = A x."""
    for i in numba.prange(indptr.shape[0] - 1):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * x[indices[k]]
        out[i] = s


@numba.njit(cache=True, parallel=True)
def add_matvec(indptr, indices, data, x, out):
    """out += A x."""
    for i in numba.prange(indptr.shape[0] - 1):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * x[indices[k]]
        out[i] += s


@numba.njit(cache=True, parallel=True)
def residual(indptr, indices, data, x, b, out):
    """out = b - A x."""
    for i in numba.prange(indptr.shape[0] - 1):
        s = b[i]
        for k in range(indptr[i], indptr[i + 1]):
            s -= data[k] * x[indices[k]]
        out[i] = s


@numba.njit(cache=True, parallel=True)
def gauss_seidel(indptr, indices, data, inverse_diagonal, x, b, block_starts, start, forward):
    """One Gauss-Seidel sweep over each block of rows [block_starts[k], block_starts[k + 1]), forward or backward.

    Each row adds its residual over its diagonal to x (the same update as solving the row for
    its unknown, without telling the diagonal apart from the other entries: 0.11 against
    0.19 ms a sweep of a 1.3x10^4-row PPE matrix on two threads). ``start`` receives x as it
    was before the sweep: the values read from other blocks. A row with a zero diagonal
    (``inverse_diagonal`` 0) is left as it is, as in PyAMG's Gauss-Seidel.
    """
    for i in numba.prange(x.shape[0]):
        start[i] = x[i]
    for block in numba.prange(block_starts.shape[0] - 1):
        lo, hi = block_starts[block], block_starts[block + 1]
        for step in range(hi - lo):
            i = lo + step if forward else hi - 1 - step
            s = b[i]
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                s -= data[k] * (x[j] if lo <= j < hi else start[j])
            x[i] += s * inverse_diagonal[i]


def block_starts(rows: int, block_rows: int) -> np.ndarray:
    """Boundaries of the smoother's blocks: ``rows`` cut into pieces of about ``block_rows`` consecutive rows."""
    blocks = max(1, rows // block_rows)
    return np.linspace(0, rows, blocks + 1).round().astype(np.int64)
