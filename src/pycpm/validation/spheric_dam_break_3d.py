"""SPHERIC Test 2: the MARIN 3D dam break against a box (built-in case ``spheric-dam-break-3d``) against the
experiment of Kleefsman et al. (2005), J. Comput. Phys. 206:363-393.

The record (``data/spheric_test2_kleefsman2005.csv``, 1 kHz, 0-7.39 s; provenance in ``data/README.md``)
holds the pressures P1-P8 on the box and the heights H1-H4, H1-H3 in the tank at x = 0.496, 0.992 and
1.488 m, H4 in the reservoir at 2.638 m (the published file's columns H1 and H3 are swapped: its "H1"
column is wetted first, at 0.22 s, nearest the reservoir). Checks at full resolution: the heights H2, H3 and
H4 within 15 % RMS of the measured ones over 0-6 s (RMS of the difference over the RMS of the measured
height), and the pressure at P1 (the front face, 0.021 m up) at the impact within 25 % of its measured
peak (the largest value over 0.3-0.7 s, both series as sampled, 1 ms). The coarse run (L0 = 0.05 m, to
0.6 s, sampled every 2 ms; in CI) checks the arrival, the first time H3 passes 0.02 m within 0.05 s of the
measured 0.218 s, and P1's impact peak within 25 %. H1, behind the box, and P2-P8 are drawn and reported, not checked.
"""

import time
from importlib import resources
from pathlib import Path

import numpy as np

from pycpm.case import load_case
from pycpm.io.probe_file import read_probes
from pycpm.simulation import Simulation
from pycpm.validation.plotting import figure
from pycpm.validation.report import Check, Validation

RESOLUTIONS = {
    "coarse": ["particle_spacing=0.05", "end_time=0.6", "output.probe_interval=0.002"],
    "full": ["particle_spacing=0.02", "end_time=6.0"],
}
HEIGHT_TOLERANCE = 0.15
PEAK_TOLERANCE = 0.25
IMPACT = (0.3, 0.7)  # The window of P1's first impact [s]
WET = 0.02  # A gauge is wetted when its height passes this [m]


def measured() -> dict[str, np.ndarray]:
    """The experiment's record by column: time, P1-P8 [Pa], H1-H4 [m] (labels by increasing x)."""
    path = resources.files("pycpm.validation") / "data" / "spheric_test2_kleefsman2005.csv"
    table = np.genfromtxt(str(path), delimiter=",", names=True)
    return {name: table[name] for name in table.dtype.names}


def relative_rms(t: np.ndarray, simulated: np.ndarray, t_data: np.ndarray, data: np.ndarray, end: float) -> float:
    """RMS of the simulated minus the measured series (the simulation interpolated to the data's times, up to
    ``end``; a dry gauge, no water in its column, reads 0) over the RMS of the measured one."""
    keep = t_data <= min(end, t[-1])
    difference = np.interp(t_data[keep], t, np.nan_to_num(simulated, nan=0.0)) - data[keep]
    return float(np.sqrt(np.mean(difference**2)) / np.sqrt(np.mean(data[keep] ** 2)))


def arrival(t: np.ndarray, height: np.ndarray) -> float:
    """The first time ``height`` passes WET (nan if never)."""
    wet = np.flatnonzero(height > WET)
    return float(t[wet[0]]) if wet.size else float("nan")


def impact_peak(t: np.ndarray, pressure: np.ndarray) -> float:
    window = (t >= IMPACT[0]) & (t <= IMPACT[1])
    return float(pressure[window].max())


def run(resolution: str, out: Path) -> Validation:
    case = load_case("spheric-dam-break-3d", RESOLUTIONS[resolution]).case
    started = time.perf_counter()
    summary = Simulation(case, out).run(progress=False)
    probes, data = read_probes(out), measured()
    t, td = probes["time"], data["time"]
    end = case.end_time
    peak, measured_peak = impact_peak(t, probes["P1"]), impact_peak(td, data["P1"])
    checks = [Check("simulated time / end time - 1", summary.simulated_time / end - 1.0, 1e-9, "", "completed")]
    if resolution == "full":
        for gauge in ("H2", "H3", "H4"):
            error = relative_rms(t, probes[gauge], td, data[gauge], end)
            checks.append(
                Check(f"{gauge}: RMS error over 0-{end:g} s / RMS measured", error, HEIGHT_TOLERANCE, "", "MARIN")
            )
    else:
        lag = arrival(t, probes["H3"]) - arrival(td, data["H3"])
        checks.append(Check("H3 arrival - measured [s]", lag, 0.05, "s", f"{arrival(td, data['H3']):.3f} s"))
    relative = peak / measured_peak - 1.0
    checks.append(Check("P1 impact peak / measured - 1", relative, PEAK_TOLERANCE, "", f"{measured_peak:.0f} Pa"))
    path = figure(
        out / "spheric-dam-break-3d.png",
        "SPHERIC Test 2 (Kleefsman et al. 2005)",
        [
            ("time [s]", f"{gauge} [m]", [(t, probes[gauge], "pycpm"), (td, data[gauge], "MARIN")])
            for gauge in ("H1", "H2", "H3", "H4")
        ]
        + [
            ("time [s]", f"{sensor} [Pa]", [(t, probes[sensor], "pycpm"), (td, data[sensor], "MARIN")])
            for sensor in ("P1", "P3", "P5", "P7")
        ],
        columns=4,
    )
    notes = [
        f"{summary.particles['fluid']} fluid of {sum(summary.particles.values())} particles, L0 = "
        f"{case.particle_spacing} m, {summary.steps} steps, status {summary.status}",
        f"P1 impact peak {peak:.0f} Pa against {measured_peak:.0f} Pa; "
        + ", ".join(f"{s} {impact_peak(t, probes[s]):.0f} / {impact_peak(td, data[s]):.0f}" for s in ("P2", "P3", "P4"))
        + " Pa (0.3-0.7 s)",
        "heights, RMS error / RMS measured: "
        + ", ".join(f"{g} {relative_rms(t, probes[g], td, data[g], end):.3f}" for g in ("H1", "H2", "H3", "H4")),
    ]
    return Validation("spheric-dam-break-3d", resolution, checks, path, time.perf_counter() - started, notes)
