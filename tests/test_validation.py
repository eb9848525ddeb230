"""The coarse validations are marked slow (up to 9 minutes each; `make validate` or `pytest -m slow` runs them,
`make test` does not), except lobovsky-dam-break's (short: H/30 to t sqrt(g/H) = 5); the full ones are
`pycpm validate NAME --resolution full`. The other tests check the validations' measures."""

from types import SimpleNamespace

import numpy as np
import pytest

from pycpm.validation import VALIDATIONS, sloshing_3d, sloshing_modes_3d, sloshing_stability
from pycpm.validation.dam_break import front_error, impact_peak
from pycpm.validation.sloshing import measured_period, theory_period


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        "hydrostatic",
        "dam-break",
        "sloshing",
        "sloshing-stability",
        "tank-acceleration",
        "tank-tilt",
        "wave-flume",
        "seawall",
        "air-water-hydrostatic",
        "u-tube-air",
        "u-tube-air-open",
        "hydrostatic-3d",
        "hydrostatic-chamfered",
        "sloshing-cylinder",
        "spheric-dam-break-3d",
        "dam-break-3d",
        "sloshing-modes-3d",
    ],
)
def test_coarse_validation_passes(name, tmp_path):
    result = VALIDATIONS[name].run("coarse", tmp_path)
    assert result.passed, result.table()
    assert result.figure.exists()


def test_lobovsky_coarse_validation_passes(tmp_path):
    """In the default suite (not slow): H/30 to t sqrt(g/H) = 5 (its wall time: docs/cases.md). Its checks are the
    coarse ones (arrival at sensor 1, each sensor's first-impact peak within a factor of 2 of the data's, the run
    completes); the issue's checks are the full resolution's (pycpm validate lobovsky-dam-break)."""
    result = VALIDATIONS["lobovsky-dam-break"].run("coarse", tmp_path)
    assert result.passed, result.table()
    assert result.figure.exists()
    assert all(check.name.startswith(("coarse:", "run reached")) for check in result.checks)


def test_front_error_finds_the_shift():
    data = np.array([[0.5, 1.2], [1.0, 1.5], [2.0, 2.1], [3.0, 2.7]])
    T = np.linspace(0, 4, 401)
    Z = np.interp(T - 0.1, data[:, 0], data[:, 1])  # Data delayed by 0.1
    shift, error = front_error(T, Z, data)
    assert shift == pytest.approx(-0.1, abs=0.006) and error < 0.01


def test_impact_peak_counts_the_maxima_that_stand_out():
    """One clean peak, even with a plateau after it and a ripple on it; a second bump or a cloud of spikes is not."""
    t = np.linspace(0, 0.1, 1001)
    clean = np.exp(-(((t - 0.05) / 0.002) ** 2))
    plateau = clean + 0.5 * (t > 0.05) + 0.02 * np.sin(2 * np.pi * t / 0.001) * (t > 0.05)
    noisy = clean + 0.6 * np.exp(-(((t - 0.056) / 0.001) ** 2))
    spikes = np.where(np.arange(len(t)) % 7 == 0, 1.0, 0.1) * (t > 0.05)
    assert impact_peak(t, clean)[2] == 1
    assert impact_peak(t, plateau)[2] == 1
    assert impact_peak(t, noisy)[2] == 2
    assert impact_peak(t, spikes)[2] == 29  # Every 7th of the 0.02 s window's 200 samples


def test_period_from_zero_crossings():
    t = np.linspace(0, 3, 3001)
    period, cycles = measured_period(t, 0.2 + 0.004 * np.cos(2 * np.pi * t / 0.75))
    assert period == pytest.approx(0.75, rel=1e-4) and cycles == 3.5  # 8 crossings
    assert theory_period() == pytest.approx(0.7474, abs=1e-3)


def test_biesel_transfer_function_limits():
    """Shallow water H/S -> kh (Dean & Dalrymple), deep water -> 2; at T = 1 s, h = 0.3 m it is 1.30."""
    from pycpm.validation.wave_flume import biesel_height, wavenumber

    omega = 2 * np.pi
    k = wavenumber(omega)
    assert 9.81 * k * np.tanh(k * 0.3) == pytest.approx(omega**2, rel=1e-12)
    kh = wavenumber(0.05, 0.3) * 0.3
    assert biesel_height(1.0, 0.05, 0.3) == pytest.approx(kh, rel=1e-3)
    assert biesel_height(1.0, 30.0, 0.3) == pytest.approx(2.0, rel=1e-6)
    assert biesel_height(1.0, omega, 0.3) == pytest.approx(1.298, abs=2e-3)


def test_whole_waves_measures_height_and_period():
    from pycpm.validation.wave_flume import whole_waves

    t = np.linspace(0, 6, 6001)
    heights, periods = whole_waves(t, 0.3 + 0.01 * np.sin(2 * np.pi * t / 0.8 + 0.3))
    assert len(heights) == 6  # Upward crossings at 0.76 + 0.8 k s, k = 0..6
    np.testing.assert_allclose(heights, 0.02, rtol=1e-4)
    np.testing.assert_allclose(periods, 0.8, rtol=1e-6)


