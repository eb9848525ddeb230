"""Fluid regions filled on one lattice of spacing L0.

The lattice is global, with its nodes at ``i L0`` on every axis, the lattice of
box walls whose corners lie on multiples of L0. A box [low, high] receives the
nodes with low < x <= high on every axis, so that an aligned box of volume V
holds V / L0^d particles and a box filling a container starts one spacing from
its walls: fluid and wall particles then sit L0 apart, as fluid particles do
among themselves. (Cell-centred fluid, L0/2 from the wall particles, makes the
density of Eq. (6) near walls much stiffer; in a resting tank the density term of
the PPE source then grows a contact-line mode.) Regions are applied in order; a
later region takes over the nodes it covers from earlier ones.
"""

import numpy as np
from matplotlib.path import Path as PolygonPath

from pycpm.case.schema import Case, Region


def lattice_nodes(region: Region, spacing: float, dim: int) -> np.ndarray:
    """Integer lattice indices (m, dim) of the nodes inside a region."""
    if region.box is not None:
        low, high = np.asarray(region.box[0]), np.asarray(region.box[1])
    else:
        vertices = np.asarray(region.polygon)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
    # Integer bounds with a relative tolerance, so that a face on a node is decided exactly.
    first = np.floor(low / spacing + 1e-9).astype(np.int64) + (1 if region.box is not None else 0)
    last = np.floor(high / spacing + 1e-9).astype(np.int64)
    axes = [np.arange(f, l + 1) for f, l in zip(first, last)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    if region.box is not None:
        return nodes
    inside = PolygonPath(np.asarray(region.polygon)).contains_points(nodes * spacing)
    return nodes[inside]


def fill_regions(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, dim) and fluid indices (n,) of all fluid particles, later regions first."""
    dim, spacing = case.dimensions, case.particle_spacing
    fluid_index = {name: k for k, name in enumerate(case.fluids)}
    nodes, owner = [], []
    for order, region in enumerate(case.regions):
        found = lattice_nodes(region, spacing, dim)
        nodes.append(found)
        owner.append(np.full(len(found), order))
    nodes = np.concatenate(nodes)
    owner = np.concatenate(owner)
    # Keep, for every node, the last region that covers it.
    by_priority = np.argsort(-owner, kind="stable")
    _, first = np.unique(nodes[by_priority], axis=0, return_index=True)
    keep = by_priority[np.sort(first)]
    fluids = np.array([fluid_index[case.regions[k].fluid] for k in owner[keep]], dtype=np.int8)
    return nodes[keep] * spacing, fluids
