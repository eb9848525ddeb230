"""Probes: what a pressure sensor, a wave gauge and a surge-front tracker read.

- ``pressure``: a weighted least-squares linear fit p(x) = a + b.(x - x_s) to the
  fluid and wet wall particles within r_e of the sensor point x_s, weights
  (1 - (r/r_e)^2)^2, read at the point (a); exact for a hydrostatic field, so a
  sensor on a wall reads the wall pressure rather than an average over the depth
  of the stencil. Where the fit is degenerate (fewer than dim + 1 particles, or all
  on a line) it is the weighted average. Gauge pressure p - p_atm unless the probe
  asks for ``absolute``; a sensor with no wet particle near reads atmospheric.
- ``elevation``: the height of the water standing at the gauge, as a wire gauge reads it:
  the fluid particles within 1.5 L0 (horizontally) of the gauge, taken upwards from the
  lowest, form the column until the first vertical gap wider than COLUMN_GAP (spray and
  a jet passing over the gauge lie beyond it and do not count); among the column's
  free-surface particles, those within L0 of the highest are averaged with weights
  (1 - (d / 1.5 L0)^2)^2 of their horizontal distance d, so that it moves continuously
  with the particles. Before the first step, or with no surface particle in the column,
  the top of the column; NaN where there is no fluid. For a lattice fill at rest it is
  the filled depth.
- A probe with ``wall`` moves with that wall: it is read in the wall's own frame
  (particle positions carried back by the inverse of the wall's motion), so a
  pressure sensor stays on the wall and a wave gauge measures along its wire, the
  line through its point parallel to the tank's vertical axis, heights in the
  tank's frame.
- ``front``: the largest x of a fluid particle that has at least dim + 1 fluid
  neighbours, so that a droplet thrown ahead of the surge does not count.
"""

import numpy as np

from pycpm.case.schema import Case
from pycpm.motion import MovingWalls
from pycpm.operators import influence_radius
from pycpm.particles import Kind, ParticleSet

#: Widest vertical gap, in units of L0, between the particles of the water column a wave gauge
#: reads: inside water the particles within 1.5 L0 of the gauge lie about L0 / 3 apart in height.
COLUMN_GAP = 2.0


class Probes:
    def __init__(self, case: Case, walls: MovingWalls):
        self.case = case
        self.walls = walls
        self.names = [probe.name for probe in case.probes]
        self.radius = influence_radius(case.particle_spacing)

    def read(
        self, particles: ParticleSet, t: float, wet: np.ndarray, fluid_neighbours: np.ndarray, surface: np.ndarray
    ) -> list[float]:
        """Probe values at time t, given the wet flags, fluid-neighbour counts and surface flags of the last step."""
        fluid = particles.kind == Kind.FLUID
        sensing = fluid | ((particles.kind == Kind.WALL) & wet)
        values = []
        frames = {}  # Particle positions in each moving wall's frame, carried back once per read
        for probe in self.case.probes:
            motion = self.walls.of(probe.wall)
            if motion is None:
                position = particles.position
            else:
                if probe.wall not in frames:
                    frames[probe.wall] = motion.to_wall_frame(particles.position, t)
                position = frames[probe.wall]
            if probe.type == "pressure":
                values.append(self._pressure(particles, position, sensing, np.asarray(probe.position), probe.absolute))
            elif probe.type == "elevation":
                values.append(self._elevation(position, fluid, surface, np.asarray(probe.position)))
            else:
                bulk = fluid & (fluid_neighbours >= particles.dimensions + 1)
                values.append(float(position[bulk, 0].max()) if bulk.any() else float("nan"))
        return values

    def _pressure(self, particles, position, sensing, point, absolute) -> float:
        distance = np.linalg.norm(position[sensing] - point, axis=1)
        near = distance < self.radius
        ambient = self.case.atmospheric_pressure
        if not near.any():
            return ambient if absolute else 0.0
        weight = (1.0 - (distance[near] / self.radius) ** 2) ** 2
        pressure = particles.pressure[sensing][near]
        offsets = (position[sensing][near] - point) / self.case.particle_spacing
        basis = np.hstack([np.ones((len(offsets), 1)), offsets])
        root = np.sqrt(weight)[:, None]
        fitted, _, rank, _ = np.linalg.lstsq(basis * root, pressure * root[:, 0], rcond=1e-8)
        value = fitted[0] if rank == basis.shape[1] else np.sum(weight * pressure) / np.sum(weight)
        return float(value) if absolute else float(value) - ambient

    def _elevation(self, position, fluid, surface, gauge) -> float:
        spacing = self.case.particle_spacing
        horizontal = np.linalg.norm(position[:, :-1] - gauge, axis=1)
        height = position[:, -1]
        near = fluid & (horizontal <= 1.5 * spacing)
        if not near.any():
            return float("nan")
        column = np.sort(height[near])
        gaps = np.flatnonzero(np.diff(column) > COLUMN_GAP * spacing)
        top = column[gaps[0]] if len(gaps) else column[-1]
        window = surface & near & (height <= top)
        if not window.any():
            return float(top)
        highest = window & (height >= height[window].max() - spacing)
        weight = (1.0 - (horizontal[highest] / (1.5 * spacing)) ** 2) ** 2 + 1e-12
        return float(np.sum(weight * height[highest]) / np.sum(weight))