def test_first_impact_finds_the_first_episode():
    from pycpm.validation.seawall import first_impact

    t = np.linspace(0, 8, 8001)
    pressure = 1e3 * np.exp(-(((t - 3.0) / 0.01) ** 2)) + 5e3 * np.exp(-(((t - 5.9) / 0.01) ** 2))
    onset, peak, when = first_impact(t, pressure, 2e3)
    assert 5.85 < onset < 5.9 and peak == pytest.approx(5e3, rel=1e-3) and when == pytest.approx(5.9, abs=1e-3)
    assert np.isnan(first_impact(t, pressure, 1e4)[0])


def test_dominant_frequency_of_a_ringing_pocket():
    from pycpm.validation.air_pocket import dominant_frequency

    t = np.arange(0.0, 1.5, 0.001)
    rng = np.random.default_rng(3)
    signal = 800 + 3000 * np.exp(-2 * t) * np.sin(2 * np.pi * 6.12 * t) + rng.normal(0, 50, len(t))
    assert dominant_frequency(t, signal) == pytest.approx(6.12, rel=5e-3)


def test_air_pocket_container_matches_its_case_and_the_seed():
    """The Eq. (25) dimensions are the case file's; their bounds are within 1 % of the seed's 5.668-6.507 Hz
    (the case's dimensions are whole centimetres, so that its coarse 0.01 m lattice fits them: +0.65 %)."""
    from pycpm.case import load_case
    from pycpm.validation.air_pocket import Container, frequency_bounds

    case = load_case("air-pocket").case
    c = Container()
    line = np.array(case.walls[0].polyline)
    assert line[:, 0].max() - line[:, 0].min() == pytest.approx(1.0 + c.channel_length + c.right_length)
    assert sorted(set(line[:, 1])) == pytest.approx([0.0, c.channel_height, c.right_height, 0.49, 0.5])
    air = next(r for r in case.regions if r.fluid == "air")
    assert air.box[0][1] == pytest.approx(c.depth) and air.box[1][1] == pytest.approx(c.right_height)
    assert air.box[1][0] - air.box[0][0] == pytest.approx(c.right_length)
    low, high = frequency_bounds(c, 1000.0, case.atmospheric_pressure, 1.4)
    assert low == pytest.approx(5.668, rel=1e-2) and high == pytest.approx(6.507, rel=1e-2)
    assert c.right_length == pytest.approx(c.channel_height)  # One cross-section: Eq. (25)'s mass is the moved mass
    assert sorted(set(line[:, 0]))[1] == pytest.approx(c.left_length)  # The partition's left face


def test_potential_flow_mass_converges_and_exceeds_the_cross_section_bound():
    """The potential-flow mass of the air-pocket container: cells of 10 and 5 mm agree to 0.5 %, and
    the mass is at least the Cauchy-Schwarz bound of Eq. (25)'s lower-bound mass (every cross-section
    of the channel and of the tube above its roof carries the pocket's flux), but not by twice."""
    from pycpm.validation.air_pocket import Container, potential_mass

    c = Container()
    coarse, fine = potential_mass(c, 1000.0, 0.01), potential_mass(c, 1000.0, 0.005)
    assert fine == pytest.approx(coarse, rel=5e-3)
    cross_sections = 1000.0 * (c.channel_length * c.right_length**2 / c.channel_height)
    cross_sections += 1000.0 * c.right_length * (c.depth - c.channel_height)
    assert cross_sections < fine < 2 * cross_sections
    longer = potential_mass(Container(channel_length=0.56), 1000.0, 0.01)  # The channel's own mass doubled
    assert longer - coarse == pytest.approx(1000.0 * 0.28 * c.right_length**2 / c.channel_height, rel=1e-2)


def test_fitted_period_of_a_damped_noisy_sinusoid():
    t = np.linspace(0.8, 3.0, 441)
    signal = 775 + 50 * np.exp(-0.3 * t) * np.cos(2 * np.pi / 0.83 * t + 1.0)
    signal += np.random.default_rng(0).normal(0, 5, t.size)
    assert sloshing_modes_3d.fitted_period(t, signal, 0.80) == pytest.approx(0.83, rel=0.005)


