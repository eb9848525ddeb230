"""Wall particles on the wall and two layers of dummy particles outside it (seed §3.4).

Each wall yields wall particles (with outward unit normals, pointing out of the
fluid into the solid) and dummy particles (each with the index of its nearest
wall particle, from which its pressure is taken).
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pycpm.case.schema import Wall
from pycpm.case.meshes import solid_sign, wall_mesh
from pycpm.generation.surface import merged, segment_samples, triangle_samples

#: Dummy layers outside the wall layer: two, covering r_e = 2.1 L0 (seed §3.4).
DUMMY_LAYERS = 2
#: Two particles of one wall closer than this fraction of L0 are the same particle.
MIN_SEPARATION = 0.5


@dataclass(frozen=True)
class WallParticles:
    wall_position: np.ndarray  # (m, dim)
    normal: np.ndarray  # (m, dim)
    dummy_position: np.ndarray  # (q, dim)
    nearest_wall: np.ndarray  # (q,) index into wall_position


def build_wall(wall: Wall, spacing: float, dim: int) -> WallParticles:
    """The particles of ``wall``: a box container and a polyline on their own lattices, any other shape (a
    polygon, a mesh, an obstacle box) sampled on its surface with dummies on a lattice (:func:`_sampled`)."""
    if wall.box is not None and not wall.obstacle:
        return _box_container(np.asarray(wall.box, float), set(wall.open), spacing, dim)
    if wall.polyline is not None:
        return _polyline(np.asarray(wall.polyline, float), spacing)
    position, normal = surface_samples(wall, spacing, dim)
    return _sampled(position, normal, spacing)


def encloses(wall: Wall, spacing: float) -> bool:
    """Whether ``wall`` is a closed container: a box without open faces, a polygon or a closed mesh, not an
    obstacle."""
    if wall.obstacle or wall.polyline is not None:
        return False
    if wall.box is not None:
        return not wall.open
    return wall.polygon is not None or wall_mesh(wall, spacing).is_watertight


def opens(wall: Wall, spacing: float) -> bool:
    """Whether ``wall`` leaves the fluid a way out: a polyline, a box with open faces, an open mesh."""
    if wall.polyline is not None:
        return True
    if wall.box is not None:
        return bool(wall.open)
    return wall.mesh is not None and not wall_mesh(wall, spacing).is_watertight


def surface_samples(wall: Wall, spacing: float, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall particles on the surface of a polygon, mesh or obstacle-box wall, with unit normals into the solid:
    out of a container, into an obstacle, and against the normals of an open mesh (its fluid side)."""
    sign = -1.0 if wall.obstacle else 1.0
    if dim == 2:
        vertices = np.asarray(wall.polygon if wall.polygon is not None else _box_corners(wall.box), float)
        x, y = vertices.T
        if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0:
            vertices = vertices[::-1]  # Counter-clockwise: the outward normal of an edge d is (d_y, -d_x)
        points, edge = segment_samples(vertices, np.roll(vertices, -1, axis=0), spacing)
        direction = np.roll(vertices, -1, axis=0) - vertices
        outward = np.column_stack([direction[:, 1], -direction[:, 0]]) / np.linalg.norm(direction, axis=1)[:, None]
        return merged(points, sign * outward[edge], spacing, MIN_SEPARATION * spacing)
    if wall.mesh is not None:
        mesh = wall_mesh(wall, spacing)
        sign = solid_sign(wall, mesh)
    else:
        import trimesh

        low, high = np.asarray(wall.box, float)
        mesh = trimesh.creation.box(bounds=[low, high])
    normals = sign * mesh.face_normals
    points, face = triangle_samples(mesh.triangles, spacing)
    position, normal = merged(points, normals[face], spacing, MIN_SEPARATION * spacing)
    # Edges the triangles' lattices leave bare: their samples farther than COVERED L0 from every point so far
    corners = mesh.triangles
    points, edge = segment_samples(corners.reshape(-1, 3), np.roll(corners, -1, axis=1).reshape(-1, 3), spacing)
    face = edge // 3
    bare = cKDTree(position).query(points)[0] > COVERED * spacing
    if not bare.any():
        return position, normal
    position = np.concatenate([position, points[bare]])
    return merged(position, np.concatenate([normal, normals[face[bare]]]), spacing, MIN_SEPARATION * spacing)


