"""Swirling sloshing under roll and pitch (built-in case ``sloshing-3d``, seed §5.2).

The seed's measured angles and pressures (Figs. 14, 16) are lost, so this validation
shows what can be checked without them: that a swirling wave develops. From the wave
gauges near the four corners it forms the two antisymmetric parts of the surface,
a = (right - left) along x and b = (far - near) along y, each scaled by its RMS, and
follows the angle of a + i b: a standing wave swings it back and forth across a line,
a swirling wave turns it round and round. The check counts the longest run of
revolutions in one direction, a run ending where the angle falls back by more than a
quarter turn, and asks the path of (a, b) over that run to be round (a and b more than
45 degrees out of phase), not a diagonal standing wave. Reported besides: the peak
pressures at P1 and P2 and their times, the particle count and the seconds per step.

Not in CI (210 s even at the coarse resolution; CI already takes 13-18 minutes). Measured at the
coarse resolution (L0 = 0.02 m, 6 s, 3000 steps, 210 s wall, 2026-12-15) with the case's antiphase
roll and pitch: 4.73 revolutions counter-clockwise (t = 1.00 to 5.77 s), 0.96-0.99 a second,
roundness 0.58: PASS; demodulated at the forcing frequency period by period b lags a by 56, 109, 143
and 148 degrees (docs/theory.md: the near-resonant roll mode's lag drifts). P2's peak, 2505 Pa at t
= 4.590 s, is a spike of two 5 ms samples (-496 Pa the next); outside 4.5-4.7 s P2 peaks at 1472 Pa
at t = 5.246 s. Again with the AMG set up and cycled in parallel (2026-12-17, 214 s): 4.83
revolutions (t = 1.00 to 5.98 s), roundness 0.67, P1 and P2 peaks 1153 and 1285 Pa. At L0 = 0.0148 m
(23,760 particles, 6300 fluid, dt = 1 ms, 6000 steps, 858 s on both cores, 0.143 s a step, solver
0.057 s): 4.85 revolutions counter-clockwise (t = 1.00 to 5.96 s; 0.99, 0.98, 0.93, 0.85 a second),
roundness 0.78, P1 and P2 peaks 1329 and 1473 Pa. With the earlier excitation (pitch a quarter
period ahead of roll) the swirl fell short: 3.58 revolutions with roundness 0.36 at L0 = 0.02 m, and
at the seed's L0 = 0.008 m (99,348 particles, 2.7 hours on both cores) -1.05 revolutions from 1 to 2
s, then +0.93, +0.94, +0.72 a second and -1.12 from 5 to 6 s (2.63 revolutions counter-clockwise
from t = 1.97 to 4.92 s, roundness 0.62; P1 and P2 peaked at 1.61 and 1.42 kPa at t = 5.19 s; 42,432
fluid, 9806 s wall, 0.82 s a step, solver 0.34 s). With the antiphase excitation at L0 = 0.008 m (the
full resolution, 2026-12-17, 12,000 steps, 7391 s on both cores, the first 50 minutes shared with
one-thread measurements; 0.616 s a step, solver 0.183 s): PASS, 3.76 revolutions counter-clockwise
(t = 1.00 to 4.59 s; 0.99, 0.98, 0.95, 0.78 and 0.89 a second from t = 1 s), roundness 0.53; after
t = 4.7 s the angle falls back by more than a quarter turn once before 5.2 s and turns on to 4.83
revolutions at 5.96 s; P1 and P2 peak at 1428 and 1589 Pa at t = 5.185 and 5.180 s.
"""

import time
from pathlib import Path

import numpy as np

from pycpm.io.probe_file import read_probes
from pycpm.case import load_case
from pycpm.simulation import Simulation
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation

#: Coarse: L0 = 0.02 m with dt = 2 ms (Courant number below 0.1 at 1 m/s); full: the
#: seed's L0 = 0.008 m and dt = 0.5 ms (the case itself). Both to the case's 6 s.
RESOLUTIONS = {"coarse": ["particle_spacing=0.02", "time_step.fixed=0.002"], "full": []}
SWIRL_FROM = 1.0  # [s], the end of the excitation's ramp
REQUIRED_TURNS = 3.0
#: A path of (a, b) at least this round: a and b more than 45 degrees out of phase
#: (tan 22.5 deg), not a standing wave along a diagonal with a little ellipticity.
REQUIRED_ROUNDNESS = 0.41
CORNERS = ("corner_00", "corner_10", "corner_11", "corner_01")


