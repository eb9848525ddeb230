"""Dam break against the far-wall pressures of Lobovsky et al. (2014), H = 300 mm (case ``lobovsky-dam-break``).

Time t* = t sqrt(g/H), pressure p* = p / (rho g H), rho the case's 997 kg/m^3, no time shift (the
experiments' clock and AQUAgpusph's run both start with the column at rest). The sensors are the
case's wall sensors (faces of 6-8 mm along the far wall, 1 ms window), read from probes.csv; the
raw per-step values (probes_raw.csv) are drawn beside them.

Data (pycpm/validation/data/, provenance in README.md there): sensor 2 (15 mm) as the experiments'
2.5 / 50 / 97.5 % percentiles at each instant, sensors 1, 3, 4 (3, 30, 80 mm) as digitised curves.

Checks at ``full`` (the issue's, reported PASS or FAIL as measured; tolerances not tuned):

- sensor 2's first-impact peak within 10 % of the median's peak 1.87 (the percentile band there,
  1.73-1.98, lies inside these 10 %, so "in the band or within 10 %" is this check; whether it is in
  the band is a note);
- the time of that peak within 0.1 of the median's peak time 2.60;
- sensor 2's mean over 3.5 <= t* <= 5 within 15 % of the median's mean there;
- sensors 1, 3, 4: the first-impact peak within 25 % of the digitised curve's. "First impact" is
  t* <= FIRST_IMPACT_END = 4.5, before the wave reflected from the far wall returns (sensor 4's
  curve rises again from t* = 5.8 to its largest value 0.83 at t* = 5.99; its first-impact peak is
  the 0.58 of its quasi-static hump at t* = 3.5-3.7, the one compared);
- the run reached its end (t* = 7.15).

Drawn beside the data and noted, not checked: the 2D delta-SPH curves of De Courcy et al. (2024) at the
same heights in units of H, the level a 2D model reaches after the impact (docs/limitations.md).

``coarse`` (CI) runs H/30 to t* = 5 (past the first impact and the mean's window, not the reflected
wave's return) and asserts only what that resolution can show, named as
such: the run completes; the surge's arrival at sensor 1 (its first reading at p* = 0.2) within
0.2 in t* of the digitised curve's (no shift); each sensor's first-impact peak within a
factor of 2 of its data's (the order of magnitude); the full checks' figures are notes.
"""

import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pycpm.case import load_case  # noqa: E402
from pycpm.io.probe_file import read_probes  # noqa: E402
from pycpm.simulation import Simulation  # noqa: E402
from pycpm.validation.report import Check, Validation  # noqa: E402

CASE = "lobovsky-dam-break"
COLUMN_HEIGHT = 0.300  # H [m]
GRAVITY = 9.81
#: Sensors 1-4 on the far wall: their probe names in the case and heights [m].
SENSORS = {1: ("sensor_1", 0.003), 2: ("sensor_2", 0.015), 3: ("sensor_3", 0.030), 4: ("sensor_4", 0.080)}
#: full: H/80 (the case's L0 = 0.00375 m) to the case's end, t* = 7.15; coarse: H/30 to t* = 5.00 (0.875 s,
#: the end of the mean's window), short enough for the default suite (its timings: docs/cases.md).
RESOLUTIONS = {"coarse": ["particle_spacing=0.01", "end_time=0.875"], "full": []}
#: The first impact and the run-up that follows, before the reflected wave returns (t* ~ 5.8).
FIRST_IMPACT_END = 4.5
#: The window of sensor 2's quasi-static mean.
MEAN_WINDOW = (3.5, 5.0)
#: The zoomed panels of the figure.
ZOOM = (2.3, 3.2)
#: The issue's tolerances: sensor 2's peak (relative to the median's), its time (in t*), its mean
#: (relative), the other sensors' peaks (relative).
PEAK_TOLERANCE, PEAK_TIME_TOLERANCE, MEAN_TOLERANCE, OTHER_PEAK_TOLERANCE = 0.10, 0.1, 0.15, 0.25
#: Coarse: the arrival at sensor 1 (its first reading at ARRIVAL_LEVEL in p*, well above the curve's
#: 0.02 before the surge), in t*, and the peaks within a factor PEAK_FACTOR of the data's
#: (|log10(ratio)| <= log10(2)).
ARRIVAL_LEVEL, ARRIVAL_TOLERANCE, PEAK_FACTOR = 0.2, 0.2, 2.0
DATA = "lobovsky2014_h300_"
PEER_2D = "decourcy2024_2d_sensors.csv"


