"""Two-layer hydrostatics: air over water at rest in a closed tank (built-in case ``air-water-hydrostatic``), and
the same tank open at the top.

With no free surface the air rows of the PPE (Eq. 21) alone set the pressure level.
Checks (issue: water and compressible air in one PPE): the air pressure is uniform
within 1 Pa + rho_air g H_air over the air particles; the water pressure is the air
pressure plus rho_w g depth (fitted slope in the water column and the bottom probe
within 2 %); the interface stays flat within 0.5 L0; nothing moves (max speed of any
particle below 0.01 sqrt(g h) over the whole run). Open at the top, the air's top layer
vents to p_atm (:func:`pycpm.physics.air.open_space`): the run completes, every air particle
within rho_air g H_air of p_atm and within 1 % of that of its own hydrostatic line below the top
layer, and no particle faster than 1e-3 m/s over the run.
"""

import time
from pathlib import Path

import numpy as np

from pycpm.io.probe_file import read_probes
from pycpm.case import load_case
from pycpm.particles import Kind
from pycpm.simulation import Simulation
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation

RESOLUTIONS = {"coarse": ["particle_spacing=0.01", "end_time=0.5"], "full": ["particle_spacing=0.005", "end_time=1.0"]}
INTERFACE = 0.2  # Top of the water region [m]; the air region fills the tank above it
TOP = 0.3  # Tank lid [m]


def interface_heights(position: np.ndarray, water: np.ndarray, spacing: float) -> np.ndarray:
    """Per lattice column (width L0), the height of the highest water particle."""
    columns = np.floor(position[water, 0] / spacing + 0.5).astype(int)
    heights = np.full(columns.max() + 1, -np.inf)
    np.maximum.at(heights, columns, position[water, 1])
    return heights[np.isfinite(heights)]


def _largest_speeds(simulation: Simulation) -> tuple[list, object]:
    """A list that the returned per-step callback fills with the largest fluid speed of each step."""
    speeds = []

    def record(sim):
        fluid = sim.particles.kind == Kind.FLUID
        speeds.append(float(np.linalg.norm(sim.particles.velocity[fluid], axis=1).max()))

    return speeds, record


def open_top(resolution: str, out: Path) -> dict:
    """The tank open at the top: whether the run completed, the largest speed over it [m/s], and at the end the
    air's lowest and highest gauge pressure and its largest departure from its own hydrostatic line
    p_atm + rho_a g (y_top - y) below its top layer [Pa]."""
    case = load_case("air-water-hydrostatic", RESOLUTIONS[resolution] + ['walls.tank.open=["top"]']).case
    simulation = Simulation(case, out)
    speeds, record = _largest_speeds(simulation)
    summary = simulation.run(progress=False, on_step=record)
    p = simulation.particles
    air = (p.kind == Kind.FLUID) & (p.fluid == p.fluid_names.index("air"))
    gauge = p.pressure[air] - case.atmospheric_pressure
    height = p.position[air, -1]
    hydrostatic = case.fluids["air"].density * -case.gravity[-1] * (height.max() - height)
    return {
        "completed": summary.simulated_time / case.end_time - 1.0,
        "speed": max(speeds),
        "low": float(gauge.min()),
        "high": float(gauge.max()),
        "departure": float(np.abs(gauge - hydrostatic).max()),
    }


