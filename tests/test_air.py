"""Compressible air (Eqs. 20-21): its state, its PPE rows and the voids of a pocket."""

import json

import numpy as np
import pytest

from pycpm.case import CaseError, load_case, validate_case
from pycpm.generation.builder import build_particles
from pycpm.particles import Kind
from pycpm.physics import air
from pycpm.physics import step as time_step
from pycpm.physics.trapped_gas import TrappedGas, trapped_gas
from pycpm.simulation import Simulation
from pycpm.stepping import stepper_for

P_ATM = 1.013e5


def _air_box(regions, pressure=None):
    """A closed 0.4 m x 0.3 m tank of air at L0 = 0.01 m."""
    extra = {} if pressure is None else {"pressure": pressure}
    air_regions = [{"fluid": "air", "box": box} | extra for box in regions]
    return validate_case(
        {
            "name": "air-box",
            "dimensions": 2,
            "particle_spacing": 0.01,
            "end_time": 0.1,
            "gravity": [0.0, -9.81],
            "fluids": {"air": {"density": 1.204, "viscosity": 1.983e-5, "compressible": True}},
            "regions": air_regions,
            "walls": [{"name": "tank", "box": [[0.0, 0.0], [0.4, 0.3]]}],
        }
    )


def test_state_follows_the_adiabat():
    pressure = np.array([0.5, 1.0, 2.0]) * P_ATM
    gamma = np.full(3, 1.4)
    density = air.state_density(pressure, np.full(3, 1.204), gamma, P_ATM)
    np.testing.assert_allclose(density, 1.204 * np.array([0.5, 1.0, 2.0]) ** (1 / 1.4), rtol=1e-14)
    np.testing.assert_allclose(pressure / density**1.4, P_ATM / 1.204**1.4, rtol=1e-12)  # p / rho^gamma constant
    assert air.compressibility(np.array([P_ATM]), np.array([1.4]), 1e-3)[0] == pytest.approx(1 / (1.4 * P_ATM * 1e-6))


def test_an_air_region_starts_at_its_own_pressure():
    particles = build_particles(_air_box([[[0.0, 0.0], [0.4, 0.3]]], pressure=1.1e5))
    fluid = particles.kind == Kind.FLUID
    np.testing.assert_allclose(particles.pressure[fluid], 1.1e5)
    np.testing.assert_allclose(particles.density[fluid], 1.204 * (1.1e5 / P_ATM) ** (1 / 1.4), rtol=1e-12)


def test_pressure_on_an_incompressible_region_is_refused():
    with pytest.raises(CaseError, match=r"regions\[0\]\.pressure.*incompressible"):
        load_case("hydrostatic", ["regions.0.pressure=1.1e5"])


def test_air_at_rest_in_a_closed_box_stays_at_rest():
    # The seed's density form of Eq. (21) took this box from rest to speeds growing fivefold every 10 steps;
    # the velocity form linearised about p^n keeps it still (measured: below 1e-6 m/s after 60 steps).
    case = _air_box([[[0.0, 0.0], [0.4, 0.3]]])
    particles = build_particles(case)
    stepper = stepper_for(case, particles)
    for _ in range(60):
        stepper.step(1e-3)
    fluid = particles.kind == Kind.FLUID
    assert np.linalg.norm(particles.velocity[fluid], axis=1).max() < 1e-5
    pressure = particles.pressure[fluid] - P_ATM
    assert np.ptp(pressure) < 1.204 * 9.81 * 0.3 + 0.1  # Hydrostatic in the air, nothing more


def test_a_void_inside_a_pocket_is_not_at_atmospheric_pressure():
    # A 4 L0 layer of void across a pocket at 5 kPa over atmospheric: p_atm on its edges would accelerate the
    # air at 5 kPa / (rho_a L0) = 4e5 m/s^2; held at the mean of their neighbours, they only start to fall.
    case = _air_box([[[0.0, 0.0], [0.4, 0.14]], [[0.0, 0.18], [0.4, 0.3]]], pressure=P_ATM + 5000.0)
    particles = build_particles(case)
    stepper = stepper_for(case, particles)
    stepper.step(1e-3)
    fluid = particles.kind == Kind.FLUID
    assert stepper.diagnostics.surface.sum() >= 40  # Both edges of the void are free surface by the void test
    assert particles.pressure[fluid].min() > P_ATM + 4900.0
    assert np.linalg.norm(particles.velocity[fluid], axis=1).max() < 0.1