def _data_file(name: str) -> tuple[list[str], np.ndarray]:
    text = (resources.files("pycpm.validation") / "data" / name).read_text(encoding="utf-8")
    lines = [line for line in text.splitlines() if line and not line.startswith("#")]
    return lines[0].split(","), np.array([[float(v) for v in line.split(",")] for line in lines[1:]])


def percentiles(impact: bool = False) -> np.ndarray:
    """Sensor 2's percentile record, (n, 4): t*, p2.5, median, p97.5 (in p/(rho g H)); with ``impact`` the
    denser copy of 2.40 <= t* <= 3.00."""
    _, rows = _data_file(DATA + ("sensor2_percentiles_impact.csv" if impact else "sensor2_percentiles.csv"))
    return rows


def merged_percentiles() -> np.ndarray:
    """The full record with its impact window replaced by the denser copy, in time order."""
    full, dense = percentiles(), percentiles(impact=True)
    outside = (full[:, 0] < dense[0, 0]) | (full[:, 0] > dense[-1, 0])
    rows = np.concatenate([full[outside], dense])
    return rows[np.argsort(rows[:, 0], kind="stable")]


def digitised(sensor: int) -> np.ndarray:
    """PySPH's digitised curve of sensor 1, 3 or 4, (n, 2): t*, p* (source order, t* non-decreasing)."""
    names, rows = _data_file(DATA + "pressure_pysph.csv")
    chosen = rows[rows[:, names.index("sensor")] == sensor]
    if not len(chosen):
        raise KeyError(f"no digitised curve of sensor {sensor} (there are 1, 3 and 4)")
    return chosen[:, [names.index("t_sqrt_g_over_H"), names.index("p_over_rho_g_H")]]


def peer_2d(sensor: int) -> np.ndarray:
    """De Courcy et al. (2024)'s 2D delta-SPH curve of the sensor at Lobovsky's sensor's height in units of H,
    (n, 2): t*, p* (sorted in t*; data/README.md): the level a 2D model reaches, for comparison."""
    names, rows = _data_file(PEER_2D)
    chosen = rows[rows[:, names.index("sensor")] == sensor]
    chosen = chosen[np.argsort(chosen[:, 1], kind="stable")]
    return chosen[:, [names.index("t_sqrt_g_over_H"), names.index("p_over_rho_g_H")]]


@dataclass(frozen=True)
class Peak:
    value: float
    time: float


def first_impact_peak(t: np.ndarray, p: np.ndarray, end: float = FIRST_IMPACT_END) -> Peak:
    """The largest value of p for t <= end and its (first) time."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    inside = t <= end
    if not inside.any():
        return Peak(float("nan"), float("nan"))
    k = int(np.nanargmax(np.where(inside, p, -np.inf)))
    return Peak(float(p[k]), float(t[k]))


def window_mean(t: np.ndarray, p: np.ndarray, window: tuple[float, float] = MEAN_WINDOW) -> float:
    """Time mean of the piecewise-linear series over [a, b] (its ends interpolated); NaN if the series does not
    cover the window."""
    a, b = window
    t, p = np.asarray(t, float), np.asarray(p, float)
    if len(t) < 2 or t[0] > a or t[-1] < b:
        return float("nan")
    inner = (t > a) & (t < b)
    times = np.concatenate([[a], t[inner], [b]])
    values = np.concatenate([[np.interp(a, t, p)], p[inner], [np.interp(b, t, p)]])
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(times)) / (b - a))


def arrival(t: np.ndarray, p: np.ndarray, level: float) -> float:
    """The first time p reaches ``level``, interpolated between samples; NaN if never."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    above = np.flatnonzero(p >= level)
    if not len(above):
        return float("nan")
    k = int(above[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - p[k - 1]) * (t[k] - t[k - 1]) / (p[k] - p[k - 1]))


