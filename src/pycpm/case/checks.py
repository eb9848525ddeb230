"""Checks of a case that involve several keys: dimensions and cross references."""

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pycpm.case.errors import CaseError
from pycpm.case.schema import Case, Rotation, Table, Translation
from pycpm.case.meshes import MIN_THICKNESS, region_mesh, solid_sign, wall_mesh

#: Least numerics.surface_blend in 3D (see physics.free_surface.surface_fraction).
SURFACE_BLEND_3D = 0.95

AXES = {2: ("x", "y"), 3: ("x", "y", "z")}


def check_case(case: Case, base_directory: Path) -> None:
    """Raise :class:`CaseError` for the first inconsistency found."""
    dim = case.dimensions
    three_d_key = "is a 3D key; this case has dimensions = 2"
    _check_length("gravity", case.gravity, dim)

    blend = case.numerics.surface_blend
    if dim == 3 and blend is not None and blend < SURFACE_BLEND_3D:
        raise CaseError(
            "numerics.surface_blend",
            blend,
            f"must be at least {SURFACE_BLEND_3D} in 3D, where the bulk of a cubic lattice disordered by 0.1 L0 "
            "reaches a void-ball clearance of 0.93 (0.64 in 2D)",
        )

    gammas = {name: fluid.gamma for name, fluid in case.fluids.items() if fluid.compressible}
    if case.numerics.trapped_gas and len(set(gammas.values())) != 1:
        raise CaseError(
            "numerics.trapped_gas",
            True,
            "needs a compressible fluid (its gamma is the trapped gas's), all of one gamma: "
            + (", ".join(f"{name}: gamma = {g}" for name, g in gammas.items()) or "the case has none"),
        )

    for name, fluid in case.fluids.items():
        if fluid.compressible and fluid.sound_speed is not None:
            raise CaseError(
                f"fluids.{name}.sound_speed",
                fluid.sound_speed,
                "applies to a liquid only; a compressible fluid follows its polytropic law (gamma)",
            )

    for i, region in enumerate(case.regions):
        key = f"regions[{i}]"
        if region.fluid not in case.fluids:
            raise CaseError(f"{key}.fluid", region.fluid, f"must name a fluid: {_names(case.fluids)}")
        if region.pressure is not None and not case.fluids[region.fluid].compressible:
            raise CaseError(
                f"{key}.pressure",
                region.pressure,
                f"sets the initial pressure of a compressible fluid only; fluid '{region.fluid}' is incompressible",
            )
        if sum(getattr(region, k) is not None for k in ("box", "polygon", "mesh")) != 1:
            raise CaseError(
                key, _given(region, "box", "polygon", "mesh"), "give exactly one of 'box', 'polygon' or 'mesh'"
            )
        _check_mesh_keys(key, region, dim, base_directory)
        if region.mesh is not None:
            if region.conform:
                raise CaseError(f"{key}.conform", True, "applies to box and polygon regions, not to a mesh")
            region_mesh(region, case.particle_spacing, f"{key}.mesh")
        elif region.box is not None:
            _check_box(f"{key}.box", region.box, dim)
        else:
            if dim == 3:
                raise CaseError(f"{key}.polygon", region.polygon, "is a 2D key; use 'box' in 3D")
            for v, vertex in enumerate(region.polygon):
                _check_length(f"{key}.polygon[{v}]", vertex, 2)
            if _self_intersects(region.polygon):
                raise CaseError(f"{key}.polygon", region.polygon, "must not intersect itself")

    seen_walls = set()
    for i, wall in enumerate(case.walls):
        key = f"walls[{i}]"
        if wall.name in seen_walls:
            raise CaseError(f"{key}.name", wall.name, "must be unique among walls")
        seen_walls.add(wall.name)
        shapes = ("box", "polyline", "polygon", "mesh")
        if sum(getattr(wall, k) is not None for k in shapes) != 1:
            raise CaseError(key, _given(wall, *shapes), "give exactly one of 'box', 'polyline', 'polygon' or 'mesh'")
        _check_mesh_keys(key, wall, dim, base_directory)
        if wall.open and (wall.box is None or wall.obstacle):
            raise CaseError(f"{key}.open", wall.open, "applies only to a 'box' container (not an obstacle)")
        if wall.obstacle and wall.polyline is not None:
            raise CaseError(f"{key}.obstacle", True, "needs a closed shape: a box, a polygon or a closed mesh")
        if wall.box is not None:
            _check_box(f"{key}.box", wall.box, dim)
            for face in wall.open:
                if dim == 2 and face.startswith("z"):
                    raise CaseError(f"{key}.open", face, three_d_key)
            if wall.obstacle and min(np.subtract(wall.box[1], wall.box[0])) < MIN_THICKNESS * case.particle_spacing:
                raise CaseError(f"{key}.box", wall.box, f"an obstacle must be at least {MIN_THICKNESS:g} L0 thick")
        elif wall.mesh is not None:
            wall_mesh(wall, case.particle_spacing, f"{key}.mesh")
        else:
            line = "polyline" if wall.polyline is not None else "polygon"
            vertices = getattr(wall, line)
            if dim == 3:
                raise CaseError(f"{key}.{line}", vertices, "is a 2D key; use 'box' or 'mesh' in 3D")
            for v, vertex in enumerate(vertices):
                _check_length(f"{key}.{line}[{v}]", vertex, 2)
                if v and vertex == vertices[v - 1]:
                    raise CaseError(f"{key}.{line}[{v}]", vertex, "must differ from the vertex before it")
            if wall.polygon is not None and _self_intersects(wall.polygon):
                raise CaseError(f"{key}.polygon", wall.polygon, "must not intersect itself")
        if wall.motion is not None and wall.motion not in case.motions:
            raise CaseError(f"{key}.motion", wall.motion, f"must name a motion: {_names(case.motions)}")

    for name, motion in case.motions.items():
        key = f"motions.{name}"
        if motion.stop is not None and motion.stop <= motion.start:
            raise CaseError(f"{key}.stop", motion.stop, f"must be greater than start = {motion.start}")
        if isinstance(motion, Translation) and motion.axis not in AXES[dim]:
            raise CaseError(f"{key}.axis", motion.axis, three_d_key)
        if isinstance(motion, Rotation):
            _check_length(f"{key}.pivot", motion.pivot, dim)
            _check_rotation(key, motion, dim)
        if isinstance(motion, Table):
            if motion.pivot is not None:
                _check_length(f"{key}.pivot", motion.pivot, dim)
            path = (base_directory / motion.file).resolve()
            if not path.is_file():
                raise CaseError(f"{key}.file", motion.file, f"must be an existing CSV file (looked for {path})")
            motion.file = str(path)

    seen_probes = set()
    position_length = {"pressure": dim, "elevation": dim - 1}
    for i, probe in enumerate(case.probes):
        key = f"probes[{i}]"
        if probe.name in seen_probes:
            raise CaseError(f"{key}.name", probe.name, "must be unique among probes")
        seen_probes.add(probe.name)
        if probe.type == "front":
            if probe.position is not None:
                raise CaseError(f"{key}.position", probe.position, "a 'front' probe takes no position")
        elif probe.position is None:
            raise CaseError(f"{key}.position", None, f"a '{probe.type}' probe needs a position")
        else:
            _check_length(f"{key}.position", probe.position, position_length[probe.type])
        if probe.wall is not None and probe.wall not in seen_walls:
            raise CaseError(f"{key}.wall", probe.wall, f"must name a wall: {_names(seen_walls)}")
        if probe.absolute and probe.type != "pressure":
            raise CaseError(f"{key}.absolute", True, "applies only to 'pressure' probes")
        for sensor_key in ("diameter", "window"):
            if getattr(probe, sensor_key) > 0.0 and probe.type != "pressure":
                raise CaseError(
                    f"{key}.{sensor_key}",
                    getattr(probe, sensor_key),
                    f"applies only to 'pressure' probes; a '{probe.type}' probe takes none (or 0)",
                )
        if probe.type == "pressure" and probe.diameter > 0.0:
            _check_sensor_face(case, key, probe)

    if case.time_step.fixed is not None and case.time_step.max is not None:
        raise CaseError("time_step.max", case.time_step.max, "cannot be combined with time_step.fixed")
    _check_meshes_in_domain(case)
    _check_probes_inside(case)
    _check_size(case)