OPEN_BOX = {"name": "tank", "box": [[0.0, 0.0], [0.4, 0.3]], "open": ["top"]}
#: The same tank as one line with a lid over its first 0.1 m: the lid's dummies stand 2 L0 above the walls' top.
LIDDED_LINE = {"name": "tank", "polyline": [[0.1, 0.3], [0.0, 0.3], [0.0, 0.0], [0.4, 0.0], [0.4, 0.3]]}


@pytest.mark.parametrize(
    ("wall", "air_top"),
    [(OPEN_BOX, 0.3), (OPEN_BOX, 0.25), (LIDDED_LINE, 0.3)],
    ids=["box-to-the-top", "box-below-the-top", "lidded-line-to-the-top"],
)
def test_air_open_to_the_atmosphere_vents_at_atmospheric_pressure(wall, air_top):
    # Air over water in an open tank: the air's top layer borders the open space, so it takes p_atm and the
    # air below it carries only its own head (rho_a g h = 0.6 Pa here). The earlier rule, held unless within
    # 1.5 L0 of the highest wall or dummy particle, held the top layer of air below the walls' top, and a
    # lid's dummies put that top 2 L0 above the walls: with no atmospheric row left the air's level drifted
    # (-1.8 kPa in the open leg of a U-tube whose other leg is closed).
    case = validate_case(_water_under_air(wall, air_top))
    particles = build_particles(case)
    stepper = stepper_for(case, particles)
    for _ in range(5):
        stepper.step(1e-3)
    air_particles = (particles.kind == Kind.FLUID) & (particles.fluid == 1)
    top = air_particles & stepper.diagnostics.surface
    assert top.sum() >= 10  # The top layer of the air
    np.testing.assert_allclose(particles.pressure[top], P_ATM, atol=1e-9)
    assert np.abs(particles.pressure[air_particles] - P_ATM).max() < 2.0


def _ring_in_lattice(radius, count, spacing=0.01):
    """An open square lattice 0.2 m across with a disc of ``radius`` emptied at its centre and ``count``
    particles on the disc's edge; returns the positions and how many are on the ring."""
    grid = np.stack(np.meshgrid(np.arange(21), np.arange(21), indexing="ij"), -1).reshape(-1, 2) * spacing
    centre = np.array([0.1, 0.1])
    lattice = grid[np.linalg.norm(grid - centre, axis=1) > radius]
    angles = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
    ring = centre + radius * np.stack([np.cos(angles), np.sin(angles)], 1)
    return np.concatenate([lattice, ring]), count


def test_open_space_tells_closed_voids_and_gaps_from_open_space():
    # A ring of particles about 1.5 L0 apart around an empty disc, inside an open square lattice: the disc is
    # closed (its particles border no open space), the lattice's outer rows are open. A disc of 6.5 L0 radius is
    # more than a gap (GAP_VOLUME), one of 2.5 L0 is one.
    spacing = 0.01
    positions, ring = _ring_in_lattice(0.065, 28)  # 1.46 L0 apart
    space = air.open_space(positions, spacing)
    vented, ambient = space.vented, space.ambient
    outer = np.any((positions < 0.5 * spacing) | (positions > 0.2 - 0.5 * spacing), axis=1)
    assert vented[outer].all() and not vented[~outer].any()
    assert ambient[-ring:].all()
    positions, ring = _ring_in_lattice(0.025, 12)  # 1.31 L0 apart
    space = air.open_space(positions, spacing)
    vented, ambient = space.vented, space.ambient
    outer = np.any((positions < 0.5 * spacing) | (positions > 0.2 - 0.5 * spacing), axis=1)
    assert (vented == outer).all() and (ambient == outer).all()


