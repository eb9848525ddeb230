"""Packing of a region's fill beside walls: the lattice's layers relaxed in their horizontal plane.

A lattice fill does not conform to a curved wall: beside it the fluid starts 0.5-1.5 L0 from the
wall particles, and at the free surface nothing holds that disorder in place (the contact line of
water at rest in a vertical cylinder moved at 0.1 m/s, docs/limitations.md). As particle packing
algorithms do (Colagrossi et al. 2012, Comput. Phys. Commun. 183:1641), a region with ``pack = true``
is relaxed by a pairwise repulsion before the run, here only across gravity so that every layer
keeps its height (the hydrostatic layering and a flat top stay):

    x_i += STEP L0 sum_j (1 - r_ij / h)^2 e_ij,    r_ij < h = REACH L0,

r_ij and e_ij the distance and unit vector from j to i with their component along gravity removed,
over the fluid particles of i's layer (less than L0/2 apart along gravity) and the wall and dummy
particles within h but those of floors and lids (a wall normal within 45 degrees of gravity),
which stay fixed, for ITERATIONS sweeps. A lattice's interior (neighbours at L0 on every
side, the diagonals beyond h) is in balance and does not move; only the region's fluid within BAND
of a wall or dummy particle moves at all. The candidate pairs are found once, within h + L0/2: no
particle moves by L0/2.
"""

import numpy as np
from scipy.spatial import cKDTree

#: Range h of the repulsion, in L0.
REACH = 1.2
#: Displacement per sweep per unit of the summed repulsion, in L0.
STEP = 0.05
#: Sweeps.
ITERATIONS = 300
#: Fluid particles within this many L0 of a wall or dummy particle move.
BAND = 4.0


def pack_layers(
    fluid: np.ndarray, packed: np.ndarray, solid: np.ndarray, normal: np.ndarray, gravity: np.ndarray, spacing: float
) -> np.ndarray:
    """The ``fluid`` positions, those of ``packed`` relaxed across ``gravity`` beside the fixed ``solid`` (wall and
    dummy) particles and the other fluid; of the solid, the wall particles whose ``normal`` is within 45 degrees
    of gravity (floors and lids) do not push."""
    g = float(np.linalg.norm(gravity))
    if g == 0.0 or len(solid) == 0 or len(fluid) == 0:
        return fluid
    down = np.asarray(gravity, float) / g
    solid = solid[np.abs(normal @ down) < np.sqrt(0.5)]
    moving = packed & (cKDTree(solid).query(fluid, distance_upper_bound=BAND * spacing)[0] < np.inf)
    if not moving.any():
        return fluid
    points = np.concatenate([fluid, solid])
    is_fluid = np.arange(len(points)) < len(fluid)
    moves = np.concatenate([moving, np.zeros(len(solid), bool)])
    h = REACH * spacing
    pairs = cKDTree(points).query_pairs(h + 0.5 * spacing, output_type="ndarray")  # Room for the moves
    i, j = pairs[:, 0], pairs[:, 1]
    level = points @ down
    same_layer = np.abs(level[i] - level[j]) < 0.5 * spacing
    keep = (moves[i] | moves[j]) & (same_layer | ~(is_fluid[i] & is_fluid[j]))
    i, j = i[keep], j[keep]
    for _ in range(ITERATIONS):
        d = points[i] - points[j]
        d -= np.outer(d @ down, down)
        r = np.linalg.norm(d, axis=1)
        near = (r > 1e-12 * spacing) & (r < h)
        push = np.zeros_like(d)
        push[near] = ((1.0 - r[near] / h) ** 2 / r[near])[:, None] * d[near]
        for axis in range(points.shape[1]):
            total = np.bincount(i, push[:, axis], len(points)) - np.bincount(j, push[:, axis], len(points))
            points[moves, axis] += STEP * spacing * total[moves]
    return points[: len(fluid)]
