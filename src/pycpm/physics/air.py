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

import math
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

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
    air_anywhere: bool | None = None,
) -> Phases:
    """The :class:`Phases` of the step at ``positions``.

    Water: its reference density. Air: its state at p^n on the adiabat (Eq. 20). Walls and
    dummies: the phase, density and distance of the fluid beside them, so that a wall
    under air carries the air's hydrostatics, not the water's. ``air_anywhere``: whether the run has air
    particles anywhere (over processes, on another rank too); by default whether these particles have.
    """
    p = particles
    fluid = p.kind == Kind.FLUID
    air = fluid & compressible[p.fluid]
    if not (air.any() if air_anywhere is None else air_anywhere):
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


#: The grid of :func:`open_space`: cells of this size (in L0); a particle occupies the cube of cells within
#: OCCUPIED_REACH cells of its own along every axis (1.5 L0 across), so that particles up to 1.5 L0 apart leave no
#: face-connected gap.
VENT_CELL, OCCUPIED_REACH = 0.5, 1
#: A closed void of at most this much empty space (in L0^dim, outside the occupied cubes) is a gap in the fluid;
#: a larger one is unmodelled gas (the empty top of a closed tank that the case fills with water only).
GAP_VOLUME = 16.0


@dataclass(frozen=True)
class Space:
    """The empty space around the particles (:func:`open_space`): per particle ``vented`` and ``ambient``; the grid
    behind them: ``labels`` (face-connected sets of empty cells, 0 the occupied cells), ``low`` (the position of
    cell 0's corner), ``cells`` (each particle's cell), ``volume`` (per label, its empty space in L0^dim), ``closed``
    (per label: a closed void larger than a gap) and ``border`` (the width of the cube within which a particle
    borders a cell)."""

    vented: np.ndarray
    ambient: np.ndarray
    labels: np.ndarray
    low: np.ndarray
    cells: tuple
    volume: np.ndarray
    closed: np.ndarray
    border: int


def open_space(
    positions: np.ndarray, spacing: float, reduce: Callable | None = None, marks: np.ndarray | None = None
) -> Space:
    """Per particle: whether it borders space open to the outside of the particles' bounding box (``vented``),
    and whether it borders open space or a closed void larger than a gap (``ambient``).

    The space around the particles is a grid of cells L0/2 across; a particle (any kind: fluid,
    wall, dummy) occupies the 3^dim cells around its own, so that a lattice of particles up to 1.5 L0
    apart is closed. The empty cells connected (across faces) to the padded box's corner are open
    space; the other face-connected sets of empty cells are closed voids, gaps when they hold at most
    GAP_VOLUME L0^dim. A particle borders a set when one of the set's cells lies within two cells of
    its own along every axis. A void inside a pocket of air, closed by water and walls, is empty but
    not open: its particles are not vented, whatever their height. Cube filters are separable (one
    pass per axis), which keeps this at a few per cent of a step.

    Over processes each rank holds some of the particles: ``reduce(array, op)`` gives ``array`` reduced over the
    ranks (``op`` "min" or "max", elementwise), and only the rows ``marks`` (the rank's own particles; all rows by
    default) mark their cells. The grid is then the whole run's: its corner and extent reduced over the ranks,
    its occupied cells the union of the ranks' marks, so that every rank labels the grid one process would, and
    ``vented`` and ``ambient`` of each of its rows are one process's.
    """
    reduce = reduce or (lambda array, op: array)
    dim = positions.shape[1]
    cell = VENT_CELL * spacing
    pad = OCCUPIED_REACH + 3
    marked = positions if marks is None else positions[marks]
    low = reduce(marked.min(axis=0, initial=np.inf), "min") - pad * cell
    index = np.floor((positions - low) / cell).astype(np.int64)
    top = np.floor((marked.max(axis=0, initial=-np.inf) - low) / cell)
    shape = tuple(reduce(top, "max").astype(np.int64) + pad + 1)
    occupied = np.zeros(shape, np.uint8)
    occupied[tuple((index if marks is None else index[marks]).T)] = 1
    occupied = reduce(occupied, "max").astype(bool)
    occupied = ndimage.maximum_filter(occupied, size=2 * OCCUPIED_REACH + 1)
    labels, _ = ndimage.label(~occupied)
    sizes = np.bincount(labels.ravel()) * VENT_CELL**dim
    large = sizes > GAP_VOLUME
    large[0] = False  # Label 0: the occupied cells
    border = 2 * OCCUPIED_REACH + 3
    at = tuple(index.T)
    outside = labels[(0,) * dim]
    vented = ndimage.maximum_filter(labels == outside, size=border)[at]
    ambient = ndimage.maximum_filter(large[labels], size=border)[at]
    closed = large.copy()
    closed[outside] = False
    return Space(vented, vented | ambient, labels, low, at, sizes, closed, border)