def test_a_closed_void_keeps_the_gas_it_closed_over_on_the_adiabat():
    # The ring's disc is a closed void larger than a gap: it closes at p_atm, and as the ring shrinks its particles
    # take p_atm (V0 / V)^gamma, V the disc within the free surface half a spacing inside the ring. The grid's
    # cells are L0 / 2 across: measured within 6.2 % of that gauge over a compression to 2.2 p_atm. Particles
    # that border open space keep p_atm; shrunk to a gap, the void holds no gas.
    spacing, gamma = 0.01, 1.4
    last = TrappedGas.none()
    disc = lambda r: np.pi * (r - 0.5 * spacing) ** 2  # noqa: E731
    for radius, count in [(0.065, 28), (0.062, 27), (0.058, 25), (0.055, 24), (0.05, 22), (0.025, 12)]:
        positions, ring = _ring_in_lattice(radius, count)
        space = air.open_space(positions, spacing)
        every = np.ones(len(positions), bool)
        last, pressure = trapped_gas(space, every, ~every, spacing, last, gamma, P_ATM)
        expected = P_ATM * ((disc(0.065) / disc(radius)) ** gamma - 1.0) if radius > 0.025 else 0.0
        assert space.vented.sum() > 50 and np.all(pressure[space.vented] == 0.0)
        np.testing.assert_allclose(pressure[-ring:], expected, rtol=0.065)
        beside_air, _ = trapped_gas(space, every, every, spacing, last, gamma, P_ATM)
        assert not beside_air.amount.any()  # Bordered by air: the air's pocket, not trapped gas


def _lattice_with_hole(spacing, hole, keep=lambda p: np.zeros(len(p), bool)):
    """A square lattice 0.6 x 0.4 m with the nodes strictly inside the box ``hole`` removed, those that ``keep``
    picks (a mask of positions) kept."""
    grid = np.stack(np.meshgrid(np.arange(61), np.arange(41), indexing="ij"), -1).reshape(-1, 2) * spacing
    (x0, y0), (x1, y1) = hole
    inside = (grid[:, 0] > x0 + 1e-9) & (grid[:, 0] < x1 - 1e-9) & (grid[:, 1] > y0 + 1e-9) & (grid[:, 1] < y1 - 1e-9)
    return grid[~inside | keep(grid)]


def test_a_trapped_void_that_opens_in_part_keeps_the_share_of_the_part_still_closed():
    # A closed void 40 by 20 L0 is cut in two by a row of particles, and its right half opened to the outside.
    # The left half keeps the gas of the cells it holds: near p_atm (the row took 2 % of its space), not the
    # whole void's gas squeezed into half of it (1.8 p_atm over).
    spacing, gamma = 0.01, 1.4
    before = _lattice_with_hole(spacing, [[0.1, 0.1], [0.5, 0.3]])
    every = np.ones(len(before), bool)
    last, pressure = trapped_gas(
        air.open_space(before, spacing), every, ~every, spacing, TrappedGas.none(), gamma, P_ATM
    )
    assert last.amount.max() > 0 and np.all(pressure == 0.0)
    divider = lambda p: np.isclose(p[:, 0], 0.3)  # noqa: E731
    after = _lattice_with_hole(spacing, [[0.1, 0.1], [0.6 + spacing, 0.3]], keep=divider)  # Open to the right
    space = air.open_space(after, spacing)
    every = np.ones(len(after), bool)
    gas, pressure = trapped_gas(space, every, ~every, spacing, last, gamma, P_ATM)
    left = (after[:, 0] < 0.25) & (after[:, 1] > 0.05) & (after[:, 1] < 0.35) & ~space.vented
    assert left.sum() > 20 and np.all(np.abs(pressure[left]) < 0.05 * P_ATM)
    assert np.all(pressure[space.vented] == 0.0) and (gas.amount > 0).sum() == 1


def _water_under_air(wall, air_top=0.3, spacing=0.02, **keys):
    """Water 0.2 m deep under air up to ``air_top`` in a 0.4 m tank (``wall``), at L0 = ``spacing``; ``keys``
    are further case keys."""
    return {
        "name": "water-under-air",
        "dimensions": 2,
        "particle_spacing": spacing,
        "end_time": 0.1,
        "gravity": [0.0, -9.81],
        "fluids": {
            "water": {"density": 1000.0, "viscosity": 1e-3},
            "air": {"density": 1.204, "viscosity": 1.983e-5, "compressible": True},
        },
        "regions": [
            {"fluid": "water", "box": [[0.0, 0.0], [0.4, 0.2]]},
            {"fluid": "air", "box": [[0.0, 0.2], [0.4, air_top]]},
        ],
        "walls": [wall],
    } | keys