#: Peak memory per particle of a step [bytes]: in 2D that of a 10^6-particle step (about 2 GB,
#: docs/performance.md); 3D has about three times the neighbours.
BYTES_PER_PARTICLE = {2: 2.1e3, 3: 6.5e3}
#: Share of this machine's memory a run may plan to use.
MEMORY_SHARE = 0.8


def particle_estimate(case: Case) -> int:
    """Fluid lattice nodes of the regions plus wall and dummy particles (3 layers) of the walls, from the geometry."""
    dim, spacing = case.dimensions, case.particle_spacing
    fluid = 0.0
    for region in case.regions:
        if region.box is not None:
            fluid += float(np.prod(np.subtract(region.box[1], region.box[0]))) / spacing**dim
        elif region.polygon is not None:
            x, y = np.asarray(region.polygon, float).T
            fluid += 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / spacing**2
    for region in case.regions:
        if region.mesh is not None:
            fluid += region_mesh(region, spacing).volume / spacing**dim
    solid = 0.0
    for wall in case.walls:
        if wall.polyline is not None or wall.polygon is not None:
            line = np.asarray(wall.polyline if wall.polyline is not None else wall.polygon + wall.polygon[:1])
            solid += 3 * float(np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1))) / spacing
        elif wall.mesh is not None:
            solid += 3 * wall_mesh(wall, spacing).area / spacing**2
        else:
            size = np.subtract(wall.box[1], wall.box[0])
            faces = sum(np.prod(np.delete(size, a)) for a in range(dim)) * 2  # Every face, open or not
            solid += 3 * float(faces) / spacing ** (dim - 1)
    return int(fluid + solid)