def test_swirl_counts_turns_and_refuses_a_standing_wave():
    t = np.linspace(0.0, 5.0, 2000)
    a, b = np.cos(2 * np.pi * t), np.sin(2 * np.pi * t)
    turns, direction, run = sloshing_3d.turns_in_one_direction(sloshing_3d.swirl_angle(a, b))
    assert turns == pytest.approx(5.0, abs=0.01) and direction == 1 and run.stop - run.start > 0.99 * t.size
    assert sloshing_3d.roundness(a, b) == pytest.approx(1.0, abs=0.01)
    turns, direction, _ = sloshing_3d.turns_in_one_direction(sloshing_3d.swirl_angle(a, -b))
    assert turns == pytest.approx(5.0, abs=0.01) and direction == -1
    # Two turns back, then three forward: the longest run is the three, over its own samples.
    back_and_forth = np.concatenate([-2 * np.pi * t[:800], -2 * np.pi * t[800] + 2 * np.pi * (t[800:] - t[800])])
    turns, direction, run = sloshing_3d.turns_in_one_direction(back_and_forth)
    assert turns == pytest.approx(3.0, abs=0.01) and direction == 1 and run.start == 800
    # A diagonal standing wave with noise: a and b in phase, far from 3 turns, not round.
    noise = np.random.default_rng(1).normal(0, 0.05, (2, t.size))
    a, b = a + noise[0], a + noise[1]
    assert sloshing_3d.turns_in_one_direction(sloshing_3d.swirl_angle(a, b))[0] < 2.0  # 1.25: noise drifts
    assert sloshing_3d.roundness(a, b) < 0.1


def test_the_prismatic_swirl_validation_runs_its_own_case_under_its_own_name(tmp_path, monkeypatch):
    """sloshing-3d-prismatic goes through sloshing_3d.run_case with its case, and its result and figure carry
    its name (the loop over P1 and P2 once renamed them "P2"). The run is replaced by a swirl on the gauges."""
    ran = []

    class Run:
        def __init__(self, case, out):
            ran.append(case.name)

        def run(self, progress):
            return SimpleNamespace(
                status="completed", reason="", steps=100, wall_time_s=1.0, time_solver_s=0.5, particles={"fluid": 1}
            )

    t = np.linspace(0.0, 6.0, 1201)
    swirl = {"corner_00": -np.cos(2 * np.pi * t) - np.sin(2 * np.pi * t), "corner_10": np.cos(2 * np.pi * t)}
    swirl["corner_01"] = np.sin(2 * np.pi * t)
    swirl["corner_11"] = -swirl["corner_00"] - swirl["corner_10"] - swirl["corner_01"]
    probes = {"time": t, "P1": 1.0 + t, "P2": 2.0 + t, **swirl}
    monkeypatch.setattr(sloshing_3d, "Simulation", Run)
    monkeypatch.setattr(sloshing_3d, "read_probes", lambda out: probes)
    result = VALIDATIONS["sloshing-3d-prismatic"].run("coarse", tmp_path)
    assert ran == ["sloshing-3d-prismatic"]
    assert result.name == "sloshing-3d-prismatic" and result.figure == tmp_path / "sloshing-3d-prismatic.png"
    assert result.passed, result.table()
    assert any(note.startswith("P2: peak 8 Pa at t = 6.000 s") for note in result.notes)


def test_velocity_noise_is_zero_for_a_uniform_flow_and_the_noise_for_a_random_one():
    lattice = np.stack(np.meshgrid(np.arange(40), np.arange(20), indexing="ij"), -1).reshape(-1, 2) * 0.01
    uniform = np.tile([0.3, -0.1], (len(lattice), 1))
    assert np.abs(sloshing_stability.velocity_noise(lattice, uniform, 0.03)).max() < 1e-15
    sigma = 0.02
    noisy = uniform + np.random.default_rng(0).normal(0.0, sigma, uniform.shape)
    rms = np.sqrt(np.mean(sloshing_stability.velocity_noise(lattice, noisy, 0.03) ** 2))
    # Each of the two components loses a share 1/(n+1) of its variance to the mean over n + 1 particles.
    assert 0.85 * np.sqrt(2) * sigma < rms < np.sqrt(2) * sigma


def test_u_tube_model_takes_the_potential_flow_mass():
    """The U-tubes' kinetic mass of potential flow is below the centreline column's (the flow cuts the bends'
    inner corners: 9.8 % and 7.1 %) and converged in its cells."""
    from pycpm.validation.air_pocket import potential_mass
    from pycpm.validation.u_tube_air import TUBES, spring_frequency

    for name, deficit in (("u-tube-air", 0.098), ("u-tube-air-open", 0.071)):
        tube = TUBES[name]
        model = spring_frequency(106300.0, 101300.0, 1000.0, 9.81, 1.4, tube)
        column = 1000.0 * tube.width * model["length"]
        assert 1.0 - model["mass"] / column == pytest.approx(deficit, abs=0.001)
        assert potential_mass(tube.container(), 1000.0, 0.00125) == pytest.approx(model["mass"], rel=1e-3)


def test_whole_period_mean_leaves_out_the_partial_period():
    from pycpm.validation.u_tube_air import whole_period_mean

    t = np.linspace(0.0, 0.8, 801)
    signal = 100.0 + 5000.0 * np.cos(2 * np.pi * t / 0.22)  # 3.6 periods: the plain mean is 164 Pa off
    assert abs(signal.mean() - 100.0) > 100.0
    assert whole_period_mean(t, signal) == pytest.approx(100.0, abs=1.0)
