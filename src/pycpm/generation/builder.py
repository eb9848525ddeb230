"""From a validated case to the initial ParticleSet: fluid fill, walls, masses (Eq. 9)."""

import sys

import numpy as np
from scipy.spatial import cKDTree

from pycpm.case.errors import CaseError
from pycpm.generation.packing import pack_layers
from pycpm.generation.fill import fill_regions
from pycpm.case.schema import Case
from pycpm.generation.walls import MIN_SEPARATION, WallParticles, build_wall, clearance, surface_distance
from pycpm.neighbours import cell_order, find_neighbours
from pycpm.operators.weights import influence_radius
from pycpm.particles import Kind, ParticleSet
from pycpm.physics.air import state_density
from pycpm.physics.density import particle_mass, weight_sums
from pycpm.physics.free_surface import detect_free_surface


def build_particles(case: Case) -> ParticleSet:
    """The initial particles of a case, ordered by cell, with masses from Eq. (9) (see below for the surface)."""
    dim, spacing = case.dimensions, case.particle_spacing
    fluid_position, fluid_region = fill_regions(case)
    densities = np.array([f.density for f in case.fluids.values()])
    wall_fluid = int(np.argmax(densities))  # Walls take the densest fluid's reference density

    positions, normals, kinds, walls, nearest = [], [], [], [], []
    total = 0
    built_walls = [build_wall(wall, spacing, dim) for wall in case.walls]
    for w, wall in enumerate(case.walls):
        built = built_walls[w]
        if wall.motion is not None:
            built = _trimmed(built, [b for v, b in enumerate(built_walls) if v != w], spacing, wall.name)
        m, q = len(built.wall_position), len(built.dummy_position)
        positions += [built.wall_position, built.dummy_position]
        normals += [built.normal, np.zeros((q, dim))]
        kinds += [np.full(m, Kind.WALL), np.full(q, Kind.DUMMY)]
        walls += [np.full(m + q, w)]
        nearest += [np.full(m, -1), built.nearest_wall + total]  # Relative to the first solid particle
        total += m + q
    if case.walls:
        solid = np.concatenate(positions)
        solid_normal = np.concatenate(normals)
        keep = _clear_of_walls(fluid_position, solid, solid_normal, spacing)
        for wall, built in zip(case.walls, built_walls):
            if (wall.box is not None and not wall.obstacle) or wall.polyline is not None:
                keep &= surface_distance(wall, fluid_position, dim) >= MIN_SEPARATION * spacing * (1.0 - 1e-9)
            else:
                depth = clearance(built, fluid_position)
                keep &= depth >= MIN_SEPARATION * spacing * (1.0 - 1e-9)
                if wall.obstacle:
                    _say_overlap(wall.name, fluid_region[depth < 0.0])
        fluid_position, fluid_region = fluid_position[keep], fluid_region[keep]
        packed = np.array([region.pack for region in case.regions])[fluid_region]
        if packed.any():
            gravity = np.asarray(case.gravity, float)
            fluid_position = pack_layers(fluid_position, packed, solid, solid_normal, gravity, spacing)
    if len(fluid_position) == 0:
        raise CaseError(
            "regions",
            [r.model_dump(exclude_none=True) for r in case.regions],
            "hold no fluid particle inside the walls; check the boxes against particle_spacing",
        )

    n_fluid = len(fluid_position)
    names = list(case.fluids)
    fluid_index = np.array([names.index(r.fluid) for r in case.regions])[fluid_region]
    # Air regions start at their own absolute pressure (default atmospheric); water at atmospheric.
    region_pressure = [case.atmospheric_pressure if r.pressure is None else r.pressure for r in case.regions]
    solid_nearest = np.concatenate(nearest) if nearest else np.zeros(0, dtype=np.int64)
    position = np.concatenate([fluid_position] + positions)
    kind = np.concatenate([np.full(n_fluid, Kind.FLUID)] + kinds).astype(np.int8)
    fluid = np.concatenate([fluid_index, np.full(total, wall_fluid)]).astype(np.int8)
    wall = np.concatenate([np.full(n_fluid, -1)] + walls).astype(np.int32)
    normal = np.concatenate([np.zeros((n_fluid, dim))] + normals)
    nearest_wall = np.concatenate([np.full(n_fluid, -1), solid_nearest]).astype(np.int64)
    nearest_wall[kind == Kind.DUMMY] += n_fluid
    reference_density = densities[fluid]
    n = len(position)
    pressure = np.concatenate([np.asarray(region_pressure)[fluid_region], np.full(total, case.atmospheric_pressure)])
    air = (kind == Kind.FLUID) & np.array([f.compressible for f in case.fluids.values()])[fluid]
    gamma = np.array([f.gamma for f in case.fluids.values()])[fluid]
    density = reference_density.copy()
    density[air] = state_density(pressure[air], reference_density[air], gamma[air], case.atmospheric_pressure)
    particles = ParticleSet(
        position=position,
        velocity=np.zeros((n, dim)),
        pressure=pressure,
        density=density,
        reference_density=reference_density,
        mass=np.zeros(n),
        kind=kind,
        fluid=fluid,
        wall=wall,
        normal=normal,
        nearest_wall=nearest_wall,
        initial_position=position.copy(),
        initial_normal=normal.copy(),
        fluid_names=tuple(case.fluids),
        wall_names=tuple(w.name for w in case.walls),
    )
    radius = influence_radius(spacing)
    particles.reorder(cell_order(particles.position, radius))
    neighbours = find_neighbours(particles.position, radius)
    compressible = np.array([f.compressible for f in case.fluids.values()])[particles.fluid]
    compressible &= particles.kind == Kind.FLUID
    sums = weight_sums(particles.position, neighbours, compressible)
    # Eq. (9) gives a particle on the free surface, whose support is partly empty, a
    # mass up to three times the interior one; carried into the interior by the flow
    # it would read as over-dense ever after (docs/theory.md, masses). Surface particles
    # (where the PPE imposes the pressure, so their density enters nothing) take the
    # interior value of their fluid instead; every other particle keeps Eq. (9).
    fluid = particles.kind == Kind.FLUID
    surface = detect_free_surface(particles.position, neighbours, particles.kind, particles.normal, spacing)
    for f in range(len(case.fluids)):
        interior = fluid & ~surface & (particles.fluid == f)
        if interior.any():
            sums[fluid & surface & (particles.fluid == f)] = np.median(sums[interior])
    try:
        particles.mass = particle_mass(particles.density, sums)  # Air: its density at its initial pressure
    except ValueError as error:
        raise CaseError("particle_spacing", spacing, f"leaves isolated particles: {error}") from None
    return particles


