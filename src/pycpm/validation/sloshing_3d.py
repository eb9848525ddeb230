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

Not in CI: its coarse run alone takes minutes (validation/README.md). What it gives at
L0 = 0.02, 0.0148 and 0.008 m, and why the roll and pitch are in antiphase: docs/limitations.md,
roll-and-pitch swirl.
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
    return run_case("sloshing-3d", resolution, out)


def run_case(name: str, resolution: str, out: Path) -> Validation:
    """The checks and notes above on the built-in case ``name`` (``sloshing-3d``'s probes and excitation)."""
    case = load_case(name, RESOLUTIONS[resolution]).case
    started = time.perf_counter()
    summary = Simulation(case, out).run(progress=False)
    probes = read_probes(out)
    t = probes["time"]
    window = t >= SWIRL_FROM
    a, b = antisymmetric_parts({corner: probes[corner][window] for corner in CORNERS})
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
    for sensor in ("P1", "P2"):
        k = int(np.nanargmax(probes[sensor]))
        notes.append(f"{sensor}: peak {probes[sensor][k]:.0f} Pa at t = {t[k]:.3f} s")
    path = figure(
        out / f"{name}.png",
        f"Swirling sloshing ({name}), L0 = {case.particle_spacing} m",
        [
            ("t [s]", "corner elevation [m]", [(t, probes[corner], corner) for corner in CORNERS]),
            ("t [s]", "swirl angle / 2 pi", [(t[window], angle / (2 * np.pi), "angle of a + i b")]),
            ("t [s]", "gauge pressure [Pa]", [(t, probes["P1"], "P1"), (t, probes["P2"], "P2")]),
        ],
    )
    return Validation(name, resolution, checks, path, time.perf_counter() - started, notes)