def _open_air_case(wall):
    return _water_under_air(wall, end_time=0.01, time_step={"fixed": 1e-3}, output={"snapshot_interval": 1.0})


@pytest.mark.parametrize("wall", [OPEN_BOX, {"name": "tank", "box": [[0.0, 0.0], [0.4, 0.3]]}], ids=["open", "closed"])
def test_air_that_rises_out_of_an_open_tank_joins_the_atmosphere(wall, tmp_path, monkeypatch):
    # An air particle put 1.5 L0 above the walls' top: out of an open tank it is vented (taken out of the run and
    # counted in summary.json, nothing else changes); a closed tank vents nothing.
    simulation = Simulation(validate_case(_open_air_case(wall)), tmp_path)
    particles = simulation.particles
    last_air = np.flatnonzero((particles.kind == Kind.FLUID) & (particles.fluid == 1))[-1]
    original = time_step.TimeStepper.step

    def step(self, dt):
        original(self, dt)
        if self.steps == 3:
            self.particles.position[last_air] = [0.2, 0.33]

    monkeypatch.setattr(time_step.TimeStepper, "step", step)
    fluid = particles.count(Kind.FLUID)
    summary = simulation.run(progress=False)
    assert summary.status == "completed", summary.reason
    vented = 1 if wall.get("open") else 0
    assert summary.vented_air_particles == vented and summary.removed_particles == 0
    assert summary.particles["fluid"] == fluid - vented
    assert json.loads((tmp_path / "summary.json").read_text())["vented_air_particles"] == vented
    resumed = Simulation(validate_case(_open_air_case(wall) | {"end_time": 0.012}), tmp_path, restart=tmp_path)
    assert resumed.schedule.vented == vented and resumed.run(progress=False).vented_air_particles == vented


def test_a_closed_void_in_water_under_air_is_filled_not_atmospheric():
    # A hole 4 L0 across, 0.1 m deep in water (its top 0.205 m, half a spacing above the top row) under air in a
    # closed tank (the gap a flow round a convex corner leaves): with air in the model it is not atmosphere. Its rim
    # is interior (no free surface) and carries the water's head, rho g d = 981 Pa over the air; at p_atm, as before,
    # the U-tube at L0 = 2.5 mm parted from its inner corners and its pocket's period fell 24 % below the model's.
    # (Measured: 0.75-1.24 of the head.)
    case = validate_case(_water_under_air({"name": "tank", "box": [[0.0, 0.0], [0.4, 0.3]]}, spacing=0.01))
    particles = build_particles(case)
    hole = np.all(np.abs(particles.position - [0.205, 0.105]) < 0.02, axis=1) & (particles.kind == Kind.FLUID)
    assert hole.sum() == 16
    particles.remove(hole)
    stepper = stepper_for(case, particles)
    stepper.step(1e-3)
    rim = (particles.kind == Kind.FLUID) & (np.max(np.abs(particles.position - [0.205, 0.105]), axis=1) < 0.03)
    assert rim.sum() == 20
    assert not stepper.diagnostics.surface[rim].any()
    air_pressure = particles.pressure[(particles.kind == Kind.FLUID) & (particles.fluid == 1)].mean()
    head = 1000 * 9.81 * (0.205 - particles.position[rim, 1])
    ratio = (particles.pressure[rim] - air_pressure) / head
    assert 0.5 < ratio.min() and ratio.max() < 1.5  # The first step's collapse of the hole, not p_atm (ratio 0)


def test_the_last_steps_flags_follow_their_particles_when_they_are_reordered():
    # The gap rule reads the last step's free surface (closed_voids' at_atmosphere); the stepper reorders the
    # particles by cell every numerics.reorder_interval steps, and the flags must move with them.
    case = _air_box([[[0.0, 0.0], [0.4, 0.14]], [[0.0, 0.18], [0.4, 0.3]]])
    particles = build_particles(case)
    stepper = stepper_for(case, particles)
    stepper.step(1e-3)
    top = particles.position[stepper.diagnostics.surface].copy()
    assert len(top) >= 40
    particles.reorder(np.arange(len(particles))[::-1])  # Scramble, so that the cell order moves every row
    stepper.diagnostics.surface = stepper.diagnostics.surface[::-1]
    stepper._reorder()
    assert {tuple(r) for r in particles.position[stepper.diagnostics.surface]} == {tuple(r) for r in top}


