"""Numba kernels of the cell (link) list behind :mod:`pycpm.neighbors`."""

import math

import numba
import numpy as np

CHUNK = 256  # Particles a thread takes at a time in the fill, with one scratch row


@numba.njit(cache=True, parallel=True)
def bounds(positions):
    """Lower and upper corner of the positions' bounding box, and whether all are finite (NumPy's
    min and max along the first axis of an (n, 2) array run on one thread, about 4 ms each at 10^5)."""
    n, dim = positions.shape
    blocks = max(1, min(64, n // 4096))
    lower = np.full((blocks, dim), np.inf)
    upper = np.full((blocks, dim), -np.inf)
    finite = np.ones(blocks, dtype=np.bool_)
    for b in numba.prange(blocks):
        for i in range(b * n // blocks, (b + 1) * n // blocks):
            for a in range(dim):
                x = positions[i, a]
                if not math.isfinite(x):
                    finite[b] = False
                lower[b, a] = min(lower[b, a], x)
                upper[b, a] = max(upper[b, a], x)
    low = np.zeros(dim)
    high = np.zeros(dim)
    if n > 0:
        for a in range(dim):
            low[a] = lower[:, a].min()
            high[a] = upper[:, a].max()
    return low, high, finite.all()


@numba.njit(cache=True, parallel=True)
def cell_of_particles(positions, lower, cell_size, pad, strides):
    """Linear index of each particle's cell in a grid padded by ``pad`` cells on every side."""
    n, dim = positions.shape
    cells = np.empty(n, dtype=np.int64)
    for i in numba.prange(n):
        c = 0
        for a in range(dim):
            c += (int((positions[i, a] - lower[a]) / cell_size) + pad) * strides[a]
        cells[i] = c
    return cells


@numba.njit(cache=True)
def counting_sort(cells, n_cells):
    """Stable counting sort: the particle order by cell and each cell's start in it."""
    n = cells.shape[0]
    starts = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(n):
        starts[cells[i] + 1] += 1
    for c in range(n_cells):
        starts[c + 1] += starts[c]
    fill = starts[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cells[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, starts


@numba.njit(cache=True, parallel=True)
def gather_sorted(positions, cells, order):
    """Positions in the cell ``order``, padded to three columns (z = 0 in 2D), and their cells."""
    n, dim = positions.shape
    ordered = np.zeros((n, 3))
    sorted_cells = np.empty(n, dtype=cells.dtype)
    for p in numba.prange(n):
        i = order[p]
        for a in range(dim):
            ordered[p, a] = positions[i, a]
        sorted_cells[p] = cells[i]
    return ordered, sorted_cells


@numba.njit(cache=True, inline="always")
def _within(ordered, p, x, y, z, radius_squared):
    dx = ordered[p, 0] - x
    dy = ordered[p, 1] - y
    dz = ordered[p, 2] - z
    return dx * dx + dy * dy + dz * dz <= radius_squared


@numba.njit(cache=True, parallel=True)
def count_neighbours(ordered, cells, starts, runs, reach, radius_squared):
    """Per particle in cell order, how many others lie within the radius.

    ``ordered`` holds the positions sorted by cell and padded to three columns (z = 0 in
    2D, which leaves every squared distance as it is); ``cells`` their cells. Each entry
    of ``runs`` is the middle cell of 2 reach + 1 cells that follow one another along the
    last axis, so that their particles are one contiguous range of ``ordered``.
    """
    n = ordered.shape[0]
    counts = np.empty(n, dtype=np.int64)
    for q in numba.prange(n):
        x, y, z = ordered[q, 0], ordered[q, 1], ordered[q, 2]
        found = 0
        for s in range(runs.shape[0]):
            middle = cells[q] + runs[s]
            for p in range(starts[middle - reach], starts[middle + reach + 1]):
                if _within(ordered, p, x, y, z, radius_squared):
                    found += 1
        counts[q] = found - 1  # Itself, at distance zero
    return counts


@numba.njit(cache=True, parallel=True)
def fill_neighbours(ordered, cells, order, starts, runs, reach, radius_squared, offsets, longest):
    """Write each particle's neighbours into its CSR row (``offsets`` by particle), sorted by index.

    A row is first gathered into a scratch of ``longest`` + 1 entries, the largest count
    plus one, writing every candidate and advancing only past those within the radius: no
    branch on the distance test. The rows fit ``offsets`` because both kernels test distances
    with the same arithmetic (``_within``); keep it so.
    """
    n = ordered.shape[0]
    indices = np.empty(offsets[n], dtype=np.int32)
    chunks = (n + CHUNK - 1) // CHUNK
    for chunk in numba.prange(chunks):
        row = np.empty(longest + 1, dtype=np.int32)
        for q in range(chunk * CHUNK, min(n, (chunk + 1) * CHUNK)):
            x, y, z = ordered[q, 0], ordered[q, 1], ordered[q, 2]
            k = 0
            for s in range(runs.shape[0]):
                middle = cells[q] + runs[s]
                for p in range(starts[middle - reach], starts[middle + reach + 1]):
                    row[k] = order[p]
                    k += (p != q) & _within(ordered, p, x, y, z, radius_squared)
            # Insertion sort of the short row keeps the CSR canonical and deterministic;
            # rows of particles in cell order (``cell_order``) arrive almost sorted.
            for r in range(1, k):
                value = row[r]
                t = r - 1
                while t >= 0 and row[t] > value:
                    row[t + 1] = row[t]
                    t -= 1
                row[t + 1] = value
            begin = offsets[order[q]]
            indices[begin : begin + k] = row[:k]
    return indices


@numba.njit(cache=True, parallel=True)
def count_flagged(offsets, indices, flag):
    """Per particle, the number of its neighbours whose flag is set."""
    n = offsets.shape[0] - 1
    counts = np.zeros(n, dtype=np.int64)
    for i in numba.prange(n):
        c = 0
        for p in range(offsets[i], offsets[i + 1]):
            if flag[indices[p]]:
                c += 1
        counts[i] = c
    return counts


@numba.njit(cache=True, parallel=True)
def pair_flags(offsets, indices, flag):
    """Per pair, the flag of its neighbour."""
    n = offsets.shape[0] - 1
    flags = np.empty(indices.shape[0], dtype=np.bool_)
    for i in numba.prange(n):
        for p in range(offsets[i], offsets[i + 1]):
            flags[p] = flag[indices[p]]
    return flags


@numba.njit(cache=True, inline="always")
def squared_distance(positions, i, j):
    """|r_j - r_i|^2 for rows i and j of ``positions``."""
    r2 = 0.0
    for a in range(positions.shape[1]):
        d = positions[j, a] - positions[i, a]
        r2 += d * d
    return r2