def band_at(rows: np.ndarray, when: float) -> tuple[float, float, float]:
    """(p2.5, median, p97.5) of a percentile record at time ``when``, interpolated."""
    return tuple(float(np.interp(when, rows[:, 0], rows[:, j])) for j in (1, 2, 3))


@dataclass(frozen=True)
class Reference:
    """The data's figures the checks compare with."""

    median_peak: Peak  # Sensor 2's median: its first-impact peak
    band: tuple[float, float]  # p2.5 and p97.5 at that instant
    median_mean: float  # The median's mean over MEAN_WINDOW
    peaks: dict  # Sensors 1, 3, 4: the digitised curves' first-impact peaks
    arrival: float  # Sensor 1's curve first reaching ARRIVAL_LEVEL


def reference() -> Reference:
    merged = merged_percentiles()
    median_peak = first_impact_peak(merged[:, 0], merged[:, 2])
    low, _, high = band_at(merged, median_peak.time)
    peaks = {s: first_impact_peak(*digitised(s).T) for s in (1, 3, 4)}
    curve = digitised(1)
    return Reference(
        median_peak,
        (low, high),
        window_mean(percentiles()[:, 0], percentiles()[:, 2]),
        peaks,
        arrival(curve[:, 0], curve[:, 1], ARRIVAL_LEVEL),
    )


@dataclass(frozen=True)
class Measured:
    """The simulation's figures, from the sensors' series in t* and p*."""

    peaks: dict  # Sensor number -> first-impact Peak
    mean: float  # Sensor 2's mean over MEAN_WINDOW
    arrival: float  # Sensor 1 first reaching ARRIVAL_LEVEL


def measure(t: np.ndarray, series: dict, ref: Reference) -> Measured:
    """``series``: sensor number -> p* at the times t*."""
    return Measured(
        {s: first_impact_peak(t, p) for s, p in series.items()},
        window_mean(t, series[2]),
        arrival(t, series[1], ARRIVAL_LEVEL),
    )


def full_checks(m: Measured, ref: Reference) -> list[Check]:
    """The issue's checks (see the module's docstring)."""
    median = ref.median_peak
    checks = [
        Check(
            "sensor 2: first-impact peak / median peak - 1",
            m.peaks[2].value / median.value - 1.0,
            PEAK_TOLERANCE,
            "",
            f"median {median.value:.3f} at t* = {median.time:.3f} (2.5-97.5 %: {ref.band[0]:.3f}-{ref.band[1]:.3f})",
        ),
        Check(
            "sensor 2: peak time - median peak time [t sqrt(g/H)], no shift",
            m.peaks[2].time - median.time,
            PEAK_TIME_TOLERANCE,
            "",
            f"median's peak at t* = {median.time:.3f}",
        ),
        Check(
            f"sensor 2: mean over {MEAN_WINDOW[0]:g} <= t* <= {MEAN_WINDOW[1]:g} / median's - 1",
            m.mean / ref.median_mean - 1.0,
            MEAN_TOLERANCE,
            "",
            f"median's mean {ref.median_mean:.3f}",
        ),
    ]
    for s in (1, 3, 4):
        data = ref.peaks[s]
        checks.append(
            Check(
                f"sensor {s}: first-impact peak (t* <= {FIRST_IMPACT_END:g}) / digitised peak - 1",
                m.peaks[s].value / data.value - 1.0,
                OTHER_PEAK_TOLERANCE,
                "",
                f"digitised (PySPH) {data.value:.3f} at t* = {data.time:.3f}",
            )
        )
    return checks


