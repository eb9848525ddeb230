"""Neighbour search: a cell (link) list of cell size r_e / 2 giving a CSR neighbour list.

Every particle-pair kernel of pycpm (density, Taylor coefficients, PPE assembly)
reads the same list, so the PPE matrix has exactly its sparsity plus the diagonal.
"""

from dataclasses import dataclass
from functools import cached_property
from itertools import product

import numpy as np

from pycpm import _neighbour_kernels as kernels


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
        return kernels.count_flagged(self.offsets, self.indices, np.ascontiguousarray(flag, dtype=np.bool_))

    def pair_flags(self, flag: np.ndarray) -> np.ndarray:
        """Per pair, the ``flag`` of its neighbour (``flag[indices]``, on all threads)."""
        return kernels.pair_flags(self.offsets, self.indices, np.ascontiguousarray(flag, dtype=np.bool_))

    @cached_property
    def owner(self) -> np.ndarray:
        """Index of the particle that owns each pair (the row index, per pair), computed once."""
        return np.repeat(np.arange(self.n_particles), self.counts())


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
    lower, upper, finite = kernels.bounds(positions)
    if not finite:
        raise ValueError("positions contain NaN or inf")
    dim = positions.shape[1]
    # Padding of ``reach`` cells on each side, so the runs never leave the grid.
    shape = np.floor((upper - lower) / cell_size).astype(np.int64) + 1 + 2 * reach
    strides = np.ones(dim, dtype=np.int64)
    for a in range(dim - 2, -1, -1):
        strides[a] = strides[a + 1] * shape[a + 1]
    cells = kernels.cell_of_particles(positions, lower, float(cell_size), reach, strides)
    order, starts = kernels.counting_sort(cells, int(np.prod(shape)))
    ordered, sorted_cells = kernels.gather_sorted(positions, cells, order)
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
    counts[grid.order] = kernels.count_neighbours(
        grid.ordered, grid.cells, grid.starts, grid.runs, grid.reach, radius_squared
    )
    offsets = np.zeros(len(positions) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    longest = int(counts.max()) if len(counts) else 0
    indices = kernels.fill_neighbours(
        grid.ordered, grid.cells, grid.order, grid.starts, grid.runs, grid.reach, radius_squared, offsets, longest
    )
    return NeighbourList(offsets, indices, float(influence_radius))


def cell_order(positions: np.ndarray, influence_radius: float) -> np.ndarray:
    """A permutation that sorts particles by the search's cells, for memory locality of later
    kernels; the search's rows of particles in this order come out (almost) sorted."""
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    _check_radius(influence_radius)
    return _cell_grid(positions, influence_radius / SUBDIVISION, SUBDIVISION).order
