"""Compressible air (seed §3.3): the polytropic closure (Eqs. 20-21), the phases of a water-air step and the
air particles whose pressure is held (voids inside a pocket).

Air follows p / rho^gamma = const (Eq. 20) on the adiabat through the fluid's
reference state (``density`` at ``atmospheric_pressure``): rho = rho_ref (p / p_atm)^(1/gamma).
Its PPE row (Eq. 21) comes from the continuity equation D rho / Dt = -rho div(v) and
Eq. (20) linearised about the particle's pressure p^n of the last step,
p^(n+1) - p^n = -gamma p^n dt div(v^(n+1)), with v^(n+1) = v* - dt grad(p^(n+1)) / rho:

    div(grad p / rho) - (p^(n+1) - p^n) / (gamma p^n dt^2) = div(v*) / dt      (absolute p),

the water row plus ``compressibility`` c = 1 / (gamma p^n dt^2) on the diagonal and
-c (p^n - p_atm) in the source of the gauge-pressure system. Linearising about the
particle's current state rather than the initial one keeps a large compression on the
adiabat to O((dt div v)^2) a step.

The seed writes Eq. (21) with the density source (rho0 - rho*) of Eq. (5), which makes the air's state
its measured density rho* alone, with no memory of p^n; with that source air at rest in a closed box
goes unstable, with the velocity source above it stays at rest (docs/theory.md, "Water and compressible air").

At the scale of a particle the Laplacian outweighs c by gamma p dt^2 / (rho L0^2),
about 10^3 at L0 = 5 mm and dt = 0.5 ms: the air is stiff only at the scale of a pocket.
"""

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

from pycpm.neighbours import NeighbourList, squared_distance
from pycpm.particles import Kind, ParticleSet
from pycpm.physics.boundary import adjacent_fluid

#: A particle with one of the other phase within this distance (in units of L0) is in the
#: first layer at the water-air interface, L0/2 from it; the second layer is 3 L0/2 from it.
INTERFACE_REACH = 1.5


def state_density(
    pressure: np.ndarray, reference_density: np.ndarray, gamma: np.ndarray, reference_pressure: float
) -> np.ndarray:
    """Eq. (20): rho = rho_ref (p / p_ref)^(1/gamma), ``pressure`` absolute."""
    return reference_density * (pressure / reference_pressure) ** (1.0 / gamma)


def compressibility(pressure: np.ndarray, gamma: np.ndarray, dt: float) -> np.ndarray:
    """Diagonal term 1 / (gamma p^n dt^2) of the air rows of the PPE (Eq. 21), ``pressure`` absolute."""
    return 1.0 / (gamma * pressure * dt * dt)


@numba.njit(cache=True, parallel=True)
def interface_layers(positions, offsets, indices, is_fluid, phase, reach):
    """Distance of each fluid particle to the water-air interface, in units of L0, by its layer: 0.5 with a
    particle of another ``phase`` within ``reach`` (the first layer), 1.5 with one only farther away in
    its support (the second), 1 (unused) with none."""
    n = offsets.shape[0] - 1
    layer = np.ones(n)
    limit = reach * reach
    for i in numba.prange(n):
        if not is_fluid[i]:
            continue
        nearest = np.inf
        for p in range(offsets[i], offsets[i + 1]):
            j = indices[p]
            if is_fluid[j] and phase[j] != phase[i]:
                nearest = min(nearest, squared_distance(positions, i, j))
        if nearest <= limit:
            layer[i] = 0.5
        elif nearest < np.inf:
            layer[i] = 1.5
    return layer


@dataclass(frozen=True)
class Phases:
    """Per particle: its phase (fluid index), its density for the pair weights of Eqs. (18)-(19) and the dummies'
    heads, its distance to the water-air interface in L0 (None in single-phase runs), which fluid particles
    are air, and which fluid particles have the other phase in their support (first or second layer)."""

    phase: np.ndarray
    pair_density: np.ndarray
    layer: np.ndarray | None
    air: np.ndarray
    interface: np.ndarray