def closed_voids(
    surface: np.ndarray,
    interface: np.ndarray,
    air: np.ndarray,
    fluid_neighbours: np.ndarray,
    space: Space,
    at_atmosphere: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Free-surface particles of a run with air whose void is closed off from the outside (``space``: the
    :class:`Space` of :func:`open_space`):
    with air in the model such a void is a gap in the modelled fluid, not atmosphere, and p_atm there
    would put an atmospheric hole into it. Returns two masks:

    - ``held``: particles of the air or at the water-air interface whose void is not open (a gap inside
      a pocket, or one the air has not filled yet): their pressure is the mean of their neighbours' (a
      mean row).
    - ``filled``: water away from the interface that borders no open space and no void larger than a
      gap (GAP_VOLUME) and was not at atmospheric pressure (``at_atmosphere``: a free surface of the
      last step): a gap that opened inside the water, where a flow turning round a convex corner
      parts from the wall below atmospheric pressure. No free surface, an interior particle (its own
      PPE row, shifted as the bulk), so that the gap closes instead of holding p_atm. A gap cut off
      from the atmosphere by the water (a bubble the water traps against a lid) keeps p_atm: its
      surface was at p_atm the step before; filled, the `air-pocket` run failed at t = 3.87 s.
      Water under a larger closed void (the empty top of a closed tank with no air in it) keeps its
      free surface at p_atm.

    Particles only vent to p_atm where their void is open to the outside: the top of air or water in
    an open tank or leg, at any height. A particle without fluid neighbours is in neither mask.
    """
    candidates = surface & (fluid_neighbours > 0)
    vented, ambient = space.vented, space.ambient
    held = candidates & ~vented & (interface | air)
    return held, candidates & ~ambient & ~(interface | air) & ~at_atmosphere


@dataclass(frozen=True)
class PocketGraph:
    """The air particles as nodes (``rows``: their rows; gathered over processes, their idents) with what
    :func:`pocket_period` sums over a pocket: ``interface`` (in the interface's first layer), ``gamma_p`` (gamma p,
    p absolute) and ``vented`` (borders open space); ``first`` and ``second``: the pairs of air particles in each
    other's support, as node numbers, in increasing ``first``."""

    rows: np.ndarray
    interface: np.ndarray
    gamma_p: np.ndarray
    vented: np.ndarray
    first: np.ndarray
    second: np.ndarray


def pocket_graph(neighbours: NeighbourList, phases: Phases, vented: np.ndarray, gamma_p: np.ndarray) -> PocketGraph:
    """The :class:`PocketGraph` of the air particles of ``phases`` (``vented`` and ``gamma_p`` per particle)."""
    rows = np.flatnonzero(phases.air)
    local = np.full(len(phases.air), -1)
    local[rows] = np.arange(rows.size)
    counts = neighbours.offsets[rows + 1] - neighbours.offsets[rows]
    slots = np.arange(counts.sum()) + np.repeat(neighbours.offsets[rows] - (np.cumsum(counts) - counts), counts)
    first, second = np.repeat(np.arange(rows.size), counts), local[neighbours.indices[slots]]
    pairs = second >= 0  # Both air
    return PocketGraph(rows, phases.layer[rows] == 0.5, gamma_p[rows], vented[rows], first[pairs], second[pairs])


def pocket_period(graph: PocketGraph, spacing: float, liquid_density: float, column: float) -> float:
    """The shortest natural period [s] of the closed air pockets of ``graph``, as a mass on the pocket's spring.

    A pocket is a set of air particles connected through their supports, none of which borders open space
    (``vented``, :func:`open_space`), with N particles of which N_i are in the interface's first layer: its
    mean height over the water is H_a = L0 N / N_i, its polytropic stiffness per unit area of the interface
    gamma p / H_a (``gamma_p``: gamma p per particle, p absolute, averaged over the pocket). Against a water
    column of height h (``column``; density ``liquid_density``) over that area it rings at
    omega^2 = gamma p / (rho_w h H_a), T = 2 pi / omega. A U-tube's or a channel's column is longer than the
    liquid's height (the built-in cases': 2-3 h), so T is an underestimate there, on the side of a smaller step.
    Without a closed pocket touching water (or with h = 0): infinity.
    """
    nodes = graph.interface.size
    if nodes == 0 or column <= 0.0:
        return math.inf
    starts = np.concatenate([[0], np.cumsum(np.bincount(graph.first, minlength=nodes))])  # CSR rows as they come
    graph_matrix = sparse.csr_matrix((np.ones(graph.first.size), graph.second, starts), shape=(nodes, nodes))
    _, label = csgraph.connected_components(graph_matrix, directed=False)
    count = np.bincount(label)
    interface = np.bincount(label, graph.interface)
    stiffness = np.bincount(label, graph.gamma_p) / count
    closed = (np.bincount(label, graph.vented) == 0) & (interface > 0)
    if not closed.any():
        return math.inf
    height = spacing * count[closed] / interface[closed]
    omega = np.sqrt(stiffness[closed] / (liquid_density * column * height))
    return float(2.0 * math.pi / omega.max())
