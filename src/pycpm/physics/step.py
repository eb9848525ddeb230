"""One CPM time step (seed §3.1), stage by stage, and the state a checkpoint keeps of it.

``TimeStepper.step`` reads as the algorithm:

1. motion of the walls to where the step's geometry is (boundary.py);
2. predictor, Eqs. (3)-(4): v* = v + dt (nu lap v + g), r* = r + dt v* (viscosity.py, integration.py);
3. neighbours at r*;
4. free surface, wet and dry walls, phases (free_surface.py, boundary.py, air.py), Taylor coefficients at r*
   (Eqs. 14-17), density at r* (Eq. 6) and the divergence of v*;
5. PPE (Eq. 5 or the split source, with Eq. 19 and Eq. 21's compressible rows) assembled (pressure_system.py)
   and solved for the gauge pressure;
6. corrector, Eqs. (11)-(12) with the gradient of Eq. (18), the collision model (collision.py) and the
   band viscosity (viscosity.py); particle shifting (shifting.py); the wall clearance (boundary.py).

Pair densities in Eqs. (18)-(19) are the particles' reference densities (air: its state on the adiabat),
so in water the 2/(rho_i + rho_j) weight is 1/rho0 exactly, free of the noise of rho*. The viscous term
of step k uses the coefficients of step k-1's r*, which differ from those at r^k only by the pressure
correction dt^2 grad(p)/rho of one step. Water and air (seed §3.3) are fluid particles of one PPE: see
air.py and pressure_system.py.
"""

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from pycpm.linalg import get_solver, solve
from pycpm.neighbours import NeighbourList, cell_order, find_neighbours
from pycpm.operators import (
    TaylorCoefficients,
    influence_radius,
    pair_weights,
    taylor_coefficients,
    two_phase_gradient,
    vector_laplacian,
)
from pycpm.parallel import keep_blas_single_threaded, keep_freed_memory
from pycpm.particles import Kind, ParticleSet
from pycpm.physics import air, boundary, integration, pressure_system
from pycpm.physics.collision import collide
from pycpm.physics.density import weight_sums
from pycpm.physics.free_surface import detect_free_surface
from pycpm.physics.model import Model
from pycpm.physics.shifting import ShiftScales, shifting
from pycpm.physics.state import Prediction, Surroundings
from pycpm.physics.trapped_gas import TrappedGas, trapped_gas
from pycpm.physics.viscosity import BandParticles, surface_viscosity


@dataclass
class StepTimes:
    """Wall-clock seconds spent, split as the seed's Table 2: PPE solve and everything else."""

    solver: float = 0.0
    other: float = 0.0


@dataclass
class StepDiagnostics:
    """What the last step saw, for probes, output and failure checks."""

    surface: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    wet: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    fluid_neighbours: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # Per particle, at r*
    unknowns: int = 0
    density_error: float = 0.0  # Mean |rho* - rho0| / rho0 over interior water
    unfitted_fraction: float = 0.0  # Share of the fluid that is interior but has a first-order or no Taylor fit
    pocket_period: float = math.inf  # air.pocket_period at the step's r* and p^n [s]
    trapped_gauge: tuple[float, float] | None = None  # Least and largest gauge pressure of trapped voids [Pa]
    cavitating: int = 0  # Liquid particles raised to the solve's floor (their vapour pressure; clamped: zero gauge)


DIAGNOSTIC_ARRAYS = ("surface", "wet", "fluid_neighbours")


