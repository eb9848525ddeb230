"""Walls, obstacles and regions from meshes (3D) and closed polygons (2D): the particles they give, and the
messages for bad meshes."""

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from pycpm.case import load_case, validate_case
from pycpm.case.schema import Wall
from pycpm.cli import main
from pycpm.generation.builder import build_particles
from pycpm.generation.walls import DUMMY_LAYERS, build_wall
from pycpm.particles import Kind
from pycpm.simulation import Simulation

SPACING = 0.02


def chamfered_box(length=0.6, width=0.3, height=0.4, chamfer=0.1):
    """A prismatic tank: an x-z section with its four corners cut at 45 degrees, extruded along y."""
    c = chamfer
    section = [[c, 0], [length - c, 0], [length, c], [length, height - c], [length - c, height], [c, height]]
    section += [[0, height - c], [0, c]]
    return trimesh.convex.convex_hull(np.array([[x, y, z] for x, z in section for y in (0.0, width)]))


MESHES = {
    "cube": lambda: trimesh.creation.box(extents=[0.3, 0.3, 0.3]),
    "cylinder": lambda: trimesh.creation.cylinder(radius=0.2, height=0.3, sections=48),
    "chamfered-box": chamfered_box,
}


def _case3d(walls, regions, **keys):
    return _case(3, walls, regions, **keys)


def _case(dimensions, walls, regions, **keys):
    """Water in ``regions`` among ``walls`` at L0 = SPACING, in 2D or 3D; ``keys``: further case keys."""
    return {
        "name": "geometry",
        "dimensions": dimensions,
        "particle_spacing": SPACING,
        "end_time": 0.05,
        "gravity": [0.0] * (dimensions - 1) + [-9.81],
        "fluids": {"water": {"density": 1000.0, "viscosity": 1e-3}},
        "regions": regions,
        "walls": walls,
    } | keys


def test_a_box_mesh_gives_the_particles_of_the_box_wall(tmp_path):
    trimesh.creation.box(bounds=[[0, 0, 0], [0.2, 0.1, 0.3]]).export(tmp_path / "box.stl")
    water = [{"fluid": "water", "box": [[0, 0, 0], [0.2, 0.1, 0.2]]}]
    box = build_particles(validate_case(_case3d([{"name": "tank", "box": [[0, 0, 0], [0.2, 0.1, 0.3]]}], water)))
    mesh = build_particles(validate_case(_case3d([{"name": "tank", "mesh": "box.stl"}], water), "", tmp_path))
    for kind in (Kind.FLUID, Kind.WALL):
        a, b = box.position[box.kind == kind], mesh.position[mesh.kind == kind]
        assert len(a) == len(b)
        distance, index = cKDTree(a).query(b)
        assert distance.max() < 1e-6 * SPACING  # An STL file holds float32 coordinates
    wall = box.kind == Kind.WALL
    _, index = cKDTree(box.position[wall]).query(mesh.position[mesh.kind == Kind.WALL])
    np.testing.assert_allclose(mesh.normal[mesh.kind == Kind.WALL], box.normal[wall][index], atol=1e-6)
    # Dummies: the box's within DUMMY_LAYERS L0 of its faces (the box lattice also fills its far corners)
    a, b = box.position[box.kind == Kind.DUMMY], mesh.position[mesh.kind == Kind.DUMMY]
    assert cKDTree(a).query(b)[0].max() < 1e-6 * SPACING
    outside = np.maximum(np.maximum(-a, a - [0.2, 0.1, 0.3]), 0.0)
    near = np.linalg.norm(outside, axis=1) <= DUMMY_LAYERS * SPACING * (1 + 1e-9)
    assert cKDTree(b).query(a[near])[0].max() < 1e-6 * SPACING


