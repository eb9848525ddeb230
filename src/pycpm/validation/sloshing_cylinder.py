"""Free sloshing in a vertical cylinder from a triangle mesh against linear theory (built-in case
``sloshing-cylinder``).

The first antisymmetric mode of a cylinder of radius R with water of depth h rings at
omega^2 = g k tanh(k h), k = 1.8412 / R (the first zero of J1'). The case moves the tank for one
period of that mode and holds it; the period is that of the damped sinusoid fitted to the wall
pressure P_x (:func:`pycpm.validation.sloshing_modes_3d.fitted_period`) from the stop over two
periods. R is the mesh's (64 sides: its inscribed radius is 0.12 % smaller), h the height of the top
particle layer.
"""

import time
from pathlib import Path

import numpy as np

from pycpm.case import load_case
from pycpm.io.probe_file import read_probes
from pycpm.particles import Kind
from pycpm.simulation import Simulation
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation
from pycpm.validation.sloshing_modes_3d import GRAVITY, fitted_period

RESOLUTIONS = {"coarse": ["particle_spacing=0.02"], "full": ["particle_spacing=0.01"]}
TOLERANCE = 0.03
RADIUS = 0.1
#: k R of the first antisymmetric mode: the first zero of the Bessel function J1's derivative.
FIRST_ZERO = 1.8412


def mode_period(radius: float, depth: float) -> float:
    k = FIRST_ZERO / radius
    return float(2 * np.pi / np.sqrt(GRAVITY * k * np.tanh(k * depth)))


def run(resolution: str, out: Path) -> Validation:
    case = load_case("sloshing-cylinder", RESOLUTIONS[resolution]).case
    started = time.perf_counter()
    simulation = Simulation(case, out)
    initial = simulation.particles
    depth = float(initial.position[initial.kind == Kind.FLUID, 2].max())
    stop = case.motions["shake"].stop
    summary = simulation.run(progress=False)
    probes = read_probes(out)
    t = probes["time"]
    expected = mode_period(RADIUS, depth)
    free = (t >= stop) & (t <= stop + 2 * expected)
    period = fitted_period(t[free], probes["P_x"][free], expected)
    checks = [
        Check(
            f"first-mode period / theory - 1 at P_x, {stop:g} <= t <= {stop + 2 * expected:.2f} s",
            period / expected - 1.0,
            TOLERANCE,
            "",
            f"{expected:.4f} s",
        ),
        Check("simulated time / end time - 1", summary.simulated_time / case.end_time - 1.0, 1e-9, "", "completed"),
    ]
    path = figure(
        out / "sloshing-cylinder.png",
        "Sloshing in a cylinder from a mesh",
        [
            ("time [s]", "P_x gauge pressure [Pa]", [(t, probes["P_x"], "pycpm")]),
            ("time [s]", "surface at x = 0.02 m [m]", [(t, probes["surface_x"], "pycpm")]),
        ],
    )
    notes = [
        f"{summary.particles['fluid']} fluid particles, L0 = {case.particle_spacing} m, depth {depth:.4f} m, "
        f"status {summary.status}; period {period:.4f} s against {expected:.4f} s"
    ]
    return Validation("sloshing-cylinder", resolution, checks, path, time.perf_counter() - started, notes)
