"""Trapped gas: closed voids in a run with air as gas that keeps what it closed over.

With air in the model, a void in the water that no air particle fills and that the water and
walls close off from the outside (a closed void larger than a gap, :class:`pycpm.physics.air.Space`)
is gas the case did not fill with particles: the cavity a breaking wave closes against a wall,
the empty top of a closed tank. At atmospheric pressure it would be a hole that the water falls
into unresisted. It holds instead the gas it closed over, at p_atm when it closed, on the adiabat
of the case's air (Eq. 20):

    p = p_atm (V_0 / V)^gamma,

V_0 the void's amount of gas (its volume at p_atm), V its volume now: the empty cells of the grid
plus a band a quarter L0 deep along its rim (the free surface lies half a spacing beyond the
particles' centres, and a particle occupies the cells within 0.75 L0 of its own). The rim's length
(area in 3D) is the count of the void's cell faces on occupied cells times the face's size, over
the mean of that count for a straight rim of any direction (4/pi in 2D, 3/2 in 3D). It reads the
grid only, not the free-surface flags. The free-surface particles that border the void take p
(their Dirichlet value) instead of p_atm.

A void is followed from step to step by its cells: the gas of a void of the last step goes to the
voids of this step that overlap its cells, shared by the overlaps; a void that overlaps none closes
now, at p_atm. A void that opens to the outside or shrinks to a gap loses its gas.
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pycpm.physics.air import VENT_CELL, Space

#: Depth of the band between the free surface and the cells of the grid that its particles occupy, in L0.
SURFACE_BAND = 0.25
#: Mean count of the grid's cell faces per unit of a straight rim's length (2D) or area (3D), over its directions.
FACES_PER_RIM = {2: 4.0 / np.pi, 3: 1.5}


@dataclass(frozen=True)
class TrappedGas:
    """The closed voids of a step: ``labels`` (the grid of :class:`~pycpm.physics.air.Space`, the trapped voids'
    labels, 0 elsewhere), ``low`` (its cell 0's corner), ``cell`` (its cell size [m]), ``amount`` (per label, the
    gas as its volume at p_atm [m^dim]; 0 for labels that are not trapped voids) and ``gauge`` (per label, its gauge
    pressure [Pa])."""

    labels: np.ndarray
    low: np.ndarray
    cell: float
    amount: np.ndarray
    gauge: np.ndarray

    @staticmethod
    def none() -> "TrappedGas":
        return TrappedGas(np.zeros((0,), np.int64), np.zeros(0), 1.0, np.zeros(1), np.zeros(1))

    def gauge_range(self) -> tuple[float, float] | None:
        """The least and largest gauge pressure of the trapped voids [Pa]; None without any."""
        trapped = self.amount > 0
        return (float(self.gauge[trapped].min()), float(self.gauge[trapped].max())) if trapped.any() else None


def trapped_gas(
    space: Space, surface: np.ndarray, spacing: float, last: TrappedGas, gamma: float, atmospheric: float
) -> tuple[TrappedGas, np.ndarray]:
    """The trapped voids of this step (their gas carried over from ``last``) and per particle the gauge pressure of
    the void that it borders, for the free-surface particles ``surface`` that border one (0 elsewhere)."""
    closed = space.closed
    labels = np.where(closed[space.labels], space.labels, 0)
    if not labels.any():
        return TrappedGas.none(), np.zeros(len(surface))
    bordering = ndimage.maximum_filter(labels, size=space.border)[space.cells]
    bordering[~surface] = 0
    dim, cell = labels.ndim, VENT_CELL * spacing
    rim = _rim_faces(labels, len(closed)) * cell ** (dim - 1) / FACES_PER_RIM[dim]
    volume = space.volume * spacing**dim + SURFACE_BAND * spacing * rim
    amount = _carried(labels, space.low, cell, last, volume, closed)
    ratio = np.divide(amount, volume, out=np.ones_like(volume), where=closed)
    gauge = atmospheric * (ratio**gamma - 1.0)
    return TrappedGas(labels, space.low, cell, amount, gauge), gauge[bordering]


def _rim_faces(labels: np.ndarray, count: int) -> np.ndarray:
    """Per label, the faces between its cells and occupied cells (label 0)."""
    faces = np.zeros(count)
    for axis in range(labels.ndim):
        along = np.moveaxis(labels, axis, 0)
        low, high = along[:-1], along[1:]
        faces += np.bincount(low[(low > 0) & (high == 0)], minlength=count)
        faces += np.bincount(high[(high > 0) & (low == 0)], minlength=count)
    return faces


def _carried(labels, low, cell, last: TrappedGas, volume, closed) -> np.ndarray:
    """Per label of ``labels``, the gas of the last step's voids that overlap its cells, shared by the overlaps;
    its ``volume`` where it overlaps none (it closes now, at p_atm)."""
    amount = np.where(closed, volume, 0.0)
    if last.labels.size == 0 or not last.amount.any():
        return amount
    cells = np.argwhere(labels > 0)
    mine = labels[tuple(cells.T)]
    centre = low + (cells + 0.5) * cell
    before = np.floor((centre - last.low) / last.cell).astype(np.int64)
    inside = np.all((before >= 0) & (before < np.array(last.labels.shape)), axis=1)
    theirs = np.zeros(len(cells), np.int64)
    theirs[inside] = last.labels[tuple(before[inside].T)]
    pairs = theirs > 0
    if not pairs.any():
        return amount
    pair, overlap = np.unique(np.stack([theirs[pairs], mine[pairs]], 1), axis=0, return_counts=True)
    share = overlap / np.bincount(pair[:, 0], weights=overlap, minlength=len(last.amount))[pair[:, 0]]
    carried = np.bincount(pair[:, 1], weights=share * last.amount[pair[:, 0]], minlength=len(amount))
    gets = np.bincount(pair[:, 1], minlength=len(amount)) > 0
    amount[gets] = carried[gets]
    return amount