@pytest.mark.parametrize("name", MESHES)
@pytest.mark.parametrize("obstacle", [False, True], ids=["container", "obstacle"])
def test_mesh_walls_leave_no_gap_larger_than_a_spacing(name, obstacle, tmp_path):
    # Measured: the surface within 0.91 L0 of a wall particle, the solid within 1.6 L0 of it within 0.99 L0 of
    # a wall or dummy particle, wall particles 0.50-1.02 L0 from their nearest.
    mesh = MESHES[name]()
    mesh.export(tmp_path / "wall.stl")
    built = build_wall(Wall(name="w", mesh=str(tmp_path / "wall.stl"), obstacle=obstacle), SPACING, 3)
    surface, face = trimesh.sample.sample_surface(mesh, 20000, seed=1)
    assert cKDTree(built.wall_position).query(surface)[0].max() <= SPACING
    into_solid = -1.0 if obstacle else 1.0
    depth = np.random.default_rng(2).uniform(0.0, 1.6, len(surface)) * SPACING
    solid = surface + into_solid * mesh.face_normals[face] * depth[:, None]
    every = np.concatenate([built.wall_position, built.dummy_position])
    assert cKDTree(every).query(solid)[0].max() <= SPACING
    nearest = cKDTree(built.wall_position).query(built.wall_position, k=2)[0][:, 1]
    assert nearest.min() >= 0.5 * SPACING * (1 - 1e-9)
    inside = mesh.contains(built.dummy_position)
    assert inside.all() if obstacle else not inside.any()
    outward = np.einsum(
        "pd,pd->p", built.normal, mesh.face_normals[trimesh.proximity.closest_point(mesh, built.wall_position)[2]]
    )
    assert np.all(outward * into_solid > 0)


def _case2d(walls, regions, **keys):
    return _case(2, walls, regions, **keys)


BLOCK = [[0.3, 0.0], [0.5, 0.0], [0.5, 0.12], [0.3, 0.12]]


@pytest.mark.parametrize(
    "obstacle",
    [
        {"name": "block", "polygon": BLOCK, "obstacle": True},
        {"name": "block", "box": [BLOCK[0], BLOCK[2]], "obstacle": True},
    ],
    ids=["polygon", "box"],
)
def test_water_stays_out_of_a_submerged_block_and_rests_on_it(obstacle, tmp_path, capsys):
    case = validate_case(
        _case2d(
            [{"name": "tank", "box": [[0.0, 0.0], [0.8, 0.4]], "open": ["top"]}, obstacle],
            [{"fluid": "water", "box": [[0.0, 0.0], [0.8, 0.2]]}],
            probes=[{"name": "top", "type": "pressure", "position": [0.4, 0.12]}],
            output={"snapshot_interval": 1.0},
        )
    )
    simulation = Simulation(case, tmp_path)
    particles = simulation.particles
    fluid = particles.kind == Kind.FLUID

    def in_block(position):
        x, y = position.T
        return (x > 0.3 - 0.5 * SPACING) & (x < 0.5 + 0.5 * SPACING) & (y < 0.12 + 0.5 * SPACING)

    assert not in_block(particles.position[fluid]).any()
    assert "obstacle 'block' overlaps fluid regions" in capsys.readouterr().err  # The water box covers it
    block = particles.wall == particles.wall_names.index("block")
    assert in_block(particles.position[block & (particles.kind == Kind.DUMMY)]).all()
    summary = simulation.run(progress=False)
    assert summary.status == "completed"
    assert not in_block(particles.position[particles.kind == Kind.FLUID]).any()
    # The block's top 0.08 m under the surface carries rho g d
    assert summary.probes["top"]["peak"] == pytest.approx(1000.0 * 9.81 * 0.08, rel=0.1)


TANK = {"name": "tank", "box": [[0, 0, 0], [0.3, 0.3, 0.3]]}


def _bad_case(tmp_path, wall=None, region=None, dimensions=3, walls=None):
    water = region or {"fluid": "water", "box": [[0.02, 0.02, 0.02], [0.28, 0.28, 0.2]]}
    case = _case3d(walls or [wall or TANK], [water])
    path = tmp_path / "case.toml"
    import tomli_w

    path.write_text(tomli_w.dumps(case), encoding="utf-8")
    return str(path)


def _open_box(path, size=0.2):
    box = trimesh.creation.box(extents=[size] * 3)
    trimesh.Trimesh(box.vertices, box.faces[:-2]).export(path)