def _corners(item, mesh_of) -> np.ndarray:
    """Points that span a region or wall: its box corners, vertices, or mesh bounds."""
    if item.mesh is not None:
        return mesh_of(item).bounds
    shape = next(getattr(item, k) for k in ("box", "polygon", "polyline") if getattr(item, k, None) is not None)
    return np.asarray(shape, float)


#: A mesh this many times larger than what it is measured against along every axis is taken for a unit slip.
OVERSIZE = 10.0


def _check_meshes_in_domain(case: Case) -> None:
    """Refuse a mesh that does not belong to the case's domain, the box of its containers (the walls that hold
    fluid: every wall but obstacles and open plates; without any, the regions' box): a mesh more than OVERSIZE
    times that box along every axis (a container mesh: the regions' box), and an obstacle or plate mesh outside
    it. Both are what a file in other units or a wrong offset gives. A region may lie outside the containers (water
    released from above an open tank)."""
    spacing = case.particle_spacing
    regions = [_corners(r, lambda m: region_mesh(m, spacing)) for r in case.regions]
    containers, meshes = [], []  # meshes: (key, file, bounds, whether a container, whether a wall)
    for i, region in enumerate(case.regions):
        if region.mesh is not None:
            meshes.append((f"regions[{i}].mesh", region.mesh, regions[i], False, False))
    for i, wall in enumerate(case.walls):
        mesh = wall_mesh(wall, spacing) if wall.mesh is not None else None
        bounds = mesh.bounds if mesh is not None else _corners(wall, None)
        container = not wall.obstacle and (mesh is None or mesh.is_watertight)
        if container:
            containers.append(bounds)
        if mesh is not None:
            meshes.append((f"walls[{i}].mesh", wall.mesh, bounds, container, True))
    for key, path, (low, high), container, wall in meshes:
        reference, name = (containers, "the containers'") if containers and not container else (regions, "the regions'")
        if not reference:
            continue
        every = np.concatenate(reference)
        box_low, box_high = every.min(axis=0), every.max(axis=0)
        span = f"spans {np.round(low, 6).tolist()} to {np.round(high, 6).tolist()} m"
        box = f"{name} box {np.round(box_low, 6).tolist()} to {np.round(box_high, 6).tolist()}"
        if np.all(high - low > OVERSIZE * (box_high - box_low)):
            raise CaseError(
                key,
                path,
                f"{span}, more than {OVERSIZE:g} times {box} along every axis: check scale (a file in "
                "millimetres needs scale = 0.001)",
            )
        if wall and not container and (np.any(high < box_low) or np.any(low > box_high)):
            raise CaseError(key, path, f"{span}, outside {box}: check offset and scale")


