"""Numba kernels of :mod:`pycpm.linalg.multigrid`: the V-cycle's products and smoother, the set-up's
strength, interpolation and sparse products.

The smoother is Gauss-Seidel in blocks of consecutive rows: within a block each row uses its
block's newest values, across blocks the values of the sweep's start. The blocks depend on the
row count only, so the result is the same on any number of threads.
"""

import numba
import numpy as np


@numba.njit(cache=True, parallel=True)
def matvec(indptr, indices, data, x, out, add):
    """out = A x, or out += A x with ``add``."""
    for i in numba.prange(indptr.shape[0] - 1):
        s = out[i] if add else 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * x[indices[k]]
        out[i] = s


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


@numba.njit(cache=True)
def _strong_threshold(indptr, indices, data, i, theta):
    """theta max_(k != i) |a_ik|: an off-diagonal entry of row i at least this large (and nonzero) is strong."""
    largest = 0.0
    for k in range(indptr[i], indptr[i + 1]):
        if indices[k] != i:
            largest = max(largest, abs(data[k]))
    return theta * largest


@numba.njit(cache=True)
def _is_strong(indices, data, i, k, threshold):
    return indices[k] != i and data[k] != 0.0 and abs(data[k]) >= threshold


@numba.njit(cache=True, parallel=True)
def strong_counts(indptr, indices, data, theta, counts):
    """Strong connections of each row (classical measure): off-diagonal |a_ij| >= theta max_(k != i) |a_ik|."""
    for i in numba.prange(indptr.shape[0] - 1):
        threshold = _strong_threshold(indptr, indices, data, i, theta)
        count = 0
        for k in range(indptr[i], indptr[i + 1]):
            if _is_strong(indices, data, i, k, threshold):
                count += 1
        counts[i] = count


@numba.njit(cache=True, parallel=True)
def strong_fill(indptr, indices, data, theta, strong_indptr, strong_indices):
    """The columns of the strong connections counted by ``strong_counts``, in the row's order."""
    for i in numba.prange(indptr.shape[0] - 1):
        threshold = _strong_threshold(indptr, indices, data, i, theta)
        at = strong_indptr[i]
        for k in range(indptr[i], indptr[i + 1]):
            if _is_strong(indices, data, i, k, threshold):
                strong_indices[at] = indices[k]
                at += 1


@numba.njit(cache=True, parallel=True)
def interpolation_counts(strong_indptr, strong_indices, coarse, counts):
    """Entries of each row of the direct interpolation: 1 for a coarse point, its strong coarse neighbours else."""
    for i in numba.prange(coarse.shape[0]):
        if coarse[i] >= 0:
            counts[i] = 1
        else:
            count = 0
            for k in range(strong_indptr[i], strong_indptr[i + 1]):
                if coarse[strong_indices[k]] >= 0:
                    count += 1
            counts[i] = count


@numba.njit(cache=True, parallel=True)
def interpolation_fill(indptr, indices, data, strong_indptr, strong_indices, coarse, p_indptr, p_indices, p_data):
    """Direct interpolation (Stueben 2001, Trottenberg et al. 2001, App. A.7.2) of each fine point from its
    strong coarse neighbours C_i, negative and positive couplings apart:

        w_ij = -alpha_i a_ij / a_ii (a_ij < 0),  w_ij = -beta_i a_ij / a_ii (a_ij > 0),
        alpha_i = sum_(k != i, a_ik < 0) a_ik / sum_(k in C_i, a_ik < 0) a_ik, beta_i likewise for a_ik > 0;

    where C_i holds no positive coupling, the positive ones are added to the diagonal (beta_i = 0).
    """
    for i in numba.prange(coarse.shape[0]):
        at = p_indptr[i]
        if coarse[i] >= 0:
            p_indices[at] = coarse[i]
            p_data[at] = 1.0
            continue
        diagonal = negative = positive = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j, a = indices[k], data[k]
            if j == i:
                diagonal += a
            elif a < 0.0:
                negative += a
            else:
                positive += a
        # The strong coarse couplings: their entries of A (strong connections are a subset of the row's columns).
        negative_coarse = positive_coarse = 0.0
        for s in range(strong_indptr[i], strong_indptr[i + 1]):
            j = strong_indices[s]
            if coarse[j] >= 0:
                a = _entry(indptr, indices, data, i, j)
                if a < 0.0:
                    negative_coarse += a
                else:
                    positive_coarse += a
        alpha = negative / negative_coarse if negative_coarse != 0.0 else 0.0
        if positive_coarse != 0.0:
            beta = positive / positive_coarse
        else:
            beta = 0.0
            diagonal += positive
        for s in range(strong_indptr[i], strong_indptr[i + 1]):
            j = strong_indices[s]
            if coarse[j] >= 0:
                a = _entry(indptr, indices, data, i, j)
                p_indices[at] = coarse[j]
                p_data[at] = -(alpha if a < 0.0 else beta) * a / diagonal
                at += 1


@numba.njit(cache=True)
def _entry(indptr, indices, data, i, j):
    """a_ij of a CSR matrix (sorted or not): a scan of row i."""
    for k in range(indptr[i], indptr[i + 1]):
        if indices[k] == j:
            return data[k]
    return 0.0


@numba.njit(cache=True, parallel=True)
def product_counts(a_indptr, a_indices, b_indptr, b_indices, columns, chunks, counts):
    """Entries of each row of the sparse product A B (in ``chunks`` of rows, one marker array each)."""
    rows = a_indptr.shape[0] - 1
    for chunk in numba.prange(chunks):
        marker = np.full(columns, -1, dtype=np.int64)
        for i in range(chunk * rows // chunks, (chunk + 1) * rows // chunks):
            count = 0
            for ka in range(a_indptr[i], a_indptr[i + 1]):
                m = a_indices[ka]
                for kb in range(b_indptr[m], b_indptr[m + 1]):
                    j = b_indices[kb]
                    if marker[j] != i:
                        marker[j] = i
                        count += 1
            counts[i] = count


@numba.njit(cache=True, parallel=True)
def product_fill(
    a_indptr, a_indices, a_data, b_indptr, b_indices, b_data, columns, chunks, c_indptr, c_indices, c_data
):
    """The entries of A B counted by ``product_counts``; each row's columns in order of first appearance."""
    rows = a_indptr.shape[0] - 1
    for chunk in numba.prange(chunks):
        position = np.full(columns, -1, dtype=np.int64)
        for i in range(chunk * rows // chunks, (chunk + 1) * rows // chunks):
            start = c_indptr[i]
            end = start
            for ka in range(a_indptr[i], a_indptr[i + 1]):
                m, a = a_indices[ka], a_data[ka]
                for kb in range(b_indptr[m], b_indptr[m + 1]):
                    j = b_indices[kb]
                    if position[j] < start:
                        position[j] = end
                        c_indices[end] = j
                        c_data[end] = a * b_data[kb]
                        end += 1
                    else:
                        c_data[position[j]] += a * b_data[kb]