def phases(
    positions: np.ndarray,
    neighbours: NeighbourList,
    particles: ParticleSet,
    compressible: np.ndarray,
    gamma: np.ndarray,
    atmospheric_pressure: float,
    spacing: float,
) -> Phases:
    """The :class:`Phases` of the step at ``positions``.

    Water: its reference density. Air: its state at p^n on the adiabat (Eq. 20). Walls and
    dummies: the phase, density and distance of the fluid beside them, so that a wall
    under air carries the air's hydrostatics, not the water's.
    """
    p = particles
    fluid = p.kind == Kind.FLUID
    air = fluid & compressible[p.fluid]
    if not air.any():
        return Phases(p.fluid, p.reference_density, None, air, np.zeros(len(p), bool))
    density = p.reference_density.copy()
    density[air] = air_density(p, air, gamma, atmospheric_pressure)
    reach = INTERFACE_REACH * spacing
    layer = interface_layers(positions, neighbours.offsets, neighbours.indices, fluid, p.fluid, reach)
    source = adjacent_fluid(positions, neighbours, p.kind, p.nearest_wall)
    found = source >= 0
    phase = p.fluid.copy()
    for values in (phase, density, layer):
        values[found] = values[source[found]]
    return Phases(phase, density, layer, air, fluid & (layer != 1.0))


def air_density(particles: ParticleSet, air: np.ndarray, gamma: np.ndarray, atmospheric_pressure: float) -> np.ndarray:
    """Eq. (20): the density of the air particles ``air`` at their absolute pressure."""
    p = particles
    return state_density(p.pressure[air], p.reference_density[air], gamma[p.fluid[air]], atmospheric_pressure)


#: The grid of :func:`vented`: cells of this size (in L0), each particle covering the cells whose centres lie
#: within OCCUPIED_REACH (in L0) of its own cell's centre, so that particles up to 1.5 L0 apart leave no gap.
VENT_CELL, OCCUPIED_REACH = 0.5, 0.75


def _ball(dim: int, radius: float) -> np.ndarray:
    """The cells within ``radius`` (in cells) of a centre cell, as an ndimage structuring element."""
    reach = int(np.floor(radius))
    axes = np.meshgrid(*[np.arange(-reach, reach + 1)] * dim, indexing="ij")
    return sum(axis**2 for axis in axes) <= radius**2 + 1e-9


def vented(positions: np.ndarray, spacing: float) -> np.ndarray:
    """Per particle: whether it borders space that is open to the outside of the particles' bounding box.

    The space around the particles is a grid of cells L0/2 across; a cell is occupied when its
    centre lies within 3 L0/4 of a particle's cell (any kind: fluid, wall, dummy), so that a lattice
    of particles up to 1.5 L0 apart is closed. The empty cells connected (across faces) to the padded
    box's corner are the atmosphere; a particle is vented when an atmospheric cell lies within
    3 L0/4 + one cell of its cell. A void inside a pocket of air, closed by water and walls, is
    empty but not connected: its particles are not vented, whatever their height.
    """
    dim = positions.shape[1]
    cell = VENT_CELL * spacing
    reach = OCCUPIED_REACH / VENT_CELL
    pad = int(np.ceil(reach)) + 2
    low = positions.min(axis=0) - pad * cell
    index = np.floor((positions - low) / cell).astype(np.int64)
    shape = tuple(index.max(axis=0) + pad + 1)
    occupied = np.zeros(shape, bool)
    occupied[tuple(index.T)] = True
    occupied = ndimage.binary_dilation(occupied, structure=_ball(dim, reach))
    labels, _ = ndimage.label(~occupied)
    atmosphere = labels == labels[(0,) * dim]
    near = ndimage.binary_dilation(atmosphere, structure=_ball(dim, reach + 1.0))
    return near[tuple(index.T)]


def held_particles(
    positions: np.ndarray,
    surface: np.ndarray,
    interface: np.ndarray,
    air: np.ndarray,
    fluid_neighbours: np.ndarray,
    spacing: float,
) -> np.ndarray:
    """Free-surface particles whose pressure is the mean of their neighbours' instead of p_atm.

    A void at the water-air interface is a gap the air has not filled yet, and a void in air is
    inside a pocket: p_atm there would put an atmospheric hole into compressed air. Such a
    particle vents to p_atm only where its void is open to the outside (:func:`vented`): the top of
    air in an open tank or leg, at any height. A particle without fluid neighbours is not held.
    """
    candidates = surface & (interface | air) & (fluid_neighbours > 0)
    if not candidates.any():
        return candidates
    return candidates & ~vented(positions, spacing)
