"""The air spring: water in a U-tube oscillating on the air pocket of its closed leg (built-in cases ``u-tube-air``
and ``u-tube-air-open``, the second narrower, with air over its open leg as well).

Mass-spring model for a tube of uniform width b (issue: water and compressible air in one
PPE): a displacement x of the water up the closed leg lifts the column's centre of mass
(restoring force 2 rho_w g b x per unit depth) and compresses the pocket by b x
(gamma p0 b x / H_a), so omega^2 = b (2 rho_w g + gamma p0 / H_a) / M, with p0 and H_a the
pocket's equilibrium pressure and height and M the water's kinetic mass per unit depth for unit
speed of the pocket's surface. The textbook column takes M = rho_w b L_w, L_w the water along the
tube's centreline (legs from the channel's mid-height to their levels, plus the channel between
the legs' centrelines); the model checked takes M of the water at rest in potential flow
(:func:`pycpm.validation.air_pocket.potential_mass`, the same two-tanks-and-a-channel problem,
still-water levels), which is 9.8 % (``u-tube-air``) and 7.1 % (``u-tube-air-open``) below the
column's: the flow cuts the bends' inner corners. The pocket starts 5 kPa over atmospheric; its
equilibrium follows from p0 - p_atm = 2 rho_w g x and the adiabat. Air over the open leg vents at
its top (:func:`pycpm.physics.air.open_space`) and adds only its weight, rho_a g H, to the balance
(1 Pa). Checks: the period of the pocket pressure (zero crossings about its mean) within 3 % of the
model's at full resolution (6 % coarse), its mean over whole periods within 0.2 % of the
equilibrium (absolute), and the run reaches its end time.
"""

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import trapezoid
from scipy.optimize import brentq

from pycpm.io.probe_file import read_probes
from pycpm.case import load_case
from pycpm.simulation import Simulation
from pycpm.validation.air_pocket import Container, potential_mass
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation
from pycpm.validation.sloshing import mean_crossings, measured_period

#: Spacing per case and resolution [m]: about 10 (coarse) and 20 or more (full) particles across a leg.
SPACINGS = {"u-tube-air": {"coarse": 0.01, "full": 0.005}, "u-tube-air-open": {"coarse": 0.005, "full": 0.0025}}
#: The period's tolerance against the potential-flow model per resolution: the period converges from above at
#: about first order in L0 / width (docs/theory.md, water and compressible air).
PERIOD_TOLERANCE = {"coarse": 0.06, "full": 0.03}


@dataclass(frozen=True)
class UTube:
    """A U-tube of uniform width [m]: still-water level of both legs, top of the closed leg, the legs' width
    (the channel's height), and the gap between the legs (the channel's length under the inner block)."""

    level: float
    lid: float
    width: float
    gap: float

    def container(self) -> Container:
        """The same water as the two tanks joined by a channel of :func:`potential_mass`."""
        return Container(self.level, self.width, self.gap, self.width, self.width, self.lid)


TUBES = {"u-tube-air": UTube(0.3, 0.5, 0.1, 0.3), "u-tube-air-open": UTube(0.25, 0.45, 0.06, 0.24)}
#: Cells of the potential-flow solve [m] (M changes by 0.04 % from 2.5 to 1.25 mm cells)
POTENTIAL_CELL = 0.0025


def spring_frequency(
    initial_pressure: float, atmospheric: float, rho: float, g: float, gamma: float, tube: UTube = TUBES["u-tube-air"]
) -> dict:
    """The model's angular frequency (``omega``: potential-flow mass; ``omega_column``: the centreline column's)
    and equilibrium for a pocket starting at ``initial_pressure`` (absolute)."""
    height0 = tube.lid - tube.level

    def imbalance(x):  # Pocket pressure minus the head of the 2x level difference, at displacement x down
        return initial_pressure * (height0 / (height0 + x)) ** gamma - atmospheric - 2 * rho * g * x

    x = brentq(imbalance, 0.0, height0)
    pressure = atmospheric + 2 * rho * g * x
    height = height0 + x
    length = 2 * (tube.level - 0.5 * tube.width) + tube.gap + tube.width
    stiffness = tube.width * (2 * rho * g + gamma * pressure / height)
    mass = potential_mass(tube.container(), rho, POTENTIAL_CELL)
    return {
        "omega": np.sqrt(stiffness / mass),
        "omega_column": np.sqrt(stiffness / (rho * tube.width * length)),
        "mass": mass,
        "displacement": x,
        "pressure": pressure,
        "height": height,
        "length": length,
    }


