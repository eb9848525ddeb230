"""Neighbour search: a cell (link) list of cell size r_e / 2 giving a CSR neighbour list.

Every particle-pair kernel of pycpm (density, Taylor coefficients, PPE assembly)
reads the same list, so the PPE matrix has exactly its sparsity plus the diagonal.
"""

from dataclasses import dataclass
from functools import cached_property
from itertools import product
import math
import numba
import numpy as np


CHUNK = 256  # Particles a thread takes at a time in the fill, with one scratch row


@numba.njit(cache=True, parallel=True)
def bounds(positions):
    """Lower and upper corner of the positions' bounding box, and whether all are finite, on all threads
    (NumPy's min and max along the first axis run on one: docs/performance.md, serial steps)."""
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


@dataclass(frozen=True)
class NeighbourList:
    """Neighbours of every particle within the influence radius, in CSR form.

    Row ``i`` is ``indices[offsets[i]:offsets[i + 1]]``, sorted ascending; a
    particle is never its own neighbour; distances equal to the radius count.
    """

    offsets: np.ndarray
    indices: np.ndarray
    influence_radius: float

    @property
    def n_particles(self) -> int:
        return self.offsets.shape[0] - 1

    @property
    def n_pairs(self) -> int:
        return int(self.offsets[-1])

    def counts(self) -> np.ndarray:
        return np.diff(self.offsets)

    def count_flagged(self, flag: np.ndarray) -> np.ndarray:
        """Per particle, how many of its neighbours have ``flag`` set."""
        return count_flagged(self.offsets, self.indices, np.ascontiguousarray(flag, dtype=np.bool_))

    def pair_flags(self, flag: np.ndarray) -> np.ndarray:
        """Per pair, the ``flag`` of its neighbour (``flag[indices]``, on all threads)."""
        return pair_flags(self.offsets, self.indices, np.ascontiguousarray(flag, dtype=np.bool_))

    @cached_property
    def owner(self) -> np.ndarray:
        """Index of the particle that owns each pair (the row index, per pair), computed once."""
        return np.repeat(np.arange(self.n_particles), self.counts())

    def select(self, rows: np.ndarray, renumber: np.ndarray) -> tuple["NeighbourList", np.ndarray]:
        """The list of the particles ``rows`` (its row k is row ``rows[k]`` here) with each neighbour j renumbered
        ``renumber[j]`` and left out where that is negative, rows sorted ascending again; and, per pair of it, the
        pair here it comes from (to take per-pair arrays along)."""
        counts = self.counts()[rows]
        row = np.repeat(np.arange(len(rows)), counts)
        start = np.repeat(self.offsets[rows] - (np.cumsum(counts) - counts), counts)
        pairs = start + np.arange(len(row))
        column = renumber[self.indices[pairs]]
        kept = column >= 0
        order = np.lexsort((column[kept], row[kept]))
        pairs, row, column = pairs[kept][order], row[kept][order], column[kept][order]
        offsets = np.concatenate([[0], np.cumsum(np.bincount(row, minlength=len(rows)))]).astype(self.offsets.dtype)
        return NeighbourList(offsets, column.astype(self.indices.dtype), self.influence_radius), pairs


# Cells per influence radius of the search grid: a cell of r_e / 2 and runs of five cells
# scan 15.6 r_e^3 (3D) for the 4.2 r_e^3 of the sphere, against 27 r_e^3 with cells of r_e.
SUBDIVISION = 2


@dataclass(frozen=True)
class _CellGrid:
    order: np.ndarray  # The particles sorted by cell (stable)
    starts: np.ndarray  # Where each cell's particles begin in that order
    cells: np.ndarray  # The cell of each particle in that order
    ordered: np.ndarray  # Their positions, padded to three columns
    runs: np.ndarray  # Middle cells, relative, of the runs along the last axis that the search scans
    reach: int  # Cells each side of a particle's cell that the search scans


def _check_radius(influence_radius: float) -> None:
    if not influence_radius > 0:
        raise ValueError(f"influence radius must be positive, got {influence_radius}")


def _cell_grid(positions: np.ndarray, cell_size: float, reach: int) -> _CellGrid:
    if positions.ndim != 2 or positions.shape[1] not in (2, 3):
        raise ValueError(f"positions must have shape (n, 2) or (n, 3), got {positions.shape}")
    lower, upper, finite = bounds(positions)
    if not finite:
        raise ValueError("positions contain NaN or inf")
    dim = positions.shape[1]
    # Padding of ``reach`` cells on each side, so the runs never leave the grid.
    shape = np.floor((upper - lower) / cell_size).astype(np.int64) + 1 + 2 * reach
    strides = np.ones(dim, dtype=np.int64)
    for a in range(dim - 2, -1, -1):
        strides[a] = strides[a + 1] * shape[a + 1]
    cells = cell_of_particles(positions, lower, float(cell_size), reach, strides)
    order, starts = counting_sort(cells, int(np.prod(shape)))
    ordered, sorted_cells = gather_sorted(positions, cells, order)
    offsets = range(-reach, reach + 1)
    runs = np.array(
        sorted(int(np.dot(s, strides[:-1])) for s in product(offsets, repeat=dim - 1)),
        dtype=np.int64,
    )
    return _CellGrid(order, starts, sorted_cells, ordered, runs, reach)


def find_neighbours(positions: np.ndarray, influence_radius: float) -> NeighbourList:
    """All pairs closer than or at ``influence_radius``, by a cell list of a fraction of it."""
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    _check_radius(influence_radius)
    grid = _cell_grid(positions, influence_radius / SUBDIVISION, SUBDIVISION)
    radius_squared = float(influence_radius) ** 2
    counts = np.empty(len(positions), dtype=np.int64)
    counts[grid.order] = count_neighbours(grid.ordered, grid.cells, grid.starts, grid.runs, grid.reach, radius_squared)
    offsets = np.zeros(len(positions) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    longest = int(counts.max()) if len(counts) else 0
    indices = fill_neighbours(
        grid.ordered, grid.cells, grid.order, grid.starts, grid.runs, grid.reach, radius_squared, offsets, longest
    )
    return NeighbourList(offsets, indices, float(influence_radius))


def cell_order(positions: np.ndarray, influence_radius: float) -> np.ndarray:
    """A permutation that sorts particles by the search's cells, for memory locality of later
    kernels; the search's rows of particles in this order come out (almost) sorted."""
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    _check_radius(influence_radius)
    return _cell_grid(positions, influence_radius / SUBDIVISION, SUBDIVISION).order
