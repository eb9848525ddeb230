"""The Lobovsky et al. (2014) validation's data and measures (fast; its coarse run is in test_validation.py)."""

import tomllib
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from pycpm.case import load_case
from pycpm.validation import VALIDATIONS, lobovsky
from pycpm.validation.lobovsky import Measured, Peak

ROOT = Path(__file__).resolve().parents[1]


def test_registered():
    assert VALIDATIONS["lobovsky-dam-break"] is lobovsky


def test_percentile_records_load_as_their_notes_say():
    full, dense = lobovsky.percentiles(), lobovsky.percentiles(impact=True)
    assert full.shape == (391, 4) and dense.shape == (263, 4)
    for rows in (full, dense):
        assert np.all(np.diff(rows[:, 0]) > 0)
        assert np.all(rows[:, 1] <= rows[:, 2]) and np.all(rows[:, 2] <= rows[:, 3])
    assert dense[0, 0] == pytest.approx(2.40, abs=1e-3) and dense[-1, 0] == pytest.approx(3.00, abs=1e-3)
    assert full[:, 2].max() == pytest.approx(1.871, abs=1e-3)  # The notes: median peak 1.871 in both copies
    assert full[:, 3].max() == pytest.approx(1.991, abs=1e-3)
    merged = lobovsky.merged_percentiles()
    assert np.all(np.diff(merged[:, 0]) >= 0)
    inside = (merged[:, 0] >= dense[0, 0]) & (merged[:, 0] <= dense[-1, 0])
    np.testing.assert_array_equal(merged[inside], dense)
    assert len(merged) == np.count_nonzero((full[:, 0] < 2.40) | (full[:, 0] > 3.0)) + len(dense)


def test_digitised_curves_load_as_their_notes_say():
    counts = {1: 61, 3: 119, 4: 58}
    for sensor, count in counts.items():
        curve = lobovsky.digitised(sensor)
        assert curve.shape == (count, 2) and np.all(np.diff(curve[:, 0]) >= 0)
    assert lobovsky.digitised(1)[:, 1].max() == pytest.approx(2.843)
    assert lobovsky.digitised(4)[:, 1].max() == pytest.approx(0.827)  # The reflected wave at t* = 5.99
    with pytest.raises(KeyError):
        lobovsky.digitised(2)


def test_reference_figures():
    """The figures the checks compare with: the issue's 1.87 at t* = 2.60 in a band 1.73-1.98; sensor 4's first
    impact is its 0.58 hump, not the 0.83 of the reflected wave."""
    ref = lobovsky.reference()
    assert ref.median_peak.value == pytest.approx(1.868, abs=1e-3)
    assert ref.median_peak.time == pytest.approx(2.60, abs=0.01)
    assert ref.band[0] == pytest.approx(1.73, abs=0.005) and ref.band[1] == pytest.approx(1.98, abs=0.01)
    assert ref.band[0] / ref.median_peak.value - 1 > -lobovsky.PEAK_TOLERANCE  # The band lies inside the 10 %
    assert ref.band[1] / ref.median_peak.value - 1 < lobovsky.PEAK_TOLERANCE
    assert 0.55 < ref.median_mean < 0.62  # The notes: quasi-static 0.55-0.6 for t* 3.5-5
    assert ref.peaks[1] == Peak(2.843, 2.45) and ref.peaks[3] == Peak(1.518, 2.774)
    assert ref.peaks[4] == Peak(0.577, 3.549)
    assert ref.arrival == pytest.approx(2.427)


def test_first_impact_peak_ignores_what_comes_after_the_window():
    t = np.linspace(0, 7, 7001)
    p = 1.5 * np.exp(-(((t - 2.6) / 0.05) ** 2)) + 3.0 * np.exp(-(((t - 6.0) / 0.05) ** 2))
    peak = lobovsky.first_impact_peak(t, p)
    assert peak.value == pytest.approx(1.5, rel=1e-6) and peak.time == pytest.approx(2.6, abs=1e-3)
    assert lobovsky.first_impact_peak(t, p, end=7.0).time == pytest.approx(6.0, abs=1e-3)
    assert np.isnan(lobovsky.first_impact_peak(t + 5.0, p).value)


def test_window_mean_arrival_and_band():
    t = np.linspace(3.0, 6.0, 31)  # Samples at 0.1: the window's ends 3.5 and 5.0 on samples
    assert lobovsky.window_mean(t, 2.0 * t + 1.0) == pytest.approx(2.0 * 4.25 + 1.0, rel=1e-12)
    uneven = np.array([3.0, 3.3, 3.61, 4.0, 4.77, 5.2])  # Ends interpolated: still exact for a line
    assert lobovsky.window_mean(uneven, 2.0 * uneven + 1.0) == pytest.approx(9.5, rel=1e-12)
    assert np.isnan(lobovsky.window_mean(t[t > 4.0], t[t > 4.0]))  # Does not cover the window
    ramp = np.array([0.0, 0.1, 0.3, 0.5])
    assert lobovsky.arrival(np.array([2.0, 2.1, 2.2, 2.3]), ramp, 0.2) == pytest.approx(2.15)
    assert np.isnan(lobovsky.arrival(np.arange(4.0), ramp, 0.6))
    rows = np.array([[0.0, 1.0, 2.0, 3.0], [1.0, 3.0, 4.0, 5.0]])
    assert lobovsky.band_at(rows, 0.5) == (2.0, 3.0, 4.0)


