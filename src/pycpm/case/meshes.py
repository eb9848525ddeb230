"""Triangle meshes that a case names (STL, ASCII or binary, OBJ, PLY: what trimesh reads), read and checked.

:func:`read_mesh` loads a mesh, scales and moves it, and checks it with one clear message per fault (a
CaseError, exit 2): a missing or unreadable file, degenerate triangles, a region, container or obstacle that is
not closed (watertight), normals that trimesh cannot make consistent, and a closed mesh thinner than 2 L0
along an axis. Inconsistent or inverted normals of a closed mesh are repaired (trimesh.repair) and said on
stderr; a closed mesh is then oriented outwards (positive volume). :mod:`pycpm.generation.surface` samples
the surface.
"""

import functools
import sys
from pathlib import Path

import numpy as np

from pycpm.case.errors import CaseError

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


def wall_mesh(wall, spacing: float, key: str | None = None):
    """The checked mesh of a ``mesh`` wall (closed where it is an obstacle); ``key`` names it in messages."""
    key = key or f"walls.{wall.name}.mesh"
    return read_mesh(wall.mesh, key, wall.scale, wall.offset, spacing, wall.obstacle)


def solid_sign(wall, mesh) -> float:
    """The sign that turns the (outward) face normals of a mesh wall's ``mesh`` into normals into its solid: +1 for a
    closed container, -1 for an obstacle and for an open mesh (a plate, its fluid on its normals' side)."""
    return 1.0 if mesh.is_watertight and not wall.obstacle else -1.0


def region_mesh(region, spacing: float, key: str = "regions.mesh"):
    """The checked mesh of a ``mesh`` region (closed)."""
    return read_mesh(region.mesh, key, region.scale, region.offset, spacing, closed=True)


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
