"""Trapped gas: closed voids in a run with air as gas that keeps what it closed over.

With air in the model, a void in the water that no air particle fills and that the water and
walls close off from the outside (a closed void larger than a gap, :class:`pycpm.physics.air.Space`)
is gas the case did not fill with particles: the cavity a breaking wave closes against a wall,
the empty top of a closed tank. At atmospheric pressure it would be a hole that the water falls
into unresisted. It holds instead the gas it closed over, at p_atm when it closed, on the adiabat
of the case's air (Eq. 20):

    p = p_atm (V_0 / V)^gamma,

V_0 the void's amount of gas (its volume at p_atm), V its volume now: the empty cells of the grid
plus the band of a quarter L0 between the free-surface particles and the cells they occupy (the
free surface lies half a spacing beyond the particles' centres, and a particle occupies the cells
within 0.75 L0 of its own), a quarter L0^dim for each free-surface particle that borders it. The
free-surface particles that border it take p (their Dirichlet value) instead of p_atm.

A void is followed from step to step by its cells: the gas of a void of the last step goes to the
voids of this step that overlap its cells, shared by the overlaps; a void that overlaps none closes
now, at p_atm. A void that opens to the outside or shrinks to a gap loses its gas.
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pycpm.physics.air import VENT_CELL, Space

#: Volume of the band between a free-surface particle and the cells of the grid it occupies, in L0^dim.
SURFACE_BAND = 0.25


@dataclass(frozen=True)
class TrappedGas:
    """The closed voids of a step: ``labels`` (the grid of :class:`~pycpm.physics.air.Space`, the trapped voids'
    labels, 0 elsewhere), ``low`` (its cell 0's corner), ``cell`` (its cell size [m]) and ``amount`` (per label, the
    gas as its volume at p_atm [m^dim]; 0 for labels that are not trapped voids)."""

    labels: np.ndarray
    low: np.ndarray
    cell: float
    amount: np.ndarray

    @staticmethod
    def none() -> "TrappedGas":
        return TrappedGas(np.zeros((0,), np.int64), np.zeros(0), 1.0, np.zeros(1))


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
    count = np.bincount(bordering, minlength=len(closed))
    count[0] = 0
    volume = (space.volume + SURFACE_BAND * count) * spacing**labels.ndim
    cell = VENT_CELL * spacing
    amount = _carried(labels, space.low, cell, last, volume, closed)
    ratio = np.divide(amount, volume, out=np.ones_like(volume), where=closed)
    gauge = atmospheric * (ratio**gamma - 1.0)
    return TrappedGas(labels, space.low, cell, amount), gauge[bordering]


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
