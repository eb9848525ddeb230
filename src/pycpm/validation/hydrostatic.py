"""Hydrostatics: water at rest in a tank (built-in cases ``hydrostatic`` and, in 3D, ``hydrostatic-3d`` and the
mesh tanks ``hydrostatic-cylinder`` and ``hydrostatic-chamfered``).

Checks: the pressure along the vertical line through the bottom probe (the tank's centre) grows at rho g
(fitted slope within 1 %) and is rho g (H - z) there (RMS within 2 % of rho g H);
the bottom pressure is rho g H within 2 %, H = 0.2 m the filled depth (the top
particle layer, where the PPE imposes atmospheric pressure); the water stays still
(max speed below 0.01 sqrt(g H) after 0.2 s); no pressure oscillation at the bottom
probe (standard deviation over the second half of the run below 1 % of rho g H).
"""

import time
from pathlib import Path

import numpy as np

from pycpm.io.probe_file import read_probes
from pycpm.case import load_case
from pycpm.particles import Kind
from pycpm.simulation import Simulation
from pycpm.validation.report import Check, Validation
from pycpm.validation.plotting import figure

RESOLUTIONS = {"coarse": ["particle_spacing=0.01", "end_time=0.5"], "full": ["particle_spacing=0.005", "end_time=1.0"]}
DEPTH = 0.2


def run(resolution: str, out: Path) -> Validation:
    return run_case("hydrostatic", RESOLUTIONS[resolution], resolution, out)


def run_case(name: str, overrides: list[str], resolution: str, out: Path) -> Validation:
    """The checks above on the built-in case ``name`` (2D or 3D) with ``overrides``."""
    case = load_case(name, overrides).case
    rho_g = case.fluids["water"].density * -case.gravity[-1]
    started = time.perf_counter()
    simulation = Simulation(case, out)
    speeds = []

    def record(sim):
        fluid = sim.particles.kind == Kind.FLUID
        speeds.append((sim.time, float(np.linalg.norm(sim.particles.velocity[fluid], axis=1).max())))

    summary = simulation.run(progress=False, on_step=record)
    probes = read_probes(out)
    p = simulation.particles
    axis = np.asarray(next(q.position for q in case.probes if q.name == "P_bottom"))[:-1]  # The vertical centre line
    horizontal = np.linalg.norm(p.position[:, :-1] - axis, axis=1)
    column = (p.kind == Kind.FLUID) & (horizontal <= case.particle_spacing)
    height, gauge = p.position[column, -1], p.pressure[column] - case.atmospheric_pressure
    slope = np.polyfit(height, gauge, 1)[0]
    rms = np.sqrt(np.mean((gauge - rho_g * (DEPTH - height)) ** 2)) / (rho_g * DEPTH)
    late = probes["time"] >= 0.5 * case.end_time
    bottom = probes["P_bottom"][late]
    speeds = np.array(speeds)
    settled = speeds[speeds[:, 0] >= 0.2, 1].max()
    limit = 0.01 * np.sqrt(-case.gravity[-1] * DEPTH)
    checks = [
        Check("pressure slope / (rho g) - 1", -slope / rho_g - 1.0, 0.01, "", "rho g"),
        Check("RMS of p - rho g (H - z) on the centre line / (rho g H)", rms, 0.02, "", "rho g (H - z)"),
        Check("bottom pressure / (rho g H) - 1", bottom.mean() / (rho_g * DEPTH) - 1.0, 0.02, "", "rho g H"),
        Check("max speed after 0.2 s / (0.01 sqrt(gH))", settled / limit, 1.0, "", "0"),
        Check("bottom pressure std / (rho g H)", bottom.std() / (rho_g * DEPTH), 0.01, "", "0"),
    ]
    path = figure(
        out / f"{name}.png",
        f"Hydrostatic tank ({case.dimensions}D)",
        [
            (
                "time [s]",
                "bottom gauge pressure [Pa]",
                [
                    (probes["time"], probes["P_bottom"], "pycpm"),
                    (probes["time"], np.full(len(probes["time"]), rho_g * DEPTH), "rho g H"),
                ],
            ),
            (
                "gauge pressure [Pa]",
                "y [m]",
                [
                    (gauge, height, "pycpm"),
                    (rho_g * (DEPTH - np.array([0, DEPTH])), np.array([0, DEPTH]), "rho g (H - y)"),
                ],
            ),
        ],
    )
    notes = [f"{summary.particles['fluid']} fluid particles, L0 = {case.particle_spacing} m, status {summary.status}"]
    return Validation(name, resolution, checks, path, time.perf_counter() - started, notes)