def whole_period_mean(time_s: np.ndarray, signal: np.ndarray) -> float:
    """Mean of ``signal`` between its first and last crossing of its mean that are a whole number of periods
    apart (the mean over all samples where it crosses fewer than three times)."""
    crossing, _ = mean_crossings(signal)
    if len(crossing) < 3:
        return float(signal.mean())
    last = crossing[(len(crossing) - 1) // 2 * 2]
    span = slice(crossing[0] + 1, last + 1)
    return float(trapezoid(signal[span], time_s[span]) / (time_s[span][-1] - time_s[span][0]))


def run(resolution: str, out: Path) -> Validation:
    """The built-in ``u-tube-air``."""
    return validate("u-tube-air", resolution, out)


def validate(name: str, resolution: str, out: Path) -> Validation:
    """Run the U-tube case ``name`` (of :data:`TUBES`) at ``resolution`` and check it against the model."""
    case = load_case(name, [f"particle_spacing={SPACINGS[name][resolution]}", "end_time=0.8"]).case
    air, water = case.fluids["air"], case.fluids["water"]
    g = -case.gravity[-1]
    initial = next(r.pressure for r in case.regions if r.fluid == "air" and r.pressure is not None)  # The pocket
    model = spring_frequency(initial, case.atmospheric_pressure, water.density, g, air.gamma, TUBES[name])
    started = time.perf_counter()
    summary = Simulation(case, out).run(progress=False)
    probes = read_probes(out)
    solved = probes["time"] > 0  # The row at t = 0 precedes the first solve: the lid's wall particles at p_atm
    period, cycles = measured_period(probes["time"][solved], probes["P_air"][solved])
    mean = whole_period_mean(probes["time"][solved], probes["P_air"][solved])
    expected = 2 * np.pi / model["omega"]
    checks = [
        Check(
            "pocket pressure period / model - 1",
            period / expected - 1.0,
            PERIOD_TOLERANCE[resolution],
            "",
            f"{expected:.4f} s",
        ),
        Check("mean pocket pressure / equilibrium - 1", mean / model["pressure"] - 1.0, 0.002, "", "absolute"),
        Check("simulated time / end time - 1", summary.simulated_time / case.end_time - 1.0, 1e-9, "", "completed"),
    ]
    path = figure(
        out / f"{name}.png",
        f"U-tube air spring ({name})",
        [
            (
                "time [s]",
                "pocket pressure - p_atm [Pa]",
                [
                    (probes["time"], probes["P_air"] - case.atmospheric_pressure, "pycpm P_air"),
                    (
                        probes["time"],
                        model["pressure"]
                        - case.atmospheric_pressure
                        + (initial - model["pressure"]) * np.cos(model["omega"] * probes["time"]),
                        "mass-spring model",
                    ),
                ],
            ),
            ("time [s]", "right-leg level [m]", [(probes["time"], probes["level_right"], "pycpm")]),
        ],
    )
    notes = [
        f"{summary.particles['fluid']} fluid particles, L0 = {case.particle_spacing} m, status {summary.status}"
        + (f" ({summary.reason})" if summary.reason else ""),
        f"model: potential-flow mass {model['mass']:.2f} kg/m "
        f"(the column's {water.density * TUBES[name].width * model['length']:.1f}, "
        f"L_w = {model['length']:.3f} m, period {2 * np.pi / model['omega_column']:.4f} s), equilibrium pocket "
        f"{model['pressure'] - case.atmospheric_pressure:.0f} Pa over p_atm, H_a = {model['height']:.4f} m, "
        f"period {expected:.4f} s; measured {period:.4f} s over {cycles:.1f} periods; mean pocket pressure "
        f"{mean - case.atmospheric_pressure:.0f} Pa over p_atm; {summary.vented_air_particles} air particles vented",
    ]
    return Validation(name, resolution, checks, path, time.perf_counter() - started, notes)