@pytest.mark.parametrize(
    "make, where, message",
    [
        (None, "wall", "must be an existing mesh file"),
        (lambda p: p.write_bytes(b"solid nonsense\nthis is not an STL\n"), "wall", "could not be read"),
        (_open_box, "region", "is not closed (watertight)"),
        (_open_box, "obstacle", "is not closed (watertight)"),
        (
            lambda p: trimesh.Trimesh(
                [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], [[0, 1, 2], [0, 1, 3]], process=False
            ).export(p),
            "wall",
            "degenerate triangles",
        ),
        (lambda p: trimesh.creation.box(extents=[0.3, 0.3, 0.03]).export(p), "obstacle", "thin along axis z"),
        (lambda p: trimesh.creation.box(extents=[0.3, 0.3, 0.3]).export(p), "mm", "thin along axis"),
        (lambda p: trimesh.creation.box(extents=[300, 300, 300]).export(p), "wall", "times the regions' box"),
        (lambda p: _open_box(p, 300), "wall", "times the regions' box"),
        (lambda p: trimesh.creation.box(extents=[100, 100, 100]).export(p), "in tank", "times the containers' box"),
        (
            lambda p: trimesh.creation.box(bounds=[[0.5, 0.1, 0.1], [0.6, 0.2, 0.2]]).export(p),
            "in tank",
            "outside the containers' box",
        ),
    ],
    ids=[
        "missing",
        "unreadable",
        "open-region",
        "open-obstacle",
        "degenerate",
        "thin",
        "millimetres",
        "container-in-millimetres",
        "open-tank-in-millimetres",
        "obstacle-in-millimetres",
        "obstacle-outside",
    ],
)
def test_bad_meshes_exit_2_with_a_message_naming_the_key(make, where, message, tmp_path, capsys):
    if make is not None:
        make(tmp_path / "part.stl")
    mesh = {"mesh": "part.stl"}
    wall = region = walls = None
    if where == "wall":
        wall = {"name": "tank"} | mesh
    elif where == "in tank":
        walls = [TANK, {"name": "block", "obstacle": True} | mesh]
    elif where == "obstacle" or where == "mm":
        wall = {"name": "tank", "obstacle": True, "offset": [0.0, 0.0, 0.0]} | mesh
        if where == "mm":
            wall["scale"] = 0.001
    else:
        region = {"fluid": "water"} | mesh
    assert main(["run", _bad_case(tmp_path, wall, region, walls=walls), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    key = {"region": "regions[0].mesh", "in tank": "walls[1].mesh"}.get(where, "walls[0].mesh")
    assert key in error and message in error and "Traceback" not in error


def test_inverted_normals_of_a_closed_mesh_are_repaired_and_said(tmp_path, capsys):
    box = trimesh.creation.box(bounds=[[0, 0, 0], [0.3, 0.3, 0.3]])
    box.invert()
    box.export(tmp_path / "part.stl")
    particles = build_particles(
        validate_case(
            _case3d([{"name": "tank", "mesh": "part.stl"}], [{"fluid": "water", "box": [[0, 0, 0], [0.3, 0.3, 0.1]]}]),
            "",
            tmp_path,
        )
    )
    assert "normals pointed inwards; inverted" in capsys.readouterr().err
    wall = particles.kind == Kind.WALL
    bottom = wall & (particles.position[:, 2] < 1e-9) & (np.abs(particles.position[:, :2] - 0.15).max(axis=1) < 0.1)
    np.testing.assert_allclose(particles.normal[bottom], [[0.0, 0.0, -1.0]] * bottom.sum(), atol=1e-12)


@pytest.mark.parametrize("pack", [False, True])
def test_a_packed_fill_holds_water_at_rest_beside_a_curved_wall(pack, tmp_path):
    # Water at rest in the mesh cylinder at L0 = 0.02 m for 0.3 s. On the bare lattice the fluid starts 0.5-1.5 L0
    # from the curved wall and the contact line moves (0.059 m/s measured); with the region packed in its layers
    # the water stays at rest (1.5e-7 m/s). The layers keep their heights and the particles their count.
    case = load_case(
        "hydrostatic-cylinder", ["particle_spacing=0.02", "end_time=0.3", "output.snapshot_interval=1"]
    ).case
    case.regions[0].pack = pack
    simulation = Simulation(case, tmp_path)
    fluid = simulation.particles.kind == Kind.FLUID
    assert fluid.sum() == 690  # Packing moves particles, it adds or removes none
    heights = np.unique(np.round(simulation.particles.position[fluid, 2], 9))
    assert len(heights) == 10  # 0.2 m of water in layers of 0.02 m
    assert simulation.run(progress=False).status == "completed"
    speed = np.linalg.norm(simulation.particles.velocity[fluid], axis=1).max()
    assert (speed < 1e-5) if pack else (speed > 1e-2)


def test_a_region_mesh_fills_its_inside(tmp_path):
    trimesh.creation.cylinder(radius=0.1, height=0.1, sections=64).apply_translation([0.15, 0.15, 0.05]).export(
        tmp_path / "water.stl"
    )
    case = _case3d([{"name": "tank", "box": [[0, 0, 0], [0.3, 0.3, 0.3]]}], [{"fluid": "water", "mesh": "water.stl"}])
    particles = build_particles(validate_case(case, "", tmp_path))
    fluid = particles.position[particles.kind == Kind.FLUID]
    assert np.hypot(fluid[:, 0] - 0.15, fluid[:, 1] - 0.15).max() < 0.1
    assert len(fluid) == pytest.approx(np.pi * 0.1**2 * 0.1 / SPACING**3, rel=0.15)


@pytest.mark.parametrize("obstacle", [False, True], ids=["container", "obstacle"])
def test_a_polygon_walls_faces_point_into_its_solid(obstacle):
    # The faces a wall sensor may lie on (case.checks.wall_faces) have the wall particles' normals.
    from pycpm.case.checks import wall_faces

    square = [[0.0, 0.0], [0.4, 0.0], [0.4, 0.4], [0.0, 0.4]]
    walls = [{"name": "w", "polygon": square[::-1] if obstacle else square, "obstacle": obstacle}]
    if obstacle:
        walls.insert(0, {"name": "tank", "box": [[-0.4, -0.4], [0.8, 0.8]]})
    case = validate_case(
        _case2d(
            walls, [{"fluid": "water", "box": [[-0.4, -0.4], [0.8, -0.2]] if obstacle else [[0.0, 0.0], [0.4, 0.2]]}]
        )
    )
    face = wall_faces(case, [0.2, 0.0], "w")[0]
    built = build_wall(case.walls[-1], SPACING, 2)
    nearest = np.argmin(np.linalg.norm(built.wall_position - [0.2, 0.0], axis=1))
    np.testing.assert_allclose(face.normal, built.normal[nearest], atol=1e-12)
    np.testing.assert_allclose(face.normal, [0.0, 1.0] if obstacle else [0.0, -1.0], atol=1e-12)


def test_a_mesh_tank_rolls_and_pitches_rigidly_and_keeps_its_water(tmp_path):
    # The chamfered prismatic tank of hydrostatic-chamfered under a roll-and-pitch motion as the seed's §5.2
    # case's: its wall particles move as one rigid body and no water leaves it (a closed tank: the run fails).
    import tomllib
    from importlib import resources

    folder = resources.files("pycpm.cases")
    data = tomllib.loads((folder / "hydrostatic-chamfered.toml").read_text())
    data |= {"particle_spacing": SPACING, "end_time": 0.1, "time_step": {"fixed": 0.005}, "probes": []}
    data["walls"][0]["motion"] = "rock"
    data["motions"] = {
        "rock": {
            "type": "rotation",
            "pivot": [0.2, 0.1, 0.0],
            "roll": {"amplitude": 4.0, "omega": 6.0},
            "pitch": {"amplitude": 4.0, "omega": 6.0, "phase": 3.14159},
        }
    }
    simulation = Simulation(validate_case(data, "", Path(str(folder))), tmp_path)
    assert simulation.run(progress=False).status == "completed"
    particles = simulation.particles  # Reordered by cell during the run, initial positions with them
    solid = particles.kind != Kind.FLUID
    before, after = particles.initial_position[solid], particles.position[solid]
    pairs = np.random.default_rng(0).integers(0, len(before), (500, 2))

    def distances(x):
        return np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)

    np.testing.assert_allclose(distances(after), distances(before), atol=1e-12)
    assert np.abs(after - before).max() > 0.005  # It turned