def coarse_checks(m: Measured, ref: Reference) -> list[Check]:
    """What H/30 is asserted to show: the arrival time, and each peak's order of magnitude."""
    checks = [
        Check(
            f"coarse: sensor 1 arrival (first p* >= {ARRIVAL_LEVEL:g}) - data's [t sqrt(g/H)], no shift",
            m.arrival - ref.arrival,
            ARRIVAL_TOLERANCE,
            "",
            f"digitised sensor 1 at t* = {ref.arrival:.3f}",
        )
    ]
    data_peaks = {2: ref.median_peak.value} | {s: ref.peaks[s].value for s in (1, 3, 4)}
    for s in (1, 2, 3, 4):
        checks.append(
            Check(
                f"coarse: sensor {s} first-impact peak, order of magnitude: |log10(peak / data's)|",
                float(np.log10(m.peaks[s].value / data_peaks[s])) if m.peaks[s].value > 0 else float("inf"),
                float(np.log10(PEAK_FACTOR)),
                "",
                ("median" if s == 2 else "digitised") + f" {data_peaks[s]:.3f} (within a factor {PEAK_FACTOR:g})",
            )
        )
    return checks


def figure(path: Path, title: str, t, series, raw_t, raw) -> Path:
    """Two rows of four panels, sensors 1-4: the whole run, and zoomed on the first impact (ZOOM); the
    sensor's 1 ms means as a line, its per-step values faint; sensor 2's percentile band shaded."""
    merged = merged_percentiles()
    fig, axes = plt.subplots(2, 4, figsize=(22, 9), squeeze=False)
    for row, limits in enumerate((None, ZOOM)):
        for column, s in enumerate((1, 2, 3, 4)):
            ax = axes[row][column]
            if s == 2:
                ax.fill_between(
                    merged[:, 0],
                    merged[:, 1],
                    merged[:, 3],
                    color="C1",
                    alpha=0.3,
                    label="Lobovsky et al. 2014, 2.5-97.5 %",
                )
                ax.plot(merged[:, 0], merged[:, 2], "-", color="C1", label="median")
            else:
                curve = digitised(s)
                ax.plot(
                    curve[:, 0],
                    curve[:, 1],
                    "o",
                    color="C1",
                    markerfacecolor="none",
                    markersize=4,
                    label="Lobovsky et al. 2014, digitised (PySPH)",
                )
            peer = peer_2d(s)
            ax.plot(peer[:, 0], peer[:, 1], "--", color="0.4", linewidth=0.9, label="De Courcy et al. 2024, 2D SPH")
            if raw is not None:
                ax.plot(raw_t, raw[s], "-", color="C2", alpha=0.45, linewidth=0.6, label="pycpm, every step")
            ax.plot(t, series[s], "-", color="C0", linewidth=1.2, label="pycpm, 1 ms mean")
            name, height = SENSORS[s]
            ax.set_title(f"sensor {s} ({height * 1000:g} mm)" + ("" if limits is None else ", first impact"))
            ax.set_xlabel("t sqrt(g/H)")
            ax.set_ylabel("p / (rho g H)")
            if limits is not None:
                ax.set_xlim(*limits)
            else:
                ax.set_xlim(0.0, max(7.2, float(np.max(t)) if len(t) else 7.2))
            ax.grid(True, alpha=0.3)
            if row == 0:
                ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def run(resolution: str, out: Path) -> Validation:
    out = Path(out)
    case = load_case(CASE, RESOLUTIONS[resolution]).case
    started = time.perf_counter()
    summary = Simulation(case, out).run(progress=False)
    rho_g_h = case.fluids["water"].density * GRAVITY * COLUMN_HEIGHT
    scale = np.sqrt(GRAVITY / COLUMN_HEIGHT)
    probes = read_probes(out)
    t = probes["time"] * scale
    series = {s: probes[name] / rho_g_h for s, (name, _) in SENSORS.items()}
    raw_t, raw = None, None
    if (out / "probes_raw.csv").is_file():
        every_step = read_probes(out, raw=True)
        raw_t, raw = every_step["time"] * scale, {s: every_step[name] / rho_g_h for s, (name, _) in SENSORS.items()}
    ref = reference()
    m = measure(t, series, ref)
    end = case.end_time * scale
    completed = summary.status == "completed" and summary.simulated_time >= case.end_time * (1 - 1e-9)
    strict = full_checks(m, ref)
    run_check = Check(
        f"run reached t* = {end:.2f} (no NaN, no particle out, no dt collapse)",
        0.0 if completed else 1.0,
        0.0,
        "",
        "status " + summary.status,
    )
    checks = [*strict, run_check] if resolution == "full" else [*coarse_checks(m, ref), run_check]
    per_h = round(COLUMN_HEIGHT / case.particle_spacing)
    front = probes.get("front")
    reached = np.flatnonzero(front >= 1.61 - 1.5 * case.particle_spacing) if front is not None else []
    median = ref.median_peak
    in_band = ref.band[0] <= m.peaks[2].value <= ref.band[1]
    notes = [
        f"{summary.particles['fluid']} fluid particles ({per_h} per H), L0 = {case.particle_spacing} m, "
        f"{summary.steps} steps, {summary.wall_time_s:.0f} s run wall, status {summary.status} "
        f"{summary.reason}".rstrip(),
        "sensors: faces of "
        + ", ".join(f"{p.diameter * 1000:g}" for p in case.probes if p.type == "pressure")
        + f" mm (sensors 1-4), window {case.probes[0].window * 1000:g} ms; p* = p / (rho g H), rho = "
        f"{case.fluids['water'].density:g} kg/m^3",
        "first-impact peaks (t* <= {:g}), p* at t*: ".format(FIRST_IMPACT_END)
        + "; ".join(f"sensor {s} {m.peaks[s].value:.3f} at {m.peaks[s].time:.3f}" for s in (1, 2, 3, 4))
        + f" (data: 1 {ref.peaks[1].value:.3f} at {ref.peaks[1].time:.3f}, 2 median {median.value:.3f} at "
        f"{median.time:.3f}, 3 {ref.peaks[3].value:.3f} at {ref.peaks[3].time:.3f}, 4 {ref.peaks[4].value:.3f} "
        f"at {ref.peaks[4].time:.3f})",
        f"sensor 2 peak {'inside' if in_band else 'outside'} the 2.5-97.5 % band at the median's peak "
        f"({ref.band[0]:.3f}-{ref.band[1]:.3f}); mean over {MEAN_WINDOW[0]:g}-{MEAN_WINDOW[1]:g} {m.mean:.3f} "
        f"(median {ref.median_mean:.3f}); sensor 1 first reaches p* = {ARRIVAL_LEVEL:g} at t* = "
        f"{m.arrival:.3f} (data {ref.arrival:.3f})"
        + (f"; the front reaches the far wall at t* = {t[reached[0]]:.3f}" if len(reached) else ""),
        f"mean over {MEAN_WINDOW[0]:g}-{MEAN_WINDOW[1]:g} at sensors 1-4, pycpm against 2D delta-SPH (De Courcy et "
        "al. 2024, data/README.md): "
        + "; ".join(f"{window_mean(t, series[s]):.3f} / {window_mean(*peer_2d(s).T):.3f}" for s in (1, 2, 3, 4)),
    ]
    if resolution != "full":
        notes.append(
            "the full checks at this resolution (not asserted): "
            + "; ".join(
                f"{c.name}: {c.measured:+.3g} ({'pass' if c.passed else 'FAIL'} at {c.tolerance:g})" for c in strict
            )
        )
    path = figure(
        out / "lobovsky_dam_break.png",
        f"{case.description}, L0 = {case.particle_spacing} m ({per_h} per H), {resolution}",
        t,
        series,
        raw_t,
        raw,
    )
    return Validation(CASE, resolution, checks, path, time.perf_counter() - started, notes)
