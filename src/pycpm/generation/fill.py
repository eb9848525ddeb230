"""Fluid regions filled on one lattice of spacing about L0.

The lattice is that of the case's first box wall, its container: nodes at
``low + i h`` on each axis, h = length / round(length / L0) (within L0/2 / n of
L0), so that the container's faces lie on nodes whatever its size; a case without
a box wall uses nodes at ``i L0``. A box [low, high] receives the nodes with
low < x <= high on every axis, so that an aligned box of volume V holds V / h^d
particles and a box filling a container starts one spacing from its walls: fluid
and wall particles then sit one spacing apart, as fluid particles do among
themselves. (On a lattice of L0 itself a container whose length is not a whole
number of spacings leaves its last fluid layer a fraction of L0 from the wall, and
resting water there moves; cell-centred fluid, L0/2 from the wall particles, makes the
density of Eq. (6) near walls much stiffer, and in a resting tank the density term of
the PPE source then grows a contact-line mode: docs/theory.md, particle generation.)
Regions are applied in order; a
later region takes over the nodes it covers from earlier ones.

A region with ``conform = true`` keeps its lattice columns (the last axis is
vertical) but re-spaces each column evenly from its lowest node to the region's
top there, with the whole number of intervals nearest to L0. A tilted or curved
top is then smooth; on the bare lattice it is a staircase of whole layers, and a
step of one layer collapses like a small dam break (docs/theory.md, particle generation).
"""

from dataclasses import dataclass

import numpy as np
from matplotlib.path import Path as PolygonPath

from pycpm.case.schema import Case, Region
from pycpm.case.meshes import region_mesh
from pycpm.generation.walls import box_lattice


@dataclass(frozen=True)
class Lattice:
    """Nodes at ``origin + index * step`` (per axis)."""

    origin: np.ndarray
    step: np.ndarray

    def position(self, nodes: np.ndarray) -> np.ndarray:
        return self.origin + nodes * self.step

    def index(self, position: np.ndarray) -> np.ndarray:
        """Nearest node of each position."""
        return np.rint((position - self.origin) / self.step).astype(np.int64)


def case_lattice(case: Case) -> Lattice:
    """The lattice of the first box wall (its wall particles' lattice), else nodes at i L0."""
    spacing, dim = case.particle_spacing, case.dimensions
    container = next((wall for wall in case.walls if wall.box is not None and not wall.obstacle), None)
    if container is None:
        return Lattice(np.zeros(dim), np.full(dim, spacing))
    box = np.asarray(container.box, dtype=float)
    return Lattice(box[0], box_lattice(box, spacing)[1])


def lattice_nodes(region: Region, lattice: Lattice, spacing: float) -> np.ndarray:
    """Integer lattice indices (m, dim) of the nodes inside a region (a mesh: inside its closed surface by trimesh's
    ray test, a node on its surface inside where the surface faces up along an axis, as low < x <= high in a
    box)."""
    mesh = None
    if region.box is not None:
        low, high = np.asarray(region.box[0]), np.asarray(region.box[1])
    elif region.mesh is not None:
        mesh = region_mesh(region, spacing)
        low, high = mesh.bounds
    else:
        vertices = np.asarray(region.polygon)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
    # Integer bounds with a relative tolerance, so that a face on a node is decided exactly.
    first = np.floor((low - lattice.origin) / lattice.step + 1e-9).astype(np.int64)
    first += 1 if region.box is not None else 0
    last = np.floor((high - lattice.origin) / lattice.step + 1e-9).astype(np.int64)
    axes = [np.arange(f, l + 1) for f, l in zip(first, last)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(first))
    if region.box is not None:
        return nodes
    if mesh is not None:  # Shifted by -1e-3 L0 on every axis: a node on the mesh's upper faces is in, as in a box
        return nodes[mesh.contains(lattice.position(nodes) - 1e-3 * spacing)]
    inside = PolygonPath(np.asarray(region.polygon)).contains_points(lattice.position(nodes))
    return nodes[inside]


def region_top(region: Region, x: np.ndarray) -> np.ndarray:
    """Height of the region's upper boundary above the horizontal positions x (m, dim - 1)."""
    if region.box is not None:
        return np.full(len(x), float(region.box[1][-1]))
    vertices = np.asarray(region.polygon, dtype=float)
    start, end = vertices, np.roll(vertices, -1, axis=0)
    c = x[:, :1]  # (m, 1) against the (k,) edges
    low, high = np.minimum(start[:, 0], end[:, 0]), np.maximum(start[:, 0], end[:, 0])
    crosses = (low <= c) & (c <= high)
    width = end[:, 0] - start[:, 0]
    along = np.divide(c - start[:, 0], width, out=np.zeros(crosses.shape), where=width != 0)
    height = np.where(width != 0, start[:, 1] + along * (end[:, 1] - start[:, 1]), np.maximum(start[:, 1], end[:, 1]))
    return np.max(np.where(crosses, height, -np.inf), axis=1)


def conformed_positions(region: Region, nodes: np.ndarray, lattice: Lattice) -> np.ndarray:
    """The nodes of one region as positions, each vertical column re-spaced up to the region's top."""
    columns, column_of = np.unique(nodes[:, :-1], axis=0, return_inverse=True)
    column_of = column_of.ravel()
    lowest = np.full(len(columns), np.iinfo(np.int64).max)
    np.minimum.at(lowest, column_of, nodes[:, -1])
    spacing = lattice.step[-1]
    bottom = lattice.origin[-1] + lowest * spacing
    horizontal = lattice.origin[:-1] + columns * lattice.step[:-1]
    top = region_top(region, horizontal)
    intervals = np.maximum(np.rint((top - bottom) / spacing), 0).astype(np.int64)
    pitch = np.where(intervals > 0, (top - bottom) / np.maximum(intervals, 1), 0.0)
    count = intervals + 1
    column = np.repeat(np.arange(len(columns)), count)
    level = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    return np.column_stack([horizontal[column], bottom[column] + level * pitch[column]])


def fill_regions(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, dim) and region indices (n,) of all fluid particles."""
    lattice = case_lattice(case)
    found = []
    for region in case.regions:
        nodes = lattice_nodes(region, lattice, case.particle_spacing)
        conform = region.conform and len(nodes)
        found.append(conformed_positions(region, nodes, lattice) if conform else lattice.position(nodes))
    # A later region takes over the lattice nodes (nearest nodes, for conformed columns) of earlier ones.
    keys = [lattice.index(position) for position in found]
    every = np.concatenate(keys)
    origin = every.min(axis=0, initial=0)
    extent = every.max(axis=0, initial=0) - origin + 1
    codes = [np.ravel_multi_index((key - origin).T, extent) for key in keys]
    positions, regions = [], []
    taken = np.zeros(0, dtype=np.int64)
    for r, (position, code) in reversed(list(enumerate(zip(found, codes)))):
        free = ~np.isin(code, taken)
        positions.append(position[free])
        regions.append(np.full(free.sum(), r, dtype=np.int64))
        taken = np.concatenate([taken, code])
    return np.concatenate(positions[::-1]), np.concatenate(regions[::-1])
