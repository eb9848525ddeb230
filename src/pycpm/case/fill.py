"""Fluid regions filled on one lattice of spacing L0.

The lattice is global, with its nodes at cell centres ``(i + 1/2) L0`` on every
axis, so that each particle stands for one L0^d cell and an aligned box of
volume V holds V / L0^d particles. Regions are applied in order; a later region
takes over the nodes it covers from earlier ones.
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
    first = np.ceil(low / spacing - 0.5).astype(np.int64)
    last = np.floor(high / spacing - 0.5).astype(np.int64)
    axes = [np.arange(f, l + 1) for f, l in zip(first, last)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    centres = (nodes + 0.5) * spacing
    if region.box is not None:
        inside = np.all((centres >= low) & (centres <= high), axis=1)
    else:
        inside = PolygonPath(np.asarray(region.polygon)).contains_points(centres)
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
    return (nodes[keep] + 0.5) * spacing, fluids