def _check_size(case: Case) -> None:
    """Refuse a case whose particles would not fit in this machine's memory, with the estimate."""
    count = particle_estimate(case)
    need = count * BYTES_PER_PARTICLE[case.dimensions]
    have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    if need > MEMORY_SHARE * have:
        raise CaseError(
            "particle_spacing",
            case.particle_spacing,
            f"would make about {count:.3g} particles, needing about {need / 1e9:.3g} GB; this machine has "
            f"{have / 1e9:.3g} GB (a run may plan {MEMORY_SHARE:.0%} of it): use a larger spacing",
        )


def _check_probes_inside(case: Case) -> None:
    """Every probe with a position lies within the box of the walls and regions, widened by r_e."""
    spacing = case.particle_spacing
    points = [_corners(r, lambda m: region_mesh(m, spacing)) for r in case.regions]
    points += [_corners(w, lambda m: wall_mesh(m, spacing)) for w in case.walls]
    every = np.concatenate(points)
    margin = 2.1 * case.particle_spacing
    low, high = every.min(axis=0) - margin, every.max(axis=0) + margin
    for i, probe in enumerate(case.probes):
        if probe.position is None:
            continue
        axes = slice(0, len(probe.position))
        position = np.asarray(probe.position)
        if np.any(position < low[axes]) or np.any(position > high[axes]):
            raise CaseError(
                f"probes[{i}].position",
                probe.position,
                f"must lie within the walls and regions, {np.round(low[axes], 6).tolist()} to "
                f"{np.round(high[axes], 6).tolist()}",
            )


#: A pressure probe within this distance of a closed wall face, in units of L0, lies on that face.
ON_FACE = 0.1


@dataclass(frozen=True)
class WallFace:
    """A closed face of a wall near a point, as the case file draws it (the wall at t = 0).

    ``face`` is the box face (``x-``, ..., the + face of the vertical axis for ``top``) or
    ``segment K`` of a polyline (K from 0); ``centre`` the foot of the point on the face;
    ``normal`` the face's unit normal out of the fluid; ``tangents`` (dim - 1 rows) an
    orthonormal basis of the face's plane; ``room`` the largest sensor diameter that fits on
    the face around ``centre`` (twice the distance to the face's nearest edge, 0 where the
    foot is off the face); ``distance`` from the point to the face.
    """

    wall: str
    face: str
    centre: np.ndarray
    normal: np.ndarray
    tangents: np.ndarray
    room: float
    distance: float


def wall_faces(case: Case, point, wall: str | None = None) -> list[WallFace]:
    """Every closed face of the case's walls (or of the wall called ``wall``) with the foot of ``point`` on it,
    nearest first: a box's faces, a polyline's or polygon's segments, a mesh's nearest flat facet."""
    dim, point = case.dimensions, np.asarray(point, float)
    found = []
    for item in case.walls:
        if wall is not None and item.name != wall:
            continue
        if item.box is not None:
            low, high = np.asarray(item.box, float)
            vertical = "xyz"[dim - 1]
            closed = {f"{a}{s}" for a in "xyz"[:dim] for s in "-+"} - {
                f"{vertical}+" if face == "top" else face for face in item.open
            }
            for a in range(dim):
                others = [b for b in range(dim) if b != a]
                inside = np.clip(point[others], low[others], high[others])
                margin = np.minimum(point[others] - low[others], high[others] - point[others])
                for side, plane in (("-", low[a]), ("+", high[a])):
                    if f"{'xyz'[a]}{side}" not in closed:
                        continue
                    foot = point.copy()
                    foot[a], foot[others] = plane, inside
                    normal = np.zeros(dim)
                    normal[a] = (-1.0 if side == "-" else 1.0) * (-1.0 if item.obstacle else 1.0)
                    tangents = np.eye(dim)[others]
                    room = 2.0 * max(0.0, float(margin.min()))
                    distance = float(np.linalg.norm(point - foot))
                    found.append(WallFace(item.name, f"{'xyz'[a]}{side}", foot, normal, tangents, room, distance))
        elif item.polyline is not None or item.polygon is not None:
            vertices = _solid_on_the_right(item)
            for k in range(len(vertices) - 1):
                start, direction = vertices[k], vertices[k + 1] - vertices[k]
                length = float(np.linalg.norm(direction))
                tangent = direction / length
                along = float(np.clip((point - start) @ tangent, 0.0, length))
                foot = start + along * tangent
                normal = np.array([tangent[1], -tangent[0]])  # Right-hand side: the solid (generation.walls)
                room = 2.0 * min(along, length - along)
                distance = float(np.linalg.norm(point - foot))
                found.append(WallFace(item.name, f"segment {k}", foot, normal, tangent[None], room, distance))
        elif item.mesh is not None and dim == 3:
            found.append(_mesh_face(item, point, case.particle_spacing))
    return sorted(found, key=lambda f: f.distance)