CLOSED_BOX = {"name": "tank", "box": [[0.0, 0.0], [0.4, 0.3]]}


def _pocket_period(height, pressure, column=0.2, gamma=1.4):
    """2 pi sqrt(rho_w h H_a / (gamma p)): air.pocket_period's mass on the air spring."""
    return 2 * np.pi * np.sqrt(1000.0 * column * height / (gamma * pressure))


@pytest.mark.parametrize(
    "source, expected",
    [
        (_water_under_air(CLOSED_BOX), _pocket_period(0.08, 101300.0)),  # 4 rows of air, 1 at the interface
        (_water_under_air(OPEN_BOX), np.inf),  # Its air vents at the top: no spring
        ("u-tube-air-open", _pocket_period(0.195, 106300.0, column=0.25)),  # The closed leg: 39 rows of air
    ],
    ids=["closed-tank", "open-tank", "u-tube-air-open"],
)
def test_a_closed_pockets_period_is_its_air_spring_on_the_liquid_column(source, expected):
    case = validate_case(source) if isinstance(source, dict) else load_case(source).case
    stepper = stepper_for(case, build_particles(case))
    assert stepper.diagnostics.pocket_period == pytest.approx(expected, rel=1e-12)


def test_a_stiff_pocket_sets_the_time_step_and_says_so(tmp_path, capsys):
    # 2 rows of air (H_a = 0.04 m) over 0.2 m of water: T = 47 ms, 2.4 ms a step at 20 a period, against
    # Eq. (13)'s 9.0 ms at rest for L0 = 0.02 m.
    case = validate_case(
        _water_under_air(
            CLOSED_BOX, air_top=0.25, end_time=0.02, output={"snapshot_interval": 1.0, "probe_interval": 1.0}
        )
    )
    steps = []
    summary = Simulation(case, tmp_path).run(progress=False, on_step=lambda s: steps.append(s.time))
    bound = _pocket_period(0.04, 101300.0) / 20
    assert summary.status == "completed"
    assert np.diff([0.0] + steps).max() <= bound * (1 + 1e-9)
    # 0.02 s in 9 steps of at most 2.36 ms; the last one's length the end time sets
    assert summary.pocket_limited_steps == summary.steps - 1 == 8
    assert summary.trapped_gas_steps == 0 and summary.trapped_gas_gauge is None  # Air fills the box: no void
    assert "an air pocket's natural period sets the time step" in capsys.readouterr().err
    fixed = _water_under_air(CLOSED_BOX, air_top=0.25, end_time=0.004, time_step={"fixed": 0.004})
    summary = Simulation(validate_case(fixed), tmp_path / "fixed").run(progress=False)
    assert any("steps in an air pocket's natural period" in w for w in summary.warnings)


def test_a_restart_keeps_the_pocket_bound_and_its_count(tmp_path):
    # The bound of the first step after a restart is the saved one (the last step's pockets), and the liquid
    # height it uses is the run's at its start: the restarted run takes the uninterrupted run's steps.
    def case(end):
        return validate_case(
            _water_under_air(
                CLOSED_BOX,
                air_top=0.25,
                end_time=end,
                output={"snapshot_interval": 1.0, "probe_interval": 0.005, "checkpoint_interval": 0.01},
                probes=[{"name": "P_air", "type": "pressure", "position": [0.2, 0.3], "absolute": True}],
            )
        )

    whole = Simulation(case(0.02), tmp_path / "whole").run(progress=False)
    Simulation(case(0.01), tmp_path / "half").run(progress=False)
    resumed = Simulation(case(0.02), tmp_path / "half", restart=tmp_path / "half").run(progress=False)
    assert resumed.pocket_limited_steps == whole.pocket_limited_steps > 0
    assert (tmp_path / "half" / "probes.csv").read_bytes() == (tmp_path / "whole" / "probes.csv").read_bytes()
