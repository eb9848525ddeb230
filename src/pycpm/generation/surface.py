"""Wall particles on any surface: a mesh's triangles (3D) or a closed polygon's edges (2D)
(:mod:`pycpm.generation.walls` builds the particles and their dummies from them).

- :func:`triangle_samples`: wall particles on every triangle, a lattice of the two edges at the triangle's
  largest angle, each divided into round(length / L0) intervals (at least one); on a right triangle this is
  the grid of its legs, so a box's faces give the particles of the ``box`` wall;
- :func:`segment_samples`: points along segments, a closed polygon's edges or a mesh's triangle edges;
- :func:`merged` joins the copies of one point that neighbouring triangles or edges give and averages their
  distinct normals (an edge of a box gets the mean of its two faces' normals), then drops points closer than
  a separation to one kept.
"""

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

#: Two samples closer than this fraction of L0 are one point of the surface (its normal: the mean of theirs).
SAME_POINT = 1e-6


def triangle_samples(vertices: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on triangles ``vertices`` (f, 3, 3) at about L0 apart and each point's triangle (module docstring)."""
    edges = np.roll(vertices, -1, axis=1) - vertices  # Edge k runs from vertex k to vertex k + 1
    before = -np.roll(edges, 1, axis=1)  # From vertex k back to vertex k - 1
    cosine = np.einsum("fkd,fkd->fk", edges, before) / (np.linalg.norm(edges, axis=2) * np.linalg.norm(before, axis=2))
    corner = np.argmin(cosine, axis=1)  # The largest angle
    rows = np.arange(len(vertices))
    origin, first, second = vertices[rows, corner], edges[rows, corner], before[rows, corner]
    n1 = np.maximum(1, np.rint(np.linalg.norm(first, axis=1) / spacing)).astype(np.int64)
    n2 = np.maximum(1, np.rint(np.linalg.norm(second, axis=1) / spacing)).astype(np.int64)
    points, faces = [], []
    for f in range(len(vertices)):
        i, j = np.meshgrid(np.arange(n1[f] + 1), np.arange(n2[f] + 1), indexing="ij")
        s, t = i.ravel() / n1[f], j.ravel() / n2[f]
        inside = s + t <= 1.0 + 1e-9
        points.append(origin[f] + s[inside, None] * first[f] + t[inside, None] * second[f])
        faces.append(np.full(inside.sum(), f))
    return np.concatenate(points), np.concatenate(faces)


def segment_samples(start: np.ndarray, end: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along the segments ``start``-``end`` (k, dim), each in round(length / L0) intervals (at least one),
    ends included, and each point's segment. On a closed polygon's edges these are its wall particles; on a mesh's
    triangle edges they fill what :func:`triangle_samples` leaves bare: its lattice puts only gcd(n1, n2) + 1
    points on a triangle's third edge (a thin fan triangle of a cylinder's lid: its two ends)."""
    intervals = np.maximum(1, np.rint(np.linalg.norm(end - start, axis=1) / spacing)).astype(np.int64)
    segment = np.repeat(np.arange(len(start)), intervals + 1)
    first = np.cumsum(intervals + 1) - (intervals + 1)  # Each segment's first point
    fraction = (np.arange(segment.size) - first[segment]) / intervals[segment]
    return start[segment] + fraction[:, None] * (end[segment] - start[segment]), segment


def merged(points: np.ndarray, normals: np.ndarray, spacing: float, separation: float):
    """One point for the copies within SAME_POINT L0 of each other, its normal the normalised sum of the copies'
    distinct normals; then, in order, points closer than ``separation`` to one kept are dropped."""
    pairs = cKDTree(points).query_pairs(SAME_POINT * spacing, output_type="ndarray")
    graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
    _, copy_of = csgraph.connected_components(graph, directed=False)
    keys = np.round(normals / 1e-6).astype(np.int64)
    _, distinct = np.unique(np.column_stack([copy_of, keys]), axis=0, return_index=True)
    summed = np.zeros((copy_of.max() + 1, points.shape[1]))
    np.add.at(summed, copy_of[distinct], normals[distinct])
    _, first = np.unique(copy_of, return_index=True)  # Labels are numbered in order of first appearance
    position, normal = points[np.sort(first)], summed[copy_of[np.sort(first)]]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    drop = np.zeros(len(position), bool)
    for a, b in sorted(map(tuple, cKDTree(position).query_pairs(separation * (1.0 - 1e-9), output_type="ndarray"))):
        if not drop[a]:
            drop[b] = True
    return position[~drop], normal[~drop]
