"""Free sloshing period against linear theory (built-in case ``sloshing-release``).

The tank of length L = 0.4 m, depth h = 0.2 m, is released from rest with a linearly
tilted surface (amplitude 0.02 h); the first mode has omega^2 = g k tanh(k h),
k = pi / L. The period is measured at the gauge near the left wall from the upward
zero crossings of the elevation about its mean, over at least three periods.
"""

import time
from pathlib import Path

import numpy as np

from pycpm.io.probe_file import read_probes
from pycpm.case import load_case
from pycpm.simulation import Simulation
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation

RESOLUTIONS = {"coarse": ["particle_spacing=0.01"], "full": ["particle_spacing=0.005"]}
LENGTH, DEPTH, GRAVITY = 0.4, 0.2, 9.81


def theory_period(length: float = LENGTH, depth: float = DEPTH) -> float:
    """First-mode period of a tank of ``length`` filled to ``depth``: omega^2 = g k tanh(k h), k = pi / L."""
    k = np.pi / length
    return float(2 * np.pi / np.sqrt(GRAVITY * k * np.tanh(k * depth)))


def mean_crossings(signal):
    """The samples after which ``signal`` crosses its mean (sign changes of signal - mean), and signal - mean."""
    centred = signal - signal.mean()
    return np.flatnonzero(np.sign(centred[:-1]) * np.sign(centred[1:]) < 0), centred


def measured_period(time_s, elevation):
    """Period from the zero crossings, up and down (linearly interpolated), of elevation - mean.

    Returns the period, twice the mean spacing of the crossings, and the number of
    periods it was measured over.
    """
    crossing, signal = mean_crossings(elevation)
    times = time_s[crossing] - signal[crossing] * (time_s[crossing + 1] - time_s[crossing]) / (
        signal[crossing + 1] - signal[crossing]
    )
    if len(times) < 3:
        return float("nan"), 0.0
    half_periods = len(times) - 1
    return float(2.0 * (times[-1] - times[0]) / half_periods), 0.5 * half_periods


def run(resolution: str, out: Path) -> Validation:
    case = load_case("sloshing-release", RESOLUTIONS[resolution]).case
    started = time.perf_counter()
    summary = Simulation(case, out).run(progress=False)
    probes = read_probes(out)
    t, elevation = probes["time"], probes["gauge_left"]
    period, cycles = measured_period(t, elevation)
    expected = theory_period()
    checks = [
        Check(
            f"period / theory - 1 over {cycles:g} periods",
            period / expected - 1.0,
            0.03,
            "",
            f"linear theory {expected:.4f} s",
        ),
        Check("periods measured >= 3", 0.0 if cycles >= 3 else 1.0, 0.0, "", ""),
    ]
    notes = [
        f"{summary.particles['fluid']} fluid particles, L0 = {case.particle_spacing} m, measured period "
        f"{period:.4f} s, status {summary.status} {summary.reason}"
    ]
    path = figure(
        out / "sloshing.png",
        "Free sloshing, first mode",
        [("t [s]", "elevation at x = 0.005 m [m]", [(t, elevation, "pycpm")])],
    )
    return Validation("sloshing", resolution, checks, path, time.perf_counter() - started, notes)