def antisymmetric_parts(probes: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """a and b, the x- and y-antisymmetric parts of the surface at the corner gauges, each over its RMS."""
    e00, e10, e11, e01 = (probes[name] - np.nanmean(probes[name]) for name in CORNERS)
    a, b = (e10 + e11) - (e00 + e01), (e01 + e11) - (e00 + e10)
    return a / np.sqrt(np.nanmean(a**2)), b / np.sqrt(np.nanmean(b**2))


def swirl_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unwrapped angle [rad] of a + i b."""
    return np.unwrap(np.arctan2(b, a))


def roundness(a: np.ndarray, b: np.ndarray) -> float:
    """Minor over major axis of the path of (a, b): 1 for a quarter-period lag between them, 0 for a standing wave."""
    eigenvalues = np.linalg.eigvalsh(np.cov(np.vstack([a, b])))
    return float(np.sqrt(max(eigenvalues[0], 0.0) / eigenvalues[1]))


def turns_in_one_direction(angle: np.ndarray) -> tuple[float, int, slice]:
    """(revolutions, direction, samples) of the longest run of the angle turning one way.

    Direction +1 is counter-clockwise seen from above (from the x gauges' side towards
    the y gauges' side). A run ends where the angle falls back more than a quarter turn
    from its furthest value.
    """
    best = (0.0, 1, slice(0, 0))
    for direction in (1, -1):
        signed = direction * angle
        start, furthest, first, last = signed[0], signed[0], 0, 0
        for k, value in enumerate(signed[1:], start=1):
            if value > furthest:
                furthest, last = value, k
            if furthest - value > 0.5 * np.pi:
                start = furthest = value
                first = last = k
            turns = (furthest - start) / (2 * np.pi)
            if turns > best[0]:
                best = (float(turns), direction, slice(first, last + 1))
    return best


def run(resolution: str, out: Path) -> Validation:
    case = load_case("sloshing-3d", RESOLUTIONS[resolution]).case
    started = time.perf_counter()
    summary = Simulation(case, out).run(progress=False)
    probes = read_probes(out)
    t = probes["time"]
    window = t >= SWIRL_FROM
    a, b = antisymmetric_parts({name: probes[name][window] for name in CORNERS})
    angle = swirl_angle(a, b)
    turns, direction, swirling = turns_in_one_direction(angle)
    round_ = roundness(a[swirling], b[swirling])
    checks = [
        Check(
            f"swirl: {turns:.2f} revolutions of the corner-gauge phase in one direction >= {REQUIRED_TURNS:g}",
            0.0 if turns >= REQUIRED_TURNS else 1.0,
            0.0,
            "",
            "the issue: at least three periods",
        ),
        Check(
            f"swirl: roundness of the (a, b) path over those revolutions {round_:.2f} >= {REQUIRED_ROUNDNESS}",
            0.0 if round_ >= REQUIRED_ROUNDNESS else 1.0,
            0.0,
            "",
            "a and b over 45 degrees out of phase",
        ),
        Check(
            "run completed",
            0.0 if summary.status == "completed" else 1.0,
            0.0,
            "",
            f"status {summary.status} {summary.reason}",
        ),
    ]
    notes = [
        f"{sum(summary.particles.values())} particles ({summary.particles['fluid']} fluid), "
        f"L0 = {case.particle_spacing} m, {summary.steps} steps, "
        f"{summary.wall_time_s / max(summary.steps, 1):.3f} s per step "
        f"(solver {summary.time_solver_s / max(summary.steps, 1):.3f} s)",
        f"swirl: {turns:.2f} revolutions {'counter-clockwise' if direction > 0 else 'clockwise'} seen from above, "
        f"t = {t[window][swirling][0]:.2f} to {t[window][swirling][-1]:.2f} s",
    ]
    for name in ("P1", "P2"):
        k = int(np.nanargmax(probes[name]))
        notes.append(f"{name}: peak {probes[name][k]:.0f} Pa at t = {t[k]:.3f} s")
    path = figure(
        out / "sloshing-3d.png",
        f"Swirling sloshing, L0 = {case.particle_spacing} m",
        [
            ("t [s]", "corner elevation [m]", [(t, probes[name], name) for name in CORNERS]),
            ("t [s]", "swirl angle / 2 pi", [(t[window], angle / (2 * np.pi), "angle of a + i b")]),
            ("t [s]", "gauge pressure [Pa]", [(t, probes["P1"], "P1"), (t, probes["P2"], "P2")]),
        ],
    )
    return Validation("sloshing-3d", resolution, checks, path, time.perf_counter() - started, notes)