def _box_corners(box) -> np.ndarray:
    (x0, y0), (x1, y1) = box
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


#: A point of a mesh's surface farther than this (in L0) from every lattice sample lies on a bare edge; a square
#: lattice of L0 leaves at most L0 / sqrt(2).
COVERED = 0.75
#: Slabs of the dummy lattice are built this many nodes thick along the first axis (memory).
SLAB = 64


def _sampled(position: np.ndarray, normal: np.ndarray, spacing: float) -> WallParticles:
    """Wall particles ``position`` with ``normal`` (into the solid) and dummies on the solid side: the nodes of a
    lattice of L0 (on the lowest wall particle's lattice) whose nearest wall particle s has them at a depth
    (x - s) . n_s from MIN_SEPARATION L0 to DUMMY_LAYERS L0 and which lie at least MIN_SEPARATION L0 from every
    wall particle (a node on a face's plane, between its wall particles, is not a dummy).
    Edges and corners are covered as faces are: the lattice fills the solid side, whatever its shape."""
    reach = (DUMMY_LAYERS + 0.5) * spacing
    tree = cKDTree(position)
    low = position.min(axis=0) - (DUMMY_LAYERS + 1) * spacing  # Nodes on the lowest wall particle's lattice
    high = position.max(axis=0) + reach
    counts = np.ceil((high - low) / spacing).astype(np.int64) + 1
    dummies, nearest = [], []
    for start in range(0, counts[0], SLAB):
        axes = [np.arange(start, min(start + SLAB, counts[0]))] + [np.arange(n) for n in counts[1:]]
        nodes = low + np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(counts)) * spacing
        distance, index = tree.query(nodes, distance_upper_bound=reach)
        near = np.isfinite(distance)
        nodes, distance, index = nodes[near], distance[near], index[near]
        depth = np.einsum("pd,pd->p", nodes - position[index], normal[index])
        keep = (depth >= MIN_SEPARATION * spacing * (1 - 1e-9)) & (depth <= DUMMY_LAYERS * spacing * (1 + 1e-9))
        keep &= distance >= MIN_SEPARATION * spacing * (1 - 1e-9)
        dummies.append(nodes[keep])
        nearest.append(index[keep])
    return WallParticles(position, normal, np.concatenate(dummies), np.concatenate(nearest).astype(np.int64))


def clearance(built: WallParticles, points: np.ndarray) -> np.ndarray:
    """How far ``points`` lie on the fluid side of a sampled wall: -(x - s) . n_s for the nearest wall particle
    s (at a surface's convex edge, where n_s is the mean of its faces', less than the distance to it)."""
    _, nearest = cKDTree(built.wall_position).query(points)
    return -np.einsum("pd,pd->p", points - built.wall_position[nearest], built.normal[nearest])


def surface_distance(wall: Wall, points: np.ndarray, dim: int) -> np.ndarray:
    """Distance from points to the surface of a box container (its closed faces) or a polyline wall."""
    if wall.polyline is not None:
        distance, _, _ = _nearest_on_polyline(points, np.asarray(wall.polyline, float))
        return distance
    low, high = np.asarray(wall.box, float)
    open_faces = _open_faces(set(wall.open), dim)
    distance = np.full(len(points), np.inf)
    for a in range(dim):
        others = [b for b in range(dim) if b != a]
        excess = np.maximum(0.0, np.maximum(low[others] - points[:, others], points[:, others] - high[others]))
        along = np.sum(excess**2, axis=1)
        for side, plane in (("-", low[a]), ("+", high[a])):
            if f"{'xyz'[a]}{side}" not in open_faces:
                distance = np.minimum(distance, np.sqrt(along + (points[:, a] - plane) ** 2))
    return distance