def run(resolution: str, out: Path) -> Validation:
    case = load_case("air-water-hydrostatic", RESOLUTIONS[resolution]).case
    g = -case.gravity[-1]
    rho_w, rho_a = case.fluids["water"].density, case.fluids["air"].density
    spacing = case.particle_spacing
    started = time.perf_counter()
    simulation = Simulation(case, out)
    p = simulation.particles
    water0 = (p.kind == Kind.FLUID) & (p.fluid == p.fluid_names.index("water"))
    initial_interface = interface_heights(p.position, water0, spacing).mean()
    speeds, record = _largest_speeds(simulation)
    summary = simulation.run(progress=False, on_step=record)
    probes = read_probes(out)
    fluid = p.kind == Kind.FLUID
    water = fluid & (p.fluid == p.fluid_names.index("water"))
    air = fluid & ~water
    air_spread = np.ptp(p.pressure[air])
    air_limit = 1.0 + rho_a * g * (TOP - INTERFACE)
    column = water & (np.abs(p.position[:, 0] - 0.2) <= spacing)
    slope = np.polyfit(p.position[column, 1], p.pressure[column], 1)[0]
    late = probes["time"] >= 0.5 * case.end_time
    depth = initial_interface + 0.5 * spacing  # Midway between the last water and the first air layer
    bottom = (probes["P_bottom"][late] + case.atmospheric_pressure - probes["P_air_low"][late]).mean()
    heights = interface_heights(p.position, water, spacing)
    height = np.abs(heights - initial_interface).max()
    limit = 0.01 * np.sqrt(g * INTERFACE)
    checks = [
        Check("air pressure spread / (1 Pa + rho_a g H_a)", air_spread / air_limit, 1.0, "", "uniform"),
        Check("water pressure slope / (rho_w g) - 1", -slope / (rho_w * g) - 1.0, 0.02, "", "rho_w g"),
        Check("(bottom - air pressure) / (rho_w g h) - 1", bottom / (rho_w * g * depth) - 1.0, 0.02, "", "rho_w g h"),
        Check("interface displacement / L0", height / spacing, 0.5, "", "flat"),
        Check("max speed / (0.01 sqrt(g h))", max(speeds) / limit, 1.0, "", "0"),
    ]
    opened = open_top(resolution, out / "open-top")
    head = rho_a * g * (TOP - INTERFACE)
    checks += [
        Check("open top: simulated time / end time - 1", opened["completed"], 1e-9, "", "completed"),
        Check(
            "open top: air's largest departure from p_atm / (rho_a g H_a)",
            max(-opened["low"], opened["high"]) / head,
            1.0,
            "",
            "its weight: 1 - L0 / H_a",
        ),
        Check(
            "open top: air's departure from p_atm + rho_a g (y_top - y) / (rho_a g H_a)",
            opened["departure"] / head,
            0.01,
            "",
            "0",
        ),
        Check("open top: max speed / 1e-3 m/s", opened["speed"] / 1e-3, 1.0, "", "0"),
    ]
    path = figure(
        out / "air-water-hydrostatic.png",
        "Air over water at rest in a closed tank",
        [
            (
                "time [s]",
                "absolute air pressure - p_atm [Pa]",
                [
                    (probes["time"], probes["P_air_top"] - case.atmospheric_pressure, "P_air_top"),
                    (probes["time"], probes["P_air_low"] - case.atmospheric_pressure, "P_air_low"),
                ],
            ),
            (
                "gauge pressure [Pa]",
                "y [m]",
                [
                    (p.pressure[column] - case.atmospheric_pressure, p.position[column, 1], "pycpm"),
                    (rho_w * g * (depth - np.array([0, depth])), np.array([0, depth]), "rho_w g (h - y)"),
                ],
            ),
        ],
    )
    notes = [
        f"{water.sum()} water and {air.sum()} air particles, L0 = {spacing} m, status {summary.status}",
        f"air pressure {p.pressure[air].min() - case.atmospheric_pressure:.3f} to "
        f"{p.pressure[air].max() - case.atmospheric_pressure:.3f} Pa above p_atm at the end; "
        f"largest speed {max(speeds):.2e} m/s",
        f"open at the top: air {opened['low']:.3f} to {opened['high']:.3f} Pa above p_atm at the end "
        f"(rho_a g H_a = {head:.3f} Pa), within {opened['departure']:.1e} Pa of its hydrostatic line; "
        f"largest speed {opened['speed']:.2e} m/s",
    ]
    return Validation("air-water-hydrostatic", resolution, checks, path, time.perf_counter() - started, notes)
