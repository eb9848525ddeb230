"""Sloshing impact with an entrapped air pocket (seed §5.3, built-in case ``air-pocket``).

The pocket's natural frequency (Eq. 25, after Ramkema): the water under the pocket, of
effective mass M_w per unit width, on the spring of the compressed air,
f = sqrt(gamma p_a0 L_R / (H_a0 M_w)) / (2 pi). The upper bound of M_w is the water in the
connecting channel and the right tank (the lower frequency), the lower bound that less the
almost stagnant water in the right tank's bottom corner (here the right tank below the
channel roof, L_R x channel height). ``dominant_frequency`` finds the one peak of a probe
signal's spectrum. The run reports the peak air pressure and its time, the lowest air
pressure (the below-atmospheric phase) and the dominant frequency of P_A1 after the impact,
checked against the Eq. (25) bounds. ``potential_mass`` gives M_w of the water at rest in
potential flow, with what the channel's mouth draws from the left tank, which the bounds leave
out: 56.3 kg/m, 11 % over the upper bound's 50.6 kg/m, so Eq. (25) gives 5.41 Hz for this geometry.

Not in CI (validation/README.md): its ringing is not yet within the bounds at either resolution
(docs/limitations.md, air-pocket impact).
"""

import time
from dataclasses import dataclass
from typing import NamedTuple
from pathlib import Path

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from pycpm.io.probe_file import read_probes
from pycpm.case import load_case
from pycpm.simulation import Simulation
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation

RINGING = 1.0  # Length of the window after the first impact [s]
RESOLUTIONS = {
    "coarse": ["particle_spacing=0.01", "time_step.fixed=0.001"],
    "full": ["particle_spacing=0.005", "time_step.fixed=0.0005"],
}


@dataclass(frozen=True)
class Container:
    """The dimensions of the ``air-pocket`` case (see its file) that Eq. (25) needs [m]."""

    depth: float = 0.18  # Initial water depth in both tanks
    left_length: float = 1.0
    channel_length: float = 0.28
    channel_height: float = 0.11
    right_length: float = 0.11  # L_R
    right_height: float = 0.42  # Lid above the floor

    @property
    def air_height(self) -> float:  # H_a0
        return self.right_height - self.depth


def pocket_frequency(mass: float, container: Container, pressure: float, gamma: float) -> float:
    """Eq. (25): f = sqrt(gamma p_a0 L_R / (H_a0 M_w)) / (2 pi) [Hz], ``mass`` per unit width [kg/m]."""
    return float(np.sqrt(gamma * pressure * container.right_length / (container.air_height * mass)) / (2 * np.pi))


def frequency_bounds(container: Container, rho: float, pressure: float, gamma: float) -> tuple[float, float]:
    """Lower and upper Eq. (25) frequencies, from the upper and lower bounds of the effective water mass."""
    upper_mass = rho * (container.channel_length * container.channel_height + container.right_length * container.depth)
    lower_mass = upper_mass - rho * container.right_length * container.channel_height
    lowest = pocket_frequency(upper_mass, container, pressure, gamma)
    return lowest, pocket_frequency(lower_mass, container, pressure, gamma)


def potential_mass(container: Container, rho: float, cell: float) -> float:
    """The effective water mass M_w of Eq. (24) of the container's water at rest in potential flow [kg/m].

    The kinetic energy of the flow that the pocket's surface drives at unit speed, with the
    left tank's free surface at phi = 0 and every wall impermeable, is M_w / 2 = rho/2 times
    the integral of phi over the pocket's surface. Solved by finite volumes on square cells of
    side ``cell`` (a divisor of every dimension). It is the mass Eq. (25) bounds, with the water
    the channel's mouth draws from the left tank; by Cauchy-Schwarz on each cross-section it is
    at least the lower-bound mass of ``frequency_bounds``.
    """
    c = container
    nx = round((c.left_length + c.channel_length + c.right_length) / cell)
    ny = round(c.depth / cell)
    x = (np.arange(nx) + 0.5) * cell
    y = (np.arange(ny) + 0.5) * cell
    left, right = x < c.left_length, x > c.left_length + c.channel_length
    water = left[:, None] | right[:, None] | (y < c.channel_height)[None, :]
    index = np.full((nx, ny), -1)
    index[water] = np.arange(np.count_nonzero(water))
    rows, columns = [], []
    for shift in ((1, 0), (0, 1)):  # Every face between two water cells, once
        a = index[: nx - shift[0], : ny - shift[1]]
        b = index[shift[0] :, shift[1] :]
        both = (a >= 0) & (b >= 0)
        rows.append(a[both])
        columns.append(b[both])
    i, j = np.concatenate(rows), np.concatenate(columns)
    n = np.count_nonzero(water)
    diagonal = np.bincount(i, minlength=n) + np.bincount(j, minlength=n) + 0.0
    top = index[:, -1]
    diagonal[top[left]] += 2.0  # phi = 0 on the free surface, half a cell above the centre
    laplacian = scipy.sparse.coo_matrix(
        (
            np.concatenate([-np.ones(len(i)), -np.ones(len(i)), diagonal]),
            (np.concatenate([i, j, np.arange(n)]), np.concatenate([j, i, np.arange(n)])),
        ),
        shape=(n, n),
    ).tocsc()
    flux = np.zeros(n)
    flux[top[right]] = cell  # d phi / dn = 1 out through the pocket's surface
    phi = scipy.sparse.linalg.spsolve(laplacian, flux)
    surface = phi[top[right]] + 0.5 * cell  # phi on the faces
    return float(rho * surface.sum() * cell)