class TimeStepper:
    """The time step of ``model`` on ``particles``; ``walls``: the moving walls (an object with
    ``state(particles, t)`` and truth for "any wall moves"), or None."""

    def __init__(self, model: Model, particles: ParticleSet, walls=None, solver_name: str = "auto"):
        self.model = model
        self.particles = particles
        self.walls = walls
        self.radius = influence_radius(model.spacing)
        self.solver = get_solver(solver_name)
        keep_blas_single_threaded()  # After the solver's imports have loaded SciPy's OpenBLAS
        keep_freed_memory()
        compressible = model.per_fluid("compressible").astype(bool)
        self.has_air = self._anywhere(bool(np.any(compressible[particles.fluid] & (particles.kind == Kind.FLUID))))
        self.times = StepTimes()
        self.diagnostics = StepDiagnostics()
        self.steps = 0
        self.time = 0.0
        boundary.place_walls(particles, self._walls_at(0.0))
        if self.has_air:  # The first step's bound; each step then measures the pockets it sees
            self.diagnostics.pocket_period = self._initial_pocket_period()
        self.trapped = TrappedGas.none()
        self.last_system: pressure_system.PressureSystem | None = None  # For inspection
        # The neighbours and coefficients the next step's viscous term uses (the last step's, at its r*)
        self.viscous_operators: tuple[NeighbourList, TaylorCoefficients] | None = None

    def state(self) -> tuple[dict, dict]:
        """What the next step depends on beyond the particles: (arrays, plain values) for a checkpoint.

        The clock, step count, timers, the last step's diagnostics, the viscous operators the next
        step reuses and the trapped voids' gas; :meth:`restore` puts them back into a stepper built on the same
        particles."""
        d = self.diagnostics
        arrays = {f"diagnostics.{name}": getattr(d, name) for name in DIAGNOSTIC_ARRAYS}
        if self.viscous_operators is not None:
            neighbours, coefficients = self.viscous_operators
            arrays |= {
                "viscous.offsets": neighbours.offsets,
                "viscous.indices": neighbours.indices,
                "viscous.gradient": coefficients.gradient,
                "viscous.laplacian": coefficients.laplacian,
                "viscous.fit_order": coefficients.fit_order,
            }
        arrays |= {
            "trapped.labels": self.trapped.labels,
            "trapped.low": self.trapped.low,
            "trapped.amount": self.trapped.amount,
            "trapped.gauge": self.trapped.gauge,
        }
        values = {
            "trapped_cell": self.trapped.cell,
            "time": self.time,
            "steps": self.steps,
            "time_solver": self.times.solver,
            "time_other": self.times.other,
            "unknowns": d.unknowns,
            "density_error": d.density_error,
            "unfitted_fraction": d.unfitted_fraction,
            "pocket_period": d.pocket_period,
            "divergence_relaxation": self.model.numerics.divergence_relaxation,
            "liquid_height": self.model.liquid_height,
        }
        return arrays, values

    def restore(self, arrays: dict, values: dict) -> None:
        """Put a :meth:`state` back: the clock, counters, diagnostics, viscous operators, trapped gas and the
        divergence relaxation and liquid height resolved at the start of the run."""
        self.time, self.steps = values["time"], values["steps"]
        numerics = replace(self.model.numerics, divergence_relaxation=values["divergence_relaxation"])
        self.model = replace(self.model, numerics=numerics, liquid_height=values["liquid_height"])
        self.times = StepTimes(values["time_solver"], values["time_other"])
        self.diagnostics = StepDiagnostics(
            **{name: arrays[f"diagnostics.{name}"] for name in DIAGNOSTIC_ARRAYS},
            unknowns=values["unknowns"],
            density_error=values["density_error"],
            unfitted_fraction=values["unfitted_fraction"],
            pocket_period=values["pocket_period"],
        )
        self.trapped = TrappedGas.none()
        if "trapped.labels" in arrays:  # Older checkpoints: the closed voids close anew at p_atm
            self.trapped = TrappedGas(
                arrays["trapped.labels"],
                arrays["trapped.low"],
                values["trapped_cell"],
                arrays["trapped.amount"],
                arrays["trapped.gauge"],
            )
        self.viscous_operators = None
        if "viscous.offsets" in arrays:
            neighbours = NeighbourList(arrays["viscous.offsets"], arrays["viscous.indices"], self.radius)
            coefficients = TaylorCoefficients(
                arrays["viscous.gradient"], arrays["viscous.laplacian"], arrays["viscous.fit_order"]
            )
            self.viscous_operators = neighbours, coefficients

    def time_step_bounds(self) -> dict[str, float]:
        """integration.time_step_bounds for the particles' current velocities and the last step's air pockets."""
        p = self.particles
        return integration.time_step_bounds(
            self.model, p.velocity, p.kind == Kind.FLUID, self.diagnostics.pocket_period
        )

    def stable_time_step(self) -> float:
        """The least of :meth:`time_step_bounds`."""
        return min(self.time_step_bounds().values())

    def step(self, dt: float) -> None:
        """Advance the particles by ``dt``: the stages of the module docstring, each timed as solve or other."""
        started = time.perf_counter()
        if self.steps % self.model.numerics.reorder_interval == 0:
            self._reorder()
        prediction = self._predict(dt)
        around = self._surroundings(prediction)
        flow = prediction.velocity.copy()  # Walls and dummies: v_wall + (g - a_wall) dt
        integration.add_scaled(flow, ~prediction.fluid, dt, prediction.gravity)
        problem = pressure_system.build(self.model, self.particles, prediction, around, flow, dt)
        self.last_system = problem.system
        assembled = time.perf_counter()
        solution = solve(self.solver, problem.system.matrix, problem.right, problem.guess, problem.limits)
        solved = time.perf_counter()
        gauge, potential, raised = pressure_system.read_solution(
            problem, solution, self.particles.kind, self.particles.nearest_wall, self._pressure_floor()
        )
        self._correct(prediction, around, gauge, dt)
        self._move(prediction, around, potential, dt)
        self._finish(prediction, around, gauge, problem.system.particle_of_row, raised)
        self.steps += 1
        self.time += dt
        finished = time.perf_counter()
        self.times.solver += solved - assembled
        self.times.other += (assembled - started) + (finished - solved)

    # Stages ---------------------------------------------------------------------------------------

    def _walls_at(self, t: float):
        return self.walls.state(self.particles, t) if self.walls else None

    def _reorder(self) -> None:
        """Reorder the particles by cell (memory locality); the cached viscous operators go with the old order."""
        p = self.particles
        order = cell_order(p.position, self.radius)
        p.reorder(order)
        d = self.diagnostics
        for name in DIAGNOSTIC_ARRAYS:  # The last step's flags follow their particles
            values = getattr(d, name)
            if len(values) == len(order):
                setattr(d, name, values[order])
        self.viscous_operators = None

    def remove(self, leaving: np.ndarray) -> None:
        """Take the particles ``leaving`` out of the run (fluid that left the domain): the last step's flags
        follow the rows kept, the cached viscous operators go."""
        kept = ~leaving
        self.particles.remove(leaving)
        d = self.diagnostics
        for name in DIAGNOSTIC_ARRAYS:
            values = getattr(d, name)
            if len(values) == len(kept):
                setattr(d, name, values[kept])
        self.viscous_operators = None

    def _predict(self, dt: float) -> Prediction:
        """Eqs. (3)-(4) with the viscous term of the last step's operators, and the moving walls placed where the
        step's geometry is (t + dt, or t + dt/2 with verlet) with their velocity at t + dt; their particles'
        gravity is the effective g - a_wall of the wall's frame."""
        p, model = self.particles, self.model
        fluid = p.kind == Kind.FLUID
        if self.viscous_operators is None:
            neighbours = find_neighbours(p.position, self.radius)
            fits = np.where(fluid, 2, 0).astype(np.int8)
            self.viscous_operators = (
                neighbours,
                taylor_coefficients(p.position, neighbours, model.spacing, max_order=fits),
            )
        viscous = vector_laplacian(self.viscous_operators[1], self.viscous_operators[0], p.velocity)
        nu = (model.per_fluid("viscosity") / model.per_fluid("density"))[p.fluid]
        start = p.position.copy()
        verlet = model.numerics.time_integration == "verlet"
        position, velocity = integration.predict(start, p.velocity, fluid, nu, viscous, model.gravity, dt, verlet)
        gravity = np.broadcast_to(model.gravity, p.position.shape).copy()
        walls = self._walls_at(self.time + dt)
        if walls is not None:
            geometry = self._walls_at(self.time + 0.5 * dt) if verlet else walls
            position[walls.rows] = geometry.position
            velocity[walls.rows] = walls.velocity
            gravity[walls.rows] -= walls.acceleration
            p.normal[walls.rows] = geometry.normal
        return Prediction(fluid, start, position, velocity, gravity, walls)

    def _surroundings(self, prediction: Prediction) -> Surroundings:
        """Neighbours, free surface, phases, held voids and wet walls at r*; the Taylor coefficients there (Eqs.
        14-17: first order on the free surface, dry wall particles left out, the positive Laplacian where the
        second-order one has negative weights), the pair weights of Eqs. (18)-(19) and rho* of Eq. (6), whose
        pairs with a wall or dummy particle are measured at the start-of-step positions (the predictor's
        gravity shift towards a wall is the dummies' to impose)."""
        p, model, positions = self.particles, self.model, prediction.position
        fluid = prediction.fluid
        neighbours = find_neighbours(positions, self.radius)
        surface = detect_free_surface(positions, neighbours, p.kind, p.normal, model.spacing)
        gamma, compressible = model.per_fluid("gamma"), model.per_fluid("compressible").astype(bool)
        air_anywhere = self.has_air and self._anywhere(bool(np.any(compressible[p.fluid] & fluid)))
        phases = air.phases(
            positions, neighbours, p, compressible, gamma, model.atmospheric_pressure, model.spacing, air_anywhere
        )
        fluid_neighbours = neighbours.count_flagged(fluid)
        held = np.zeros(len(p), bool)
        pocket_period = math.inf
        trapped, void_pressure = TrappedGas.none(), None
        if air_anywhere:
            last = self.diagnostics.surface
            at_atmosphere = last if len(last) == len(p) else np.zeros(len(p), bool)
            space = self._open_space(positions)
            held, filled = air.closed_voids(
                surface, phases.interface, phases.air, fluid_neighbours, space, at_atmosphere
            )
            surface = surface & ~filled
            pocket_period = self._pocket_period(neighbours, phases, space.vented)
            if model.numerics.trapped_gas:
                trapped, void_pressure = trapped_gas(
                    space,
                    surface & ~held & fluid,
                    phases.air,
                    model.spacing,
                    self.trapped,
                    float(gamma[compressible][0]),
                    model.atmospheric_pressure,
                )
        wet = boundary.wet_particles(positions, neighbours, p.kind, surface, p.nearest_wall, prediction.gravity)
        include = neighbours.pair_flags(wet)
        near_surface = surface | (neighbours.count_flagged(surface) > 0)
        fits = np.where(fluid, np.where(surface, 1, 2), 0).astype(np.int8)
        coefficients = taylor_coefficients(positions, neighbours, model.spacing, include, max_order=fits, positive=True)
        density = p.mass * weight_sums(positions, neighbours, phases.air, start=prediction.start, solid=~fluid)
        weights = pair_weights(neighbours, phases.pair_density, phases.layer)
        return Surroundings(
            neighbours,
            surface,
            near_surface,
            wet,
            include,
            held,
            phases,
            fluid_neighbours,
            coefficients,
            weights,
            density,
            pocket_period,
            trapped,
            void_pressure,
        )

    def _initial_pocket_period(self) -> float:
        """air.pocket_period of the particles as they are (before the first step)."""
        p, model = self.particles, self.model
        neighbours = find_neighbours(p.position, self.radius)
        gamma, compressible = model.per_fluid("gamma"), model.per_fluid("compressible").astype(bool)
        phases = air.phases(
            p.position, neighbours, p, compressible, gamma, model.atmospheric_pressure, model.spacing, self.has_air
        )
        return self._pocket_period(neighbours, phases, self._open_space(p.position).vented)

    def _pocket_period(self, neighbours: NeighbourList, phases: air.Phases, vented: np.ndarray) -> float:
        """air.pocket_period of the particles' pressure p^n, against the model's liquid column."""
        p, model = self.particles, self.model
        liquid = ~model.per_fluid("compressible").astype(bool)
        gamma_p = model.per_fluid("gamma")[p.fluid] * p.pressure
        density = float(model.per_fluid("density")[liquid].min()) if liquid.any() else 0.0
        column = model.liquid_height if density > 0 else 0.0
        graph = self._whole_pockets(air.pocket_graph(neighbours, phases, vented, gamma_p))
        return air.pocket_period(graph, model.spacing, density, column)

    def _anywhere(self, flag: bool) -> bool:
        """``flag`` of these particles, or of any process's."""
        return flag

    def _open_space(self, positions: np.ndarray) -> air.Space:
        """air.open_space of the particles at ``positions``."""
        return air.open_space(positions, self.model.spacing)

    def _whole_pockets(self, graph: air.PocketGraph) -> air.PocketGraph:
        """The air's pocket graph over all processes (one process: ``graph``)."""
        return graph

    def _largest_fluid_speed(self, velocity: np.ndarray, fluid: np.ndarray) -> float:
        """The largest speed of the ``fluid`` rows (the shifting's U; a decomposed stepper takes it over all ranks)."""
        return integration.largest_speed(velocity, fluid)

    def _pressure_floor(self) -> np.ndarray:
        """Per particle, the least gauge pressure kept after the solve: for a liquid's particles, and for the walls
        (beside the least cavitating liquid), its vapour pressure, where water cavitates instead of holding more
        tension; with ``clamp_negative_pressure`` zero (with air: the air at absolute zero); -inf elsewhere."""
        p, model = self.particles, self.model
        atmospheric = model.atmospheric_pressure
        liquid = ~model.per_fluid("compressible").astype(bool)
        vapour = model.per_fluid("vapour_pressure") - atmospheric
        fluid = p.kind == Kind.FLUID
        floor = np.full(len(p), -np.inf)
        floor[fluid] = np.where(liquid, vapour, -np.inf)[p.fluid[fluid]]
        if liquid.any():
            floor[p.kind == Kind.WALL] = vapour[liquid].min()
        if model.numerics.clamp_negative_pressure:
            np.maximum(floor, -atmospheric if self.has_air else 0.0, out=floor)
        return floor

    def _correct(self, prediction: Prediction, around: Surroundings, gauge: np.ndarray, dt: float) -> None:
        """Eq. (11) with the gradient of Eq. (18), then the collision model and the band viscosity, into the
        particles' velocities."""
        p, numerics, neighbours = self.particles, self.model.numerics, around.neighbours
        fluid = prediction.fluid
        velocity = prediction.velocity
        integration.add_scaled(
            velocity, fluid, -dt, two_phase_gradient(around.coefficients, neighbours, gauge, around.weights)
        )
        positions = prediction.position
        if numerics.collision_distance > 0:
            velocity += collide(
                positions,
                velocity,
                p.reference_density,
                fluid,
                neighbours.offsets,
                neighbours.indices,
                numerics.collision_distance * self.model.spacing,
                numerics.collision_restitution,
            )
        nu = self.model.surface_viscosity
        if nu > 0:
            band = BandParticles(positions, velocity, p.fluid, p.kind, p.normal, around.near_surface)
            pairs = (neighbours.offsets, neighbours.indices)
            velocity += surface_viscosity(band, pairs, self.radius, self.model.spacing, dt * nu)  # dv of the step
        p.velocity[:] = velocity

    def _move(self, prediction: Prediction, around: Surroundings, potential, dt: float) -> None:
        """Eq. (12), the split source's position correction dr = -dt^2 grad(q)/rho, particle shifting and the wall
        clearance, into the particles' positions."""
        p, numerics, neighbours = self.particles, self.model.numerics, around.neighbours
        fluid = prediction.fluid
        verlet = numerics.time_integration == "verlet"
        integration.advance(p.position, prediction.start, prediction.position, p.velocity, fluid, dt, verlet)
        walls = prediction.walls
        if walls is not None and verlet:
            p.position[walls.rows] = walls.position
            p.normal[walls.rows] = walls.normal
        if potential is not None:
            correction = two_phase_gradient(around.coefficients, neighbours, potential, around.weights)
            integration.add_scaled(p.position, fluid, -dt * dt, correction)
        if numerics.shifting > 0:
            speed = self._largest_fluid_speed(p.velocity, fluid)
            scales = ShiftScales(speed, self.model.spacing, self.radius, numerics.shifting, dt)
            pairs = (neighbours.offsets, neighbours.indices)
            p.position += shifting(p.position, fluid, around.near_surface, pairs, scales, numerics.surface_shifting)
        boundary.keep_off_walls(
            p.position,
            p.velocity,
            p.kind,
            p.normal,
            p.velocity,
            neighbours.offsets,
            neighbours.indices,
            boundary.WALL_CLEARANCE * self.model.spacing,
            boundary.WALL_PATCH * self.model.spacing,
            boundary.WALL_GAP * self.model.spacing,
        )

    def _finish(
        self,
        prediction: Prediction,
        around: Surroundings,
        gauge: np.ndarray,
        particle_of_row: np.ndarray,
        raised: np.ndarray,
    ) -> None:
        """The particles' new pressure and density (air: its state on the adiabat, its rho* of Eq. 10 setting only
        its mass), the viscous operators for the next step and the step's diagnostics; ``particle_of_row``: the
        particle of each PPE unknown, ``raised``: the particles whose pressure the solve's floor raised."""
        p, phases = self.particles, around.phases
        fluid = prediction.fluid
        p.pressure = gauge + self.model.atmospheric_pressure
        p.density = around.density
        if phases.air.any():
            gamma = self.model.per_fluid("gamma")
            p.density[phases.air] = air.air_density(p, phases.air, gamma, self.model.atmospheric_pressure)
        self.viscous_operators = around.neighbours, around.coefficients
        self.trapped = around.trapped
        counted = self._counted_rows()
        interior = fluid & ~around.surface & counted
        water = interior & ~phases.air
        error, waters, unfitted, fluids, unknowns, cavitating = self._totals(
            np.array(
                [
                    np.sum(np.abs(around.density[water] / p.reference_density[water] - 1.0)),
                    np.sum(water),
                    np.sum(interior & (around.coefficients.fit_order < 2)),
                    np.sum(fluid & counted),
                    np.sum(counted[particle_of_row]),
                    np.sum(raised & fluid & counted & ~phases.air),
                ],
                dtype=float,
            )
        )
        self.diagnostics = StepDiagnostics(
            surface=around.surface,
            wet=around.wet,
            unknowns=int(unknowns),
            fluid_neighbours=np.where(fluid, around.fluid_neighbours, 0),
            density_error=float(error / waters) if waters else 0.0,
            unfitted_fraction=float(unfitted / max(1.0, fluids)),
            pocket_period=around.pocket_period,
            trapped_gauge=around.trapped.gauge_range(),
            cavitating=int(cavitating),
        )

    def _counted_rows(self) -> np.ndarray:
        """The rows whose particles the step's diagnostics count (a decomposed stepper: the rank's own)."""
        return np.ones(len(self.particles), bool)

    def _totals(self, values: np.ndarray) -> np.ndarray:
        """Sums of the counted rows' ``values`` over the run (a decomposed stepper: over all ranks)."""
        return values