def _say_overlap(obstacle: str, regions: np.ndarray) -> None:
    """Say which regions an obstacle overlaps (their lattice nodes inside it are left empty, as a wall's solid
    side is)."""
    if regions.size:
        counts = ", ".join(f"regions[{r}]: {n}" for r, n in zip(*np.unique(regions, return_counts=True)))
        print(
            f"pycpm: note: obstacle '{obstacle}' overlaps fluid regions; their lattice nodes inside it are left empty "
            f"({counts})",
            file=sys.stderr,
        )


def _trimmed(moving: WallParticles, others: list[WallParticles], spacing: float, name: str) -> WallParticles:
    """A moving wall without its particles that overlap another wall at t = 0.

    A paddle whose lower end touches the floor would put particles on, or within L0/2
    of, the floor's, or inside the floor's solid: those go (so do the dummies whose wall
    particle went), and the paddle slides along the floor with the floor's particles
    closing the gap between them, never duplicating one.
    """
    if not others:
        return moving
    solid = np.concatenate([p for b in others for p in (b.wall_position, b.dummy_position)])
    solid_normal = np.concatenate([n for b in others for n in (b.normal, np.zeros_like(b.dummy_position))])
    keep_wall = _clear_of_walls(moving.wall_position, solid, solid_normal, spacing)
    if not keep_wall.any():
        raise CaseError(f"walls.{name}", "(geometry)", "lies entirely within L0/2 of other walls or inside them")
    keep_dummy = _clear_of_walls(moving.dummy_position, solid, solid_normal, spacing) & keep_wall[moving.nearest_wall]
    new_index = np.cumsum(keep_wall) - 1
    return WallParticles(
        moving.wall_position[keep_wall],
        moving.normal[keep_wall],
        moving.dummy_position[keep_dummy],
        new_index[moving.nearest_wall[keep_dummy]],
    )


def _clear_of_walls(position, solid, solid_normal, spacing) -> np.ndarray:
    """Fluid nodes at least L0/2 from every wall and dummy particle and not on a wall's solid side."""
    distance, _ = cKDTree(solid).query(position)
    is_wall = np.linalg.norm(solid_normal, axis=1) > 0
    _, nearest = cKDTree(solid[is_wall]).query(position)
    wall_position, wall_normal = solid[is_wall][nearest], solid_normal[is_wall][nearest]
    solid_side = np.einsum("pd,pd->p", position - wall_position, wall_normal) > 0.0
    return (distance >= MIN_SEPARATION * spacing * (1.0 - 1e-9)) & ~solid_side