def dominant_frequency(time_s: np.ndarray, signal: np.ndarray, above: float = 0.0) -> float:
    """The frequency of the largest local maximum above ``above`` [Hz] of the spectrum of ``signal``
    (uniformly sampled), less its mean and Hann-windowed, zero-padded eightfold and refined by a parabola
    through the peak bin and its neighbours; NaN without one."""
    dt = float(np.mean(np.diff(time_s)))
    values = (signal - signal.mean()) * np.hanning(len(signal))
    size = 8 * len(values)
    power = np.abs(np.fft.rfft(values, size)) ** 2
    frequencies = np.fft.rfftfreq(size, dt)
    inner = np.arange(1, len(power) - 1)
    local = (power[inner] > power[inner - 1]) & (power[inner] >= power[inner + 1])
    maxima = inner[local & (frequencies[inner] > above)]
    if len(maxima) == 0:
        return float("nan")
    peak = int(maxima[np.argmax(power[maxima])])
    a, b, c = np.log(power[peak - 1 : peak + 2] + 1e-300)
    return float((peak + 0.5 * (a - c) / (a - 2 * b + c)) / (size * dt))


def excitation(case) -> float:
    """The roll's frequency [Hz]."""
    return case.motions["roll"].omega / (2 * np.pi)


class Measured(NamedTuple):
    """The figures of an ``air-pocket`` run (:func:`measure`)."""

    frequency: float  # The pocket's dominant frequency over RINGING s after the first impact [Hz]
    first_impact: float  # When the pocket first reaches half its peak [s]
    peak: float  # The pocket's largest pressure over p_atm [Pa]
    peak_time: float
    time: np.ndarray  # The probe times and the pocket's pressure over p_atm (P_A1)
    pocket: np.ndarray
    probes: dict  # Every probe's series, by name


def measure(out: Path) -> Measured:
    """The figures of the ``air-pocket`` run in ``out``: the ringing after the first impact (the first time the pocket
    reaches half its peak), over RINGING seconds, above three times the excitation frequency (the sloshing that
    drives the pocket)."""
    case = load_case(out / "case.toml").case
    probes = read_probes(out)
    t, pocket = probes["time"], probes["P_A1"] - case.atmospheric_pressure
    peak = int(np.argmax(pocket))
    first = int(np.argmax(pocket >= 0.5 * pocket[peak]))
    after = (t >= t[first]) & (t <= t[first] + RINGING)
    frequency = dominant_frequency(t[after], pocket[after], 3 * excitation(case)) if after.sum() > 16 else float("nan")
    return Measured(frequency, float(t[first]), float(pocket[peak]), float(t[peak]), t, pocket, probes)


def run(resolution: str, out: Path) -> Validation:
    case = load_case("air-pocket", RESOLUTIONS[resolution]).case
    air = case.fluids["air"]
    rho, container = case.fluids["water"].density, Container()
    low, high = frequency_bounds(container, rho, case.atmospheric_pressure, air.gamma)
    potential = pocket_frequency(
        potential_mass(container, rho, 0.0025), container, case.atmospheric_pressure, air.gamma
    )
    started = time.perf_counter()
    summary = Simulation(case, out).run(progress=False)
    m = measure(out)
    frequency, t, pocket, probes = m.frequency, m.time, m.pocket, m.probes
    checks = [
        Check("simulated time / end time - 1", summary.simulated_time / case.end_time - 1.0, 1e-9, "", "completed"),
        Check(
            "pocket frequency after the impact, outside the Eq. (25) bounds [Hz]",
            max(low - frequency, frequency - high, 0.0) if np.isfinite(frequency) else np.inf,
            0.0,
            "Hz",
            f"{low:.3f}-{high:.3f} Hz",
        ),
    ]
    path = figure(
        out / "air-pocket.png",
        "Sloshing impact with an entrapped air pocket",
        [
            ("time [s]", "P_A1 - p_atm [Pa]", [(t, pocket, "pycpm")]),
            ("time [s]", "gauge pressure [Pa]", [(t, probes["P_W1"], "P_W1"), (t, probes["P_W3"], "P_W3")]),
        ],
    )
    notes = [
        f"{summary.particles['fluid']} fluid particles, L0 = {case.particle_spacing} m, status {summary.status}"
        + (f" ({summary.reason})" if summary.reason else ""),
        f"peak air pressure {m.peak:.0f} Pa over p_atm at t = {m.peak_time:.3f} s; first impact at "
        f"t = {m.first_impact:.3f} s; lowest {pocket.min():.0f} Pa at t = {t[int(np.argmin(pocket))]:.3f} s; "
        f"dominant frequency over {RINGING} s after the first impact {frequency:.3f} Hz (above "
        f"{3 * excitation(case):.2f} Hz); Eq. (25) bounds {low:.3f}-{high:.3f} Hz; Eq. (25) with the potential-flow "
        f"mass of the container at rest (potential_mass) {potential:.3f} Hz",
    ]
    return Validation("air-pocket", resolution, checks, path, time.perf_counter() - started, notes)
