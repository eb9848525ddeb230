"""Dam break against Martin & Moyce (1952), n^2 = 2 (built-in case ``dam-break``).

Surge front Z = x / a against T = t sqrt(2 g / a) for 0.5 <= T <= 3, after the one
constant time shift |s| <= 0.3 that minimises the largest relative error (as in
published validations: the experiment's gate release delays its clock); residual
column height H = h / (2 a) against tau = t sqrt(g / a) for tau <= 3 (no shift); the
far-wall sensor's first impact (T <= 4) as the case's probe reports it (``P_far_wall``: in 2D
the mean over an 8 mm face and the last 1 ms, sampled every probe interval): its peak, and the
number of its maxima standing out by a quarter of the peak or more (scipy's prominence) within
0.02 s of the arrival, at most two. The per-step face value (probes_raw.csv) is plotted and its
count of such maxima noted. The check applies from 40 particles across (the issue's
resolution); at 20 the toe is one or two particles thick at the sensor and the count is
reported only.
Data: pycpm/validation/data/.
"""

import time
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.signal import find_peaks

from pycpm.io.probe_file import read_probes
from pycpm.case import load_case
from pycpm.simulation import Simulation
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation

WIDTH = 0.1  # a [m], the column width of the built-in case
GRAVITY = 9.81
#: Run to T = 8 (the case's end: impact, run-up, overturning, return); "full" is the issue's
#: resolution (40 across the column).
RESOLUTIONS = {"coarse": ["particle_spacing=0.005"], "full": ["particle_spacing=0.0025"]}
STABLE_UNTIL = 8.0
#: (front, column height); the issue asks 4 % of the front at 40 across.
TOLERANCE = {"coarse": (0.10, 0.10), "full": (0.04, 0.05)}
MAX_SHIFT = 0.3
#: The impact: from the first reading above ARRIVAL of the peak, for IMPACT_WINDOW seconds, a
#: maximum counts when it stands out by PROMINENCE of the peak; at most MAXIMA of them.
ARRIVAL, IMPACT_WINDOW, PROMINENCE, MAXIMA = 0.1, 0.02, 0.25, 2


def reference(name: str) -> np.ndarray:
    text = (resources.files("pycpm.validation") / "data" / name).read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line and not line.startswith("#")][1:]
    return np.array([[float(v) for v in row.split(",")] for row in rows])


def front_error(T, Z, data, max_shift=MAX_SHIFT):
    """(shift, largest relative error) over 0.5 <= T <= 3 with the best constant shift."""
    chosen = data[(data[:, 0] >= 0.5) & (data[:, 0] <= 3.0) & (data[:, 0] <= T.max())]
    best = (0.0, np.inf)
    for shift in np.linspace(-max_shift, max_shift, 81):
        error = np.max(np.abs(np.interp(chosen[:, 0] - shift, T, Z) / chosen[:, 1] - 1.0))
        if error < best[1]:
            best = (float(shift), float(error))
    return best


def impact_peak(time_s, pressure):
    """Peak value, its time, and the maxima standing out by PROMINENCE of it within IMPACT_WINDOW of the arrival."""
    k = int(np.argmax(pressure))
    arrival = time_s[np.argmax(pressure > ARRIVAL * pressure[k])]
    near = (time_s >= arrival) & (time_s <= arrival + IMPACT_WINDOW)
    signal = np.concatenate([[0.0], pressure[near], [0.0]])  # Ends at zero: a maximum at an edge counts
    maxima, _ = find_peaks(signal, prominence=PROMINENCE * pressure[k])
    return float(pressure[k]), float(time_s[k]), len(maxima)


def run(resolution: str, out: Path) -> Validation:
    return run_case(
        "dam-break", RESOLUTIONS[resolution], resolution, out, TOLERANCE[resolution], STABLE_UNTIL, resolution == "full"
    )


class Measured(NamedTuple):
    """The figures the validation checks, of a run folder of the dam break (2D or 3D), and the series it plots."""

    shift: float  # The front's time shift (T)
    front: float  # Its largest relative error after the shift, 0.5 <= T <= 3
    height: float  # The column height's largest relative error, tau <= 3
    peak: float  # The far-wall sensor's first impact (T <= 4) [Pa], its time [s] and its maxima
    peak_time: float
    maxima: int
    step_peak: float  # The same of the per-step face value (probes_raw.csv)
    step_maxima: int
    impacts: int  # Steps to T = 4
    series: dict  # T, Z, tau, H, t, sensor, steps, readings


