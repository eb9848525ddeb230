"""Free-surface detection on known shapes (void test, see pycpm.physics.free_surface)."""

import numpy as np
import pytest

from pycpm.case import validate_case
from pycpm.case.builder import build_particles
from pycpm.neighbors import find_neighbours
from pycpm.operators import influence_radius
from pycpm.particles import Kind
from pycpm.physics.free_surface import detect_free_surface

SPACING = 0.01


def _flags(particles):
    neighbours = find_neighbours(particles.position, influence_radius(SPACING))
    return detect_free_surface(particles.position, neighbours, particles.kind, particles.normal, SPACING)


def _case(dim, regions, walls, fluids=None):
    return validate_case(
        {
            "name": "shape",
            "dimensions": dim,
            "particle_spacing": SPACING,
            "end_time": 1.0,
            "gravity": [0.0] * (dim - 1) + [-9.81],
            "regions": regions,
            "walls": walls,
            "fluids": fluids or {"water": {"density": 1000.0, "viscosity": 1e-3}},
        }
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_resting_block_flags_exactly_its_top_layer(dim):
    width = [0.2, 0.1][: dim - 1]
    box = [[0.0] * dim, width + [0.1]]
    tank = [[0.0] * dim, width + [0.2]]
    particles = build_particles(
        _case(dim, [{"fluid": "water", "box": box}], [{"name": "tank", "box": tank, "open": ["top"]}])
    )
    surface = _flags(particles)
    fluid = particles.kind == Kind.FLUID
    top = fluid & np.isclose(particles.position[:, -1], 0.1)
    assert np.array_equal(surface, top)
    assert not surface[~fluid].any()


def test_block_with_a_cavity_flags_the_cavity_rim():
    water = {"water": {"density": 1000.0, "viscosity": 1e-3}, "void": {"density": 1000.0, "viscosity": 1e-3}}
    particles = build_particles(
        _case(
            2,
            [{"fluid": "water", "box": [[0.0, 0.0], [0.3, 0.2]]}],
            [{"name": "tank", "box": [[0.0, 0.0], [0.3, 0.3]], "open": ["top"]}],
            water,
        )
    )
    # Empty a 4 x 3 cavity in the middle of the block.
    inside = np.all((particles.position > [0.12, 0.07]) & (particles.position < [0.17, 0.11]), axis=1)
    cavity = particles.position[inside & (particles.kind == Kind.FLUID)]
    particles = particles.select(~(inside & (particles.kind == Kind.FLUID)))
    surface = _flags(particles)
    fluid = particles.kind == Kind.FLUID
    # The rim: fluid particles one spacing from a removed one (diagonal corners see no void).
    gap = np.linalg.norm(particles.position[:, None, :] - cavity[None], axis=2).min(axis=1)
    rim = fluid & np.isclose(gap, SPACING)
    top = fluid & np.isclose(particles.position[:, 1], 0.2)
    assert np.array_equal(surface, rim | top)


@pytest.mark.parametrize("dim", [2, 3])
def test_falling_droplet_flags_its_outer_shell(dim):
    rng = np.random.default_rng(1)
    axis = np.arange(-6, 7)
    nodes = np.stack(np.meshgrid(*[axis] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    radius = np.linalg.norm(nodes, axis=1)
    nodes = nodes[radius <= 6]
    radius = radius[radius <= 6]
    positions = (nodes + rng.uniform(-0.1, 0.1, nodes.shape)) * SPACING
    kind = np.zeros(len(nodes), dtype=np.int8)
    neighbours = find_neighbours(positions, influence_radius(SPACING))
    surface = detect_free_surface(positions, neighbours, kind, np.zeros_like(positions), SPACING)
    assert surface[radius >= 5.5].all() if dim == 2 else surface[radius >= 5.8].all()
    assert not surface[radius <= 4.5].any()


def test_particle_in_spray_is_on_the_free_surface():
    """The cloud of the air-pocket run's run-up that threw a particle out at 13 m/s: five
    neighbours 1.8 L0 apart, each ball of radius L0 around it touching one, yet spray."""
    offsets = np.array([[-1.736, -0.132], [-1.849, 0.347], [0.209, -0.493], [0.915, -1.48], [0.405, 1.13]])
    positions = np.vstack([[0.0, 0.0], offsets]) * SPACING
    kind = np.full(len(positions), Kind.FLUID, dtype=np.int8)
    neighbours = find_neighbours(positions, influence_radius(SPACING))
    surface = detect_free_surface(positions, neighbours, kind, np.zeros_like(positions), SPACING)
    assert surface[0]


def test_particle_among_surface_particles_only_is_on_the_free_surface():
    """The cluster of a breaking crest in the sea-wall run that threw a particle out at 7 m/s: six
    neighbours (half a lattice's), every one of them on the free surface."""
    offsets = np.array([[-0.65, -1.18], [-0.95, 1.13], [-0.19, -0.55], [0.8, 0.28], [0.21, 1.2], [1.93, 0.32]])
    positions = np.vstack([[0.0, 0.0], offsets]) * SPACING
    kind = np.full(len(positions), Kind.FLUID, dtype=np.int8)
    neighbours = find_neighbours(positions, influence_radius(SPACING))
    surface = detect_free_surface(positions, neighbours, kind, np.zeros_like(positions), SPACING)
    assert surface.all()
