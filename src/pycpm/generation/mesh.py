"""Triangle meshes (STL, ASCII or binary, OBJ, PLY: what trimesh reads) as walls, obstacles and fluid regions.

:func:`read_mesh` loads a mesh, scales and moves it, and checks it with one clear message per fault (a
CaseError, exit 2): a missing or unreadable file, degenerate triangles, a region, container or obstacle that is
not closed (watertight), normals that trimesh cannot make consistent, and a closed mesh thinner than 2 L0
along an axis.
Inconsistent or inverted normals of a closed mesh are repaired (trimesh.repair) and said on stderr; a
closed mesh is then oriented outwards (positive volume).

The rest is the geometry a wall needs from any surface, 3D triangles or a 2D closed polygon's edges
(:mod:`pycpm.generation.walls` builds the particles):

- :func:`triangle_samples`: wall particles on every triangle, a lattice of the two edges at the triangle's
  largest angle, each divided into round(length / L0) intervals (at least one); on a right triangle this is
  the grid of its legs, so a box's faces give the particles of the ``box`` wall; :func:`merged` joins the
  copies of one point that neighbouring triangles give and averages their distinct normals (an edge of a box
  gets the mean of its two faces' normals), then drops points closer than MIN_SEPARATION L0 to one kept;
- :func:`segment_samples`: points along segments, a closed polygon's edges (2D) or a mesh's triangle edges.
"""

import functools
import sys
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from pycpm.case.errors import CaseError

#: Two samples closer than this fraction of L0 are one point of the surface (its normal: the mean of theirs).
SAME_POINT = 1e-6
#: A triangle of less area than this fraction of L0^2 is degenerate.
DEGENERATE_AREA = 1e-12
#: A closed mesh thinner than this many L0 along any axis cannot hold a wall and its dummies.
MIN_THICKNESS = 2.0


def read_mesh(path: str, key: str, scale: float, offset, spacing: float, closed: bool):
    """The checked mesh of ``path`` (resolved), scaled about the origin then moved by ``offset``; ``closed``:
    it must be watertight (a region, a container or an obstacle). ``key`` names the case key in messages."""
    mesh = _loaded(path, key)
    mesh.apply_scale(scale)
    if offset is not None:
        mesh.apply_translation(np.asarray(offset, float))
    area = mesh.area_faces
    degenerate = np.flatnonzero(area <= DEGENERATE_AREA * spacing**2)
    if degenerate.size:
        raise CaseError(
            key,
            path,
            f"has {degenerate.size} degenerate triangles (zero area), the first face {int(degenerate[0])}; remove "
            "them (the CAD tool's mesh repair, or trimesh's remove_degenerate_faces) and save the mesh again",
        )
    if closed and not mesh.is_watertight:
        import trimesh

        open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        raise CaseError(
            key,
            path,
            f"is not closed (watertight): {open_edges} edges border one triangle only; a region, a container and "
            "an obstacle must be closed surfaces (an open mesh is a wall plate with the fluid on its normals' side)",
        )
    if not mesh.is_winding_consistent:
        import trimesh

        trimesh.repair.fix_winding(mesh)
        if not mesh.is_winding_consistent:
            raise CaseError(
                key, path, "has triangles whose normals cannot be made consistent (a non-orientable surface)"
            )
        _say(f"{key} = {path}: the triangles' normals were inconsistent; made consistent (trimesh.repair.fix_winding)")
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
        _say(f"{key} = {path}: the normals pointed inwards; inverted so that they point out of the closed surface")
    if mesh.is_watertight:
        thickness = mesh.extents.min()
        if thickness < MIN_THICKNESS * spacing:
            raise CaseError(
                key,
                path,
                f"is {thickness:.6g} m thin along axis {'xyz'[int(mesh.extents.argmin())]}, less than "
                f"{MIN_THICKNESS:g} L0 = {MIN_THICKNESS * spacing:.6g} m: check scale (a file in millimetres "
                "needs scale = 0.001) or use a smaller particle_spacing",
            )
    return mesh


@functools.lru_cache(maxsize=16)
def _file(path: str, key: str):
    """The mesh of a file as read (one read per file and run; callers get copies)."""
    import trimesh

    if not Path(path).is_file():
        raise CaseError(key, path, "must be an existing mesh file (STL, OBJ, PLY)")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises what its parsers raise
        raise CaseError(key, path, f"could not be read as a triangle mesh: {error}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise CaseError(key, path, "could not be read as a triangle mesh: it holds no triangles")
    loaded.merge_vertices()
    return loaded


def _loaded(path: str, key: str):
    return _file(path, key).copy()


_SAID: set[str] = set()


def _say(message: str) -> None:
    """A repair, said once per process (the checks and the builder read a mesh several times)."""
    if message not in _SAID:
        _SAID.add(message)
        print(f"pycpm: note: {message}", file=sys.stderr)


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