def _open_faces(faces: set, dim: int) -> set:
    vertical = "xyz"[dim - 1]
    return {f"{vertical}+" if face == "top" else face for face in faces}


def box_lattice(box: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Intervals per axis, round(length / L0) (at least one), and the lattice step length / intervals."""
    length = box[1] - box[0]
    intervals = np.maximum(1, np.rint(length / spacing)).astype(np.int64)
    return intervals, length / intervals


def _box_container(box: np.ndarray, open_faces: set, spacing: float, dim: int) -> WallParticles:
    """Wall and dummy particles of a box container on a lattice aligned with its faces.

    Each axis is divided into round(length / L0) intervals, so the lattice
    spacing along it is within L0/2 / n of L0 and the corners lie on nodes.
    Lattice indices run from -2 to n + 2: index 0 and n are the faces.
    """
    open_faces = _open_faces(open_faces, dim)
    intervals, step = box_lattice(box, spacing)
    axes = [np.arange(-DUMMY_LAYERS, n + DUMMY_LAYERS + 1) for n in intervals]
    grid_shape = tuple(len(a) for a in axes)
    index = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)

    closed_minus = np.array([f"{'xyz'[a]}-" not in open_faces for a in range(dim)])
    closed_plus = np.array([f"{'xyz'[a]}+" not in open_faces for a in range(dim)])
    at_minus, at_plus = index <= 0, index >= intervals
    beyond_minus, beyond_plus = index < 0, index > intervals
    touches_closed = np.any((at_minus & closed_minus) | (at_plus & closed_plus), axis=1)
    beyond_open = np.any((beyond_minus & ~closed_minus) | (beyond_plus & ~closed_plus), axis=1)
    keep = touches_closed & ~beyond_open
    on_wall = keep & ~np.any(beyond_minus | beyond_plus, axis=1)
    dummy = keep & ~on_wall

    def positions(idx):
        return box[0] + idx * step

    wall_index = index[on_wall]
    normal = -((wall_index == 0) & closed_minus).astype(float) + ((wall_index == intervals) & closed_plus).astype(float)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)

    # A dummy's nearest wall particle is its lattice index clamped onto the box.
    flat = np.full(int(np.prod(grid_shape)), -1, dtype=np.int64)
    flat[np.ravel_multi_index((wall_index + DUMMY_LAYERS).T, grid_shape)] = np.arange(len(wall_index))
    clamped = np.clip(index[dummy], 0, intervals)
    nearest = flat[np.ravel_multi_index((clamped + DUMMY_LAYERS).T, grid_shape)]
    assert np.all(nearest >= 0), "every dummy clamps onto a wall particle"
    return WallParticles(positions(wall_index), normal, positions(index[dummy]), nearest)


def _polyline(vertices: np.ndarray, spacing: float) -> WallParticles:
    """Wall particles along an open polyline and dummy layers on its right-hand side."""
    tangent = np.diff(vertices, axis=0)
    length = np.linalg.norm(tangent, axis=1)
    tangent /= length[:, None]
    segment_normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)  # Right-hand side
    intervals = np.maximum(1, np.rint(length / spacing)).astype(np.int64)

    points, normals = [], []
    for s, n in enumerate(intervals):
        fraction = np.arange(n)[:, None] / n
        points.append(vertices[s] + fraction * (vertices[s + 1] - vertices[s]))
        normals.append(np.repeat(segment_normal[s][None], n, axis=0))
    points.append(vertices[-1][None])
    normals.append(segment_normal[-1][None])
    wall_position = np.concatenate(points)
    normal = np.concatenate(normals)
    # At interior vertices the normal is the mean of the two segment normals.
    vertex_rows = np.concatenate([[0], np.cumsum(intervals)])
    for v in range(1, len(vertices) - 1):
        mean = segment_normal[v - 1] + segment_normal[v]
        norm = np.linalg.norm(mean)
        normal[vertex_rows[v]] = mean / norm if norm > 0 else segment_normal[v]

    accepted = wall_position
    dummies = []
    for layer in range(1, DUMMY_LAYERS + 1):
        offset = layer * spacing
        candidates = [
            wall_position[vertex_rows[s] : vertex_rows[s + 1] + 1] + offset * segment_normal[s]
            for s in range(len(intervals))
        ]
        for v in range(1, len(vertices) - 1):
            turn = tangent[v - 1, 0] * tangent[v, 1] - tangent[v - 1, 1] * tangent[v, 0]
            if turn > 0:  # Left turn: the solid side opens up, fill the corner by an arc.
                start = np.arctan2(segment_normal[v - 1, 1], segment_normal[v - 1, 0])
                sweep = np.arccos(np.clip(segment_normal[v - 1] @ segment_normal[v], -1.0, 1.0))
                count = max(1, int(np.ceil(sweep * offset / spacing)))
                angles = start + sweep * np.arange(1, count) / count
                candidates.append(vertices[v] + offset * np.stack([np.cos(angles), np.sin(angles)], axis=1))
        candidates = np.concatenate(candidates)
        candidates = candidates[_on_solid_side(candidates, vertices, segment_normal, normal[vertex_rows], spacing)]
        candidates = _thin(candidates, accepted, MIN_SEPARATION * spacing)
        dummies.append(candidates)
        accepted = np.concatenate([accepted, candidates])
    dummy_position = np.concatenate(dummies)
    _, nearest = cKDTree(wall_position).query(dummy_position)
    return WallParticles(wall_position, normal, dummy_position, nearest.astype(np.int64))


def _nearest_on_polyline(points, vertices):
    """Distance to the polyline, nearest segment, and parameter of the foot on it."""
    start, direction = vertices[:-1], np.diff(vertices, axis=0)
    t = np.einsum("psd,sd->ps", points[:, None, :] - start[None], direction) / np.einsum(
        "sd,sd->s", direction, direction
    )
    t = np.clip(t, 0.0, 1.0)
    foot = start[None] + t[..., None] * direction[None]
    distance = np.linalg.norm(points[:, None, :] - foot, axis=2)
    nearest = np.argmin(distance, axis=1)
    rows = np.arange(len(points))
    return distance[rows, nearest], nearest, t[rows, nearest]


def _on_solid_side(points, vertices, segment_normal, vertex_normal, spacing) -> np.ndarray:
    """Points on the right of the polyline, at least MIN_SEPARATION L0 from it."""
    distance, nearest, t = _nearest_on_polyline(points, vertices)
    foot = vertices[nearest] + t[:, None] * (vertices[nearest + 1] - vertices[nearest])
    # Where the foot is a vertex, the side is judged by that vertex's mean normal.
    side_normal = segment_normal[nearest].copy()
    at_start, at_end = t <= 0.0, t >= 1.0
    side_normal[at_start] = vertex_normal[nearest[at_start]]
    side_normal[at_end] = vertex_normal[nearest[at_end] + 1]
    signed = np.einsum("pd,pd->p", points - foot, side_normal)
    return (signed > 0.0) & (distance >= MIN_SEPARATION * spacing * (1.0 - 1e-9))


def _thin(candidates: np.ndarray, accepted: np.ndarray, separation: float) -> np.ndarray:
    """Drop candidates closer than ``separation`` to an accepted point or an earlier candidate."""
    far, _ = cKDTree(accepted).query(candidates, distance_upper_bound=separation)
    candidates = candidates[~np.isfinite(far)]
    drop = set()
    for i, j in sorted(cKDTree(candidates).query_pairs(separation * (1.0 - 1e-9))):
        if i not in drop:
            drop.add(j)
    return np.delete(candidates, sorted(drop), axis=0)