def _measured_as(ref, **changes) -> Measured:
    peaks = {2: ref.median_peak} | dict(ref.peaks)
    for key, value in changes.items():
        if key.startswith("peak"):
            sensor = int(key[-1])
            peaks[sensor] = Peak(value, peaks[sensor].time)
        elif key == "time2":
            peaks[2] = Peak(peaks[2].value, value)
    return Measured(peaks, changes.get("mean", ref.median_mean), changes.get("arrival", ref.arrival))


def test_full_checks_pass_on_the_data_and_fail_beyond_each_tolerance():
    ref = lobovsky.reference()
    assert all(check.passed for check in lobovsky.full_checks(_measured_as(ref), ref))
    median = ref.median_peak
    failing = {
        0: {"peak2": median.value * 1.11},
        1: {"time2": median.time + 0.11},
        2: {"mean": ref.median_mean * 0.84},
        3: {"peak1": ref.peaks[1].value * 1.26},
        4: {"peak3": ref.peaks[3].value * 0.74},
        5: {"peak4": ref.peaks[4].value * 1.26},
    }
    for index, change in failing.items():
        checks = lobovsky.full_checks(_measured_as(ref, **change), ref)
        assert [c.passed for c in checks] == [i != index for i in range(len(checks))], change
    # Inside the band is inside the 10 %: both band edges pass.
    for edge in ref.band:
        assert lobovsky.full_checks(_measured_as(ref, peak2=edge), ref)[0].passed
    assert not lobovsky.full_checks(_measured_as(ref, peak2=float("nan")), ref)[0].passed


def test_coarse_checks_assert_the_arrival_and_the_order_of_magnitude():
    ref = lobovsky.reference()
    assert all(c.passed for c in lobovsky.coarse_checks(_measured_as(ref, peak2=2 * 1.86, peak4=0.3), ref))
    assert not lobovsky.coarse_checks(_measured_as(ref, arrival=ref.arrival + 0.25), ref)[0].passed
    assert not lobovsky.coarse_checks(_measured_as(ref, peak3=ref.peaks[3].value / 2.1), ref)[3].passed
    assert not lobovsky.coarse_checks(_measured_as(ref, peak1=0.0), ref)[1].passed


def test_the_case_is_the_experiment():
    case = load_case("lobovsky-dam-break").case
    assert case.dimensions == 2 and case.gravity == [0.0, -9.81]
    assert case.walls[0].box == [[0.0, 0.0], [1.61, 0.6]] and not case.walls[0].open
    assert case.regions[0].box == [[0.0, 0.0], [0.6, lobovsky.COLUMN_HEIGHT]]
    water = case.fluids["water"]
    assert water.density == 997.0 and water.viscosity == pytest.approx(997.0 * 8.9e-7, rel=1e-4)
    assert case.end_time * np.sqrt(9.81 / 0.3) == pytest.approx(7.15, abs=0.01)
    probes = {p.name: p for p in case.probes}
    for name, height in lobovsky.SENSORS.values():
        assert probes[name].type == "pressure" and probes[name].position == [1.61, height]
        assert probes[name].window == 0.001 and 0.0 < probes[name].diameter <= 2 * height
    assert round(lobovsky.COLUMN_HEIGHT / case.particle_spacing) == 80  # full: H/80
    coarse = load_case("lobovsky-dam-break", lobovsky.RESOLUTIONS["coarse"]).case
    assert round(lobovsky.COLUMN_HEIGHT / coarse.particle_spacing) == 30


def test_figure_draws_eight_panels(tmp_path):
    t = np.linspace(0, 7.15, 716)
    series = {s: np.exp(-(((t - 2.6) / 0.1) ** 2)) * (5 - s) / 2 for s in (1, 2, 3, 4)}
    path = lobovsky.figure(tmp_path / "f.png", "synthetic", t, series, t, series)
    pixels = matplotlib.image.imread(path)
    assert pixels.shape[0] > 500 and pixels.std() > 0


def test_the_data_ship_with_the_package():
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["pycpm"]
    data = ROOT / "src" / "pycpm" / "validation" / "data"
    shipped = {path.name for pattern in patterns for path in (ROOT / "src" / "pycpm").glob(pattern)}
    assert {path.name for path in data.iterdir() if path.suffix in (".csv", ".md")} <= shipped


def test_the_2d_peer_curves_are_the_digitised_files():
    """De Courcy et al.'s 2D curves (data/README.md): four sensors, in time order, and their means over
    3.5 <= t* <= 5 as docs/limitations.md quotes them."""
    means = []
    for sensor in (1, 2, 3, 4):
        curve = lobovsky.peer_2d(sensor)
        assert len(curve) > 300 and np.all(np.diff(curve[:, 0]) >= 0)
        means.append(lobovsky.window_mean(curve[:, 0], curve[:, 1]))
    assert means == pytest.approx([0.982, 0.915, 0.817, 0.372], abs=6e-4)
