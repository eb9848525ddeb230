"""Piston wave maker against linear theory (built-in case ``wave-flume``), at two periods.

Linear piston theory (Biesel 1951; Dean & Dalrymple, Water Wave Mechanics, §6.3):
H / S = 2 (cosh 2kh - 1) / (sinh 2kh + 2kh), S = 2A the stroke, k from
omega^2 = g k tanh(kh). Measured at the gauge 3 m from the paddle over whole waves
(between upward zero crossings of the elevation about its mean) inside a window that
opens one period after the wave the paddle made at the end of its ramp (travelling at
the group velocity) reached the gauge and closes one period before the wave reflected
at the far wall returns: the mean crest-to-trough height within 10 % of H, the period
within 2 % of the paddle's.
"""

import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from pycpm.io.probe_file import read_probes
from pycpm.case import load_case
from pycpm.simulation import Simulation
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation

#: (period [s], paddle amplitude [m]); steepness H/L = 0.015 and 0.017.
WAVES = ((1.0, 0.008), (0.8, 0.005))
RESOLUTIONS = {"coarse": ["particle_spacing=0.02"], "full": ["particle_spacing=0.01"]}
GRAVITY, DEPTH, GAUGE, FAR_WALL = 9.81, 0.3, 3.0, 8.0


def wavenumber(omega: float, depth: float = DEPTH) -> float:
    """k of the linear dispersion relation omega^2 = g k tanh(k h)."""
    return brentq(lambda k: GRAVITY * k * np.tanh(k * depth) - omega**2, 1e-9, 10 * omega**2 / GRAVITY + 10)


def biesel_height(stroke: float, omega: float, depth: float = DEPTH) -> float:
    """Wave height H of a piston of stroke S in depth h (linear theory)."""
    kh2 = 2 * wavenumber(omega, depth) * depth
    return stroke * 2 * (np.cosh(kh2) - 1) / (np.sinh(kh2) + kh2)


def group_velocity(omega: float, depth: float = DEPTH) -> float:
    k = wavenumber(omega, depth)
    return omega / k / 2 * (1 + 2 * k * depth / np.sinh(2 * k * depth))


def whole_waves(t, elevation):
    """Heights (max - min) and periods of the waves between successive upward zero crossings of elevation - mean."""
    signal = elevation - elevation.mean()
    up = np.flatnonzero((signal[:-1] < 0) & (signal[1:] >= 0))
    crossing = t[up] - signal[up] * (t[up + 1] - t[up]) / (signal[up + 1] - signal[up])
    heights = [signal[a : b + 1].max() - signal[a : b + 1].min() for a, b in zip(up[:-1], up[1:])]
    return np.array(heights), np.diff(crossing)


def run(resolution: str, out: Path) -> Validation:
    started = time.perf_counter()
    checks, notes, panels = [], [], []
    for period, amplitude in WAVES:
        omega = 2 * np.pi / period
        overrides = RESOLUTIONS[resolution] + [f"motions.piston.omega={omega}", f"motions.piston.amplitude={amplitude}"]
        case = load_case("wave-flume", overrides).case
        folder = Path(out) / f"T{period:g}"
        summary = Simulation(case, folder).run(progress=False)
        probes = read_probes(folder)
        t, elevation = probes["time"], probes["gauge_3m"]
        speed = group_velocity(omega)
        opens = GAUGE / speed + case.motions["piston"].ramp + period
        closes = min(case.end_time, (2 * FAR_WALL - GAUGE) / speed - period)
        window = (t >= opens) & (t <= closes)
        heights, periods = whole_waves(t[window], elevation[window])
        expected = biesel_height(2 * amplitude, omega)
        height = float(heights.mean()) if len(heights) else float("nan")
        measured_period = float(periods.mean()) if len(periods) else float("nan")
        checks += [
            Check(f"T = {period:g} s: wave height / Biesel - 1", height / expected - 1, 0.10, "", f"{expected:.4f} m"),
            Check(f"T = {period:g} s: wave period / paddle - 1", measured_period / period - 1, 0.02, "", f"{period} s"),
            Check(f"T = {period:g} s: whole waves measured >= 2", 0.0 if len(heights) >= 2 else 1.0, 0.0),
        ]
        notes.append(
            f"T = {period:g} s, stroke {2 * amplitude} m: {len(heights)} waves in [{opens:.1f}, {closes:.1f}] s, "
            f"H = {height:.4f} m (Biesel {expected:.4f} m), period {measured_period:.4f} s; "
            f"{summary.particles['fluid']} fluid particles, {summary.steps} steps, {summary.wall_time_s:.0f} s, "
            f"status {summary.status} {summary.reason}"
        )
        level = np.nanmean(elevation[window]) if window.any() else DEPTH
        panels.append(
            (
                "t [s]",
                f"elevation at x = {GAUGE} m [m], T = {period:g} s",
                [
                    (t, elevation, "pycpm"),
                    (t[window], np.full(window.sum(), level + expected / 2), "Biesel crest"),
                    (t[window], np.full(window.sum(), level - expected / 2), "Biesel trough"),
                ],
            )
        )
    path = figure(Path(out) / "wave-flume.png", "Piston wave maker against linear theory", panels)
    return Validation("wave-flume", resolution, checks, path, time.perf_counter() - started, notes)
