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

A void is followed from step to step by its cells: the gas of a void of the last step is shared
between open space and this step's closed voids by how many of its cells each holds now (cells now
occupied or in a gap take none), and the closed voids keep their shares. A void that opens loses
the share of the part that opened, one that shrinks to a gap loses its gas, and a void that holds
none of the last step's gas closes now, at p_atm. A void that an air particle borders is inside a
pocket of air, not trapped gas. Free-surface particles that also border open space keep p_atm.

The option ``numerics.trapped_gas`` switches it on (off by default: docs/theory.md, venting).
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
    space: Space,
    surface: np.ndarray,
    air: np.ndarray,
    spacing: float,
    last: TrappedGas,
    gamma: float,
    atmospheric: float,
) -> tuple[TrappedGas, np.ndarray]:
    """The trapped voids of this step (their gas carried over from ``last``) and per particle the gauge pressure of
    the void that it borders, for the free-surface particles ``surface`` that border one and no open space (0
    elsewhere). A closed void that an ``air`` particle borders lies inside a pocket of air, whose particles hold
    its pressure (:func:`pycpm.physics.air.closed_voids`): it is not trapped gas."""

    def near(grid):  # Per particle, the largest label of ``grid`` within the border of its cell
        return ndimage.maximum_filter(grid, size=space.border)[space.cells]

    trapped = space.closed.copy()
    if trapped.any() and air.any():
        trapped[near(np.where(trapped[space.labels], space.labels, 0))[air]] = False
    labels = np.where(trapped[space.labels], space.labels, 0)
    if not labels.any():
        return TrappedGas.none(), np.zeros(len(surface))
    bordering = near(labels)
    bordering[~surface | space.vented] = 0
    dim, cell = labels.ndim, VENT_CELL * spacing
    rim = _rim_faces(labels, len(trapped)) * cell ** (dim - 1) / FACES_PER_RIM[dim]
    volume = space.volume * spacing**dim + SURFACE_BAND * spacing * rim
    amount = _carried(space, trapped, cell, last, volume)
    ratio = np.divide(amount, volume, out=np.ones_like(volume), where=trapped)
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


def _carried(space: Space, trapped: np.ndarray, cell: float, last: TrappedGas, volume: np.ndarray) -> np.ndarray:
    """Per label of ``space``, the gas of the last step's trapped voids shared between open space and this step's
    ``trapped`` voids by how many of their cells each holds now (cells now occupied or in a gap take no share), kept
    by the trapped voids; a trapped void that holds none of them closes now, at p_atm (its ``volume``)."""
    amount = np.where(trapped, volume, 0.0)
    if last.labels.size == 0 or not last.amount.any():
        return amount
    cells = np.argwhere(last.labels > 0)
    theirs = last.labels[tuple(cells.T)]
    now = np.floor((last.low + (cells + 0.5) * last.cell - space.low) / cell).astype(np.int64)
    inside = np.all((now >= 0) & (now < np.array(space.labels.shape)), axis=1)
    mine = np.zeros(len(cells), np.int64)
    mine[inside] = space.labels[tuple(now[inside].T)]  # 0: occupied now
    outside = space.labels.flat[0]  # The padded box's corner: open space
    pairs = (mine > 0) & (trapped[mine] | (mine == outside))  # Gaps are water's: they take no share
    if not pairs.any():
        return amount
    key, overlap = np.unique(theirs[pairs] * len(amount) + mine[pairs], return_counts=True)  # One key per pair
    old, new = np.divmod(key, len(amount))
    share = overlap / np.bincount(old, weights=overlap, minlength=len(last.amount))[old]
    carried = np.bincount(new, weights=share * last.amount[old], minlength=len(amount))
    takes = trapped & (np.bincount(new, minlength=len(amount)) > 0)
    amount[takes] = carried[takes]
    return amount