def _mesh_face(wall, point: np.ndarray, spacing: float) -> WallFace:
    """The foot of ``point`` on a mesh wall, on its nearest triangle (trimesh.proximity.closest_point): the normal
    into the solid, and as room twice the distance from the foot to the edge of the flat facet (the coplanar
    neighbouring triangles, trimesh's ``facets``) that holds the triangle."""
    import trimesh

    mesh = wall_mesh(wall, spacing)
    feet, distances, triangles = trimesh.proximity.closest_point(mesh, point[None])
    foot, triangle = feet[0], int(triangles[0])
    facet = next((faces for faces in mesh.facets if triangle in faces), np.array([triangle]))
    edges = np.sort(mesh.faces[facet][:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    start, end = mesh.vertices[unique[counts == 1]].transpose(1, 0, 2)  # The facet's outline
    direction = end - start
    along = np.clip(np.einsum("ed,ed->e", foot - start, direction) / np.einsum("ed,ed->e", direction, direction), 0, 1)
    room = 2.0 * float(np.linalg.norm(start + along[:, None] * direction - foot, axis=1).min())
    normal = solid_sign(wall, mesh) * mesh.face_normals[triangle]
    first = mesh.triangles[triangle][1] - mesh.triangles[triangle][0]
    first /= np.linalg.norm(first)
    tangents = np.stack([first, np.cross(normal, first)])
    return WallFace(wall.name, f"triangle {triangle}", foot, normal, tangents, room, float(distances[0]))


def _solid_on_the_right(wall) -> np.ndarray:
    """A polyline's vertices, or a closed polygon's (its first repeated at the end) ordered so that the solid lies
    on the right-hand side: counter-clockwise for a container, clockwise for an obstacle."""
    if wall.polyline is not None:
        return np.asarray(wall.polyline, float)
    vertices = np.asarray(wall.polygon, float)
    x, y = vertices.T
    counter_clockwise = np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) > 0
    if counter_clockwise == wall.obstacle:
        vertices = vertices[::-1]
    return np.concatenate([vertices, vertices[:1]])


def sensor_face(case: Case, point, wall: str | None = None) -> WallFace | None:
    """The face a wall sensor at ``point`` lies on: among the closed faces within ON_FACE L0 of it (of ``wall`` if
    given), the one with the most room; None if there is none."""
    near = [f for f in wall_faces(case, point, wall) if f.distance <= ON_FACE * case.particle_spacing]
    return max(near, key=lambda f: f.room) if near else None


def _check_sensor_face(case: Case, key: str, probe) -> None:
    """A pressure probe with a diameter is a wall sensor: on a closed face (of its ``wall``), the face wide enough."""
    tolerance = ON_FACE * case.particle_spacing
    of_wall = f" of wall '{probe.wall}'" if probe.wall is not None else ""
    face = sensor_face(case, probe.position, probe.wall)
    if face is None:
        faces = wall_faces(case, probe.position, probe.wall)
        nearest = (
            f"; the nearest, face {faces[0].face} of wall '{faces[0].wall}', is {faces[0].distance:.6g} m away"
            if faces
            else "; the case has no closed wall face"
        )
        raise CaseError(
            f"{key}.diameter",
            probe.diameter,
            f"a diameter makes a wall sensor, whose position {probe.position} must lie on a closed wall face"
            f"{of_wall} (within L0/{1 / ON_FACE:g} = {tolerance:.3g} m){nearest}; a point sensor takes diameter = 0",
        )
    if probe.diameter > face.room * (1.0 + 1e-9) + 1e-12 * case.particle_spacing:
        raise CaseError(
            f"{key}.diameter",
            probe.diameter,
            f"is larger than face {face.face} of wall '{face.wall}' allows around {np.round(face.centre, 9).tolist()}: "
            f"at most {face.room:.6g} m fits there (twice the distance to the face's nearest edge)",
        )
    moving = next(w for w in case.walls if w.name == face.wall).motion
    if probe.wall is None and moving is not None:
        raise CaseError(
            f"{key}.wall",
            None,
            f"the sensor lies on face {face.face} of wall '{face.wall}', which moves (motion '{moving}'): "
            f"set wall = '{face.wall}' so that the sensor moves with it",
        )


def _check_rotation(key: str, motion: Rotation, dim: int) -> None:
    if dim == 2:
        for extra in ("roll", "pitch"):
            if getattr(motion, extra) is not None:
                raise CaseError(
                    f"{key}.{extra}",
                    getattr(motion, extra).model_dump(),
                    "is a 3D key; a 2D rotation takes amplitude, omega and phase",
                )
        for needed in ("amplitude", "omega"):
            if getattr(motion, needed) is None:
                raise CaseError(f"{key}.{needed}", None, "a 2D rotation needs amplitude [deg] and omega [rad/s]")
    else:
        for extra in ("amplitude", "omega"):
            if getattr(motion, extra) is not None:
                raise CaseError(
                    f"{key}.{extra}",
                    getattr(motion, extra),
                    "is a 2D key; a 3D rotation takes [roll] and/or [pitch] tables",
                )
        if motion.roll is None and motion.pitch is None:
            raise CaseError(key, None, "a 3D rotation needs a 'roll' or a 'pitch' sinusoid (or both)")


def _check_mesh_keys(key: str, item, dim: int, base_directory: Path) -> None:
    """A region's or wall's mesh keys: 3D only, scale and offset only with a mesh, the file resolved against the
    case file's folder (read_mesh then reads and checks it)."""
    if item.mesh is None:
        if item.scale != 1.0 or item.offset is not None:
            raise CaseError(f"{key}.scale" if item.scale != 1.0 else f"{key}.offset", item.scale, "applies to a mesh")
        return
    if dim == 2:
        raise CaseError(f"{key}.mesh", item.mesh, "is a 3D key; use 'polygon' in 2D")
    if item.offset is not None:
        _check_length(f"{key}.offset", item.offset, dim)
    item.mesh = str((base_directory / item.mesh).resolve())


def _check_length(key: str, vector, length: int) -> None:
    if len(vector) != length:
        raise CaseError(key, vector, f"must have {length} component{'s' if length != 1 else ''}")


def _check_box(key: str, box, dim: int) -> None:
    for c, corner in enumerate(box):
        _check_length(f"{key}[{c}]", corner, dim)
    if any(lo >= hi for lo, hi in zip(*box)):
        raise CaseError(key, box, "the first corner must be below the second on every axis")


def _given(model, *keys) -> dict:
    return {k: getattr(model, k) for k in keys if getattr(model, k) is not None}


def _names(names) -> str:
    return ", ".join(sorted(names)) if names else "(none defined)"


def _self_intersects(polygon) -> bool:
    """Whether two non-adjacent edges of a closed polygon intersect or touch."""
    n = len(polygon)
    edges = [(polygon[i], polygon[(i + 1) % n]) for i in range(n)]
    for a in range(n):
        for b in range(a + 1, n):
            if b == a + 1 or (a == 0 and b == n - 1):
                continue
            if _segments_meet(*edges[a], *edges[b]):
                return True
    return False


def _segments_meet(p, q, r, s) -> bool:
    def orientation(a, b, c):
        value = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return (value > 0) - (value < 0)

    def on_segment(a, b, c):
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    o1, o2, o3, o4 = orientation(p, q, r), orientation(p, q, s), orientation(r, s, p), orientation(r, s, q)
    if o1 != o2 and o3 != o4:
        return True
    return any(
        o == 0 and on_segment(a, b, c) for o, a, b, c in ((o1, p, q, r), (o2, p, q, s), (o3, r, s, p), (o4, r, s, q))
    )