def measure(out: Path) -> Measured:
    """The validation's figures of the run in ``out`` (its probes front, column_height, P_far_wall)."""
    probes = read_probes(out)
    every_step = read_probes(out, raw=True)  # The pressure probes' reading at every step (probes_raw.csv)
    t = probes["time"]
    T, tau = t * np.sqrt(2 * GRAVITY / WIDTH), t * np.sqrt(GRAVITY / WIDTH)
    Z, H = probes["front"] / WIDTH, probes["column_height"] / (2 * WIDTH)
    shift, front = front_error(T, Z, reference("martin_moyce_1952_front.csv"))
    height_data = reference("martin_moyce_1952_height.csv")
    heights = height_data[(height_data[:, 0] <= 3.0) & (height_data[:, 0] <= tau.max())]
    height = float(np.max(np.abs(np.interp(heights[:, 0], tau, H) / heights[:, 1] - 1.0)))
    steps, readings = every_step["time"][1:], every_step["P_far_wall"][1:]  # After each step (row 0: t = 0)
    first_impact = T <= 4.0  # The surge reaches the far wall near T = 3
    peak, peak_time, maxima = impact_peak(t[first_impact], probes["P_far_wall"][first_impact])
    step_impact = steps * np.sqrt(2 * GRAVITY / WIDTH) <= 4.0
    step_peak, _, step_maxima = impact_peak(steps[step_impact], readings[step_impact])
    series = {"T": T, "Z": Z, "tau": tau, "H": H, "t": t, "sensor": probes["P_far_wall"]}
    series |= {"steps": steps, "readings": readings}
    impacts = int(np.count_nonzero(step_impact))
    return Measured(shift, front, height, peak, peak_time, maxima, step_peak, step_maxima, impacts, series)


def run_case(name, overrides, resolution, out, tolerances, stable_until, impact_check=False) -> Validation:
    """The checks above on the built-in case ``name`` (2D or 3D: its probes front, column_height, P_far_wall),
    ``tolerances`` those of the front and the column height;
    the impact's cleanliness is a check with ``impact_check``, a note otherwise."""
    case = load_case(name, overrides).case
    started = time.perf_counter()
    summary = Simulation(case, out).run(progress=False)
    m = measure(out)
    shift, front, height, peak, peak_time, maxima = m.shift, m.front, m.height, m.peak, m.peak_time, m.maxima
    front_data = reference("martin_moyce_1952_front.csv")
    height_data = reference("martin_moyce_1952_height.csv")
    T, Z, tau, H, t = (m.series[key] for key in ("T", "Z", "tau", "H", "t"))
    steps, readings = m.series["steps"], m.series["readings"]
    checks = [
        Check(
            f"front: max |Z/Z_data - 1|, 0.5 <= T <= 3, shift {shift:+.3f}",
            front,
            tolerances[0],
            "",
            "Martin & Moyce (1952) Table 2",
        ),
        Check(
            "column height: max |H/H_data - 1|, tau <= 3", height, tolerances[1], "", "Martin & Moyce (1952) Table 6"
        ),
        Check(
            f"run reached T = {stable_until:g} (no NaN, no particle out, no dt collapse)",
            0.0
            if summary.status == "completed" and summary.simulated_time * np.sqrt(2 * GRAVITY / WIDTH) >= stable_until
            else 1.0,
            0.0,
            "",
            "status " + summary.status,
        ),
    ]
    if impact_check:
        checks.append(
            Check(
                f"far-wall sensor: maxima standing out by {PROMINENCE:g} of the peak within {IMPACT_WINDOW:g} s",
                maxima,
                MAXIMA,
                "",
                f"the issue: at most {MAXIMA}",
            )
        )
    notes = [
        f"{summary.particles['fluid']} fluid particles ({round(WIDTH / case.particle_spacing)} across the column), "
        f"L0 = {case.particle_spacing} m, {summary.steps} steps, {summary.removed_particles} fluid particles left "
        f"an open top, status {summary.status} {summary.reason}",
        f"far-wall sensor peak {peak:.0f} Pa at t = {peak_time:.4f} s "
        f"(T = {peak_time * np.sqrt(2 * GRAVITY / WIDTH):.2f}), "
        f"{maxima} maxima standing out by {PROMINENCE:g} of it within {IMPACT_WINDOW:g} s of the arrival; "
        f"read every step before the window ({m.impacts} steps to T = 4): peak {m.step_peak:.0f} Pa, "
        f"{m.step_maxima} such maxima",
    ]
    path = figure(
        out / f"{name.replace('-', '_')}.png",
        f"{case.description}, L0 = {case.particle_spacing} m",
        [
            (
                "T = t sqrt(2g/a)",
                "Z = x_front / a",
                [
                    (T + shift, Z, f"pycpm (shifted {shift:+.2f})"),
                    (front_data[:, 0], front_data[:, 1], "Martin & Moyce 1952"),
                ],
            ),
            (
                "tau = t sqrt(g/a)",
                "H = h / 2a",
                [(tau, H, "pycpm"), (height_data[:, 0], height_data[:, 1], "Martin & Moyce 1952")],
            ),
            (
                "t [s]",
                "far-wall gauge pressure [Pa]",
                [(steps, readings, "pycpm, P_far_wall, every step"), (t, m.series["sensor"], "pycpm, P_far_wall")],
            ),
        ],
    )
    return Validation(name, resolution, checks, path, time.perf_counter() - started, notes)
