"""Wall pressure sensors as the experiments have them: a face of a diameter on a wall, a time window,
the per-step series in probes_raw.csv, and each pressure probe's peak and impulse in summary.json."""

import json
import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from pycpm.case import CaseError, load_case, validate_case
from pycpm.case.checks import sensor_face
from pycpm.case.schema import Case
from pycpm.generation.builder import build_particles
from pycpm.io.probe_file import read_probes, read_series
from pycpm.motion import MovingWalls
from pycpm.probes import Probes, face_quadrature, pulse_statistics, window_mean
from pycpm.simulation import Simulation

RHO_G = 1000.0 * 9.81


def builtin(name: str) -> dict:
    return tomllib.loads((resources.files("pycpm.cases") / f"{name}.toml").read_text(encoding="utf-8"))


def case_with(name: str, probes: list[dict], **top) -> Case:
    """A built-in case with extra probes and top-level keys changed (validated, so the checks run)."""
    data = builtin(name)
    data["probes"] = data.get("probes", []) + probes
    for key, value in top.items():
        section, _, inner = key.partition("__")
        if inner:
            data.setdefault(section, {})[inner] = value
        else:
            data[key] = value
    return validate_case(data, f"built-in {name}", resources.files("pycpm.cases"))


# (c) The window mean and the pulse statistics, on series whose answers are known.


def test_window_mean_of_a_sine_is_its_analytic_mean():
    omega, window = 2 * math.pi * 5.0, 0.03
    times = np.linspace(0.0, 0.2, 4001)  # 50 us steps
    values = np.sin(omega * times)
    t = times[-1]
    exact = (np.cos(omega * (t - window)) - np.cos(omega * t)) / (omega * window)
    assert window_mean(times, values, window) == pytest.approx(exact, abs=2e-6)
    # Uneven steps, the window's start between two of them: the same mean to the trapezoids' accuracy.
    uneven = np.sort(np.concatenate([[0.0, 0.2], np.random.default_rng(1).uniform(0.0, 0.2, 3000)]))
    assert window_mean(uneven, np.sin(omega * uneven), window) == pytest.approx(exact, abs=2e-5)
    # A window of 0 is the last value; a series shorter than the window is averaged over its length.
    assert window_mean(times, values, 0.0) == values[-1]
    ramp = np.linspace(0.0, 0.01, 11)
    assert window_mean(ramp, 3.0 * ramp, 1.0) == pytest.approx(0.015, rel=1e-12)
    assert window_mean(ramp[:1], ramp[:1] + 7.0, 1.0) == 7.0


def test_window_mean_of_a_linear_series_is_its_value_half_a_window_back():
    times = np.array([0.0, 0.3, 0.35, 0.7, 1.0])
    assert window_mean(times, 2.0 * times + 1.0, 0.5) == pytest.approx(2.0 * 0.75 + 1.0, rel=1e-14)


def test_peak_time_and_impulse_of_a_triangle_pulse():
    # A triangle of height 5 kPa from t = 1.0 to 1.2 s (peak at 1.08 s) on a floor of 100 Pa, sampled every ms:
    # 20 % of the peak is 1000 Pa; above it the pulse runs between the crossings of that level.
    times = np.round(np.arange(0.0, 2.0, 0.001), 12)
    peak, start, top, end = 5000.0, 1.0, 1.08, 1.2
    rise = np.clip((times - start) / (top - start), 0.0, 1.0)
    fall = np.clip((end - times) / (end - top), 0.0, 1.0)
    values = 100.0 + (peak - 100.0) * np.minimum(rise, fall)
    stats = pulse_statistics(times, values)
    assert stats["peak"] == pytest.approx(peak) and stats["peak_time"] == pytest.approx(top)
    share = (1000.0 - 100.0) / (peak - 100.0)
    a, b = start + share * (top - start), end - share * (end - top)
    assert stats["impulse_interval"] == pytest.approx([a, b], abs=1e-12)
    exact = 0.5 * (peak + 1000.0) * (b - a)  # The trapezoid under the triangle above the 1000 Pa line's ends
    assert stats["impulse"] == pytest.approx(exact, rel=1e-9)
    # A pure triangle of base T gives 0.48 P T (its corners below 20 % cut off).
    pure = pulse_statistics(times, peak * np.minimum(rise, fall))
    assert pure["impulse"] == pytest.approx(0.48 * peak * (end - start), rel=1e-9)
    # A second, lower pulse later on is not part of the first one's interval.
    second = values + np.where((times > 1.5) & (times < 1.6), 3000.0, 0.0)
    assert pulse_statistics(times, second)["impulse"] == pytest.approx(exact, rel=1e-9)


def test_pulse_statistics_of_a_series_above_the_level_from_its_start_and_without_a_positive_peak():
    times = np.array([0.0, 1.0, 2.0, 3.0])
    stats = pulse_statistics(times, np.array([10.0, 10.0, 1.0, 0.0]))
    assert stats["peak"] == 10.0 and stats["peak_time"] == 0.0  # The first sample of the largest value
    assert stats["impulse_interval"] == pytest.approx([0.0, 1.0 + 8.0 / 9.0])
    assert stats["impulse"] == pytest.approx(10.0 + 0.5 * (10.0 + 2.0) * 8.0 / 9.0)
    assert pulse_statistics(times, -np.ones(4))["impulse"] is None
    assert pulse_statistics(times, np.full(4, np.nan))["peak"] is None


# The face quadrature and the wall face of a sensor.


@pytest.mark.parametrize("dim", [2, 3])
def test_face_quadrature_averages_linear_and_quadratic_fields_over_the_face(dim):
    tangents = np.eye(dim)[: dim - 1]
    diameter, spacing = 0.01, 0.005
    points, weights = face_quadrature(tangents, diameter, spacing)
    assert weights.sum() == pytest.approx(1.0, rel=1e-14)
    assert np.all(np.linalg.norm(points, axis=1) <= diameter / 2 + 1e-15)
    assert np.abs(weights @ points).max() < 1e-15  # Linear: the centre value
    r = diameter / 2
    # Mean of x^2 over the segment is r^2 / 3, over the disc r^2 / 4.
    assert weights @ points[:, 0] ** 2 == pytest.approx(r**2 / (3 if dim == 2 else 4), rel=1e-12)


def test_sensor_face_of_box_and_polyline_walls():
    case = load_case("hydrostatic").case
    face = sensor_face(case, [0.0, 0.1])
    assert (face.wall, face.face, face.room) == ("tank", "x-", pytest.approx(0.2))
    assert face.normal.tolist() == [-1.0, 0.0] and face.centre.tolist() == [0.0, 0.1]
    assert sensor_face(case, [0.2, 0.0]).face == "y-"
    assert sensor_face(case, [0.2, 0.1]) is None  # In the water
    assert sensor_face(case, [0.2, 0.3]) is None  # The open top is no face
    slope = builtin("seawall")
    wall = next(w for w in slope["walls"] if "polyline" in w)
    a, b = np.asarray(wall["polyline"][0], float), np.asarray(wall["polyline"][1], float)
    face = sensor_face(load_case("seawall").case, (a + b) / 2, wall["name"])
    assert face is not None and face.face == "segment 0"
    assert face.room == pytest.approx(np.linalg.norm(b - a))


def test_sensor_face_of_mesh_walls_is_the_flat_facet_with_its_normal_into_the_solid():
    tank = load_case("hydrostatic-chamfered").case
    side, end, chamfer = (sensor_face(tank, point) for point in ([0.2, 0.0, 0.1], [0.4, 0.1, 0.1], [0.37, 0.1, 0.03]))
    assert side.wall == "tank" and side.face.startswith("triangle ")
    np.testing.assert_allclose(side.normal, [0.0, -1.0, 0.0], atol=1e-12)
    assert side.room == pytest.approx(0.2)  # The side's facet: 0.1 m down to the floor's edge
    np.testing.assert_allclose(end.normal, [1.0, 0.0, 0.0], atol=1e-12)
    assert end.room == pytest.approx(0.08)  # The end face runs from z = 0.06 to 0.24 m between its chamfers
    np.testing.assert_allclose(chamfer.normal, [np.sqrt(0.5), 0.0, -np.sqrt(0.5)], atol=1e-12)
    assert chamfer.room == pytest.approx(0.06 * np.sqrt(2.0))
    for face in (side, end, chamfer):
        np.testing.assert_allclose(face.tangents @ face.tangents.T, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(face.tangents @ face.normal, 0.0, atol=1e-12)
    assert sensor_face(tank, [0.2, 0.1, 0.1]) is None  # In the water
    spheric = load_case("spheric-dam-break-3d").case
    front = sensor_face(spheric, [0.8245, 0.4745, 0.021], "box")
    np.testing.assert_allclose(front.normal, [-1.0, 0.0, 0.0], atol=1e-12)  # Into the obstacle
    assert front.room == pytest.approx(0.042)  # 0.021 m above the floor's edge of the face


def test_mesh_wall_sensors_read_rho_g_depth_and_a_facet_too_small_is_refused(tmp_path):
    sensors = {
        "M_side": ([0.2, 0.0, 0.1], 0.1),
        "M_end": ([0.4, 0.1, 0.1], 0.1),
        "M_chamfer": ([0.37, 0.1, 0.03], 0.17),
    }
    probes = [{"name": k, "type": "pressure", "position": v[0], "diameter": 0.01} for k, v in sensors.items()]
    case = case_with(
        "hydrostatic-chamfered", probes, particle_spacing=0.02, end_time=0.004, output__probe_interval=0.002
    )
    assert Simulation(case, tmp_path).run(progress=False).status == "completed"
    readings = read_probes(tmp_path)
    for name, (_, depth) in sensors.items():
        assert readings[name][-1] == pytest.approx(RHO_G * depth, rel=5e-3), name
    too_wide = [{"name": "wide", "type": "pressure", "position": [0.37, 0.1, 0.03], "diameter": 0.1}]
    with pytest.raises(CaseError, match="at most 0.0848528 m fits"):
        case_with("hydrostatic-chamfered", too_wide, particle_spacing=0.02)


# (d) What the case checks refuse, with the key, the value and what is allowed.

BAD = [
    ({"diameter": -0.01}, "probes[3].diameter", "greater than or equal to 0"),
    ({"window": -1.0}, "probes[3].window", "greater than or equal to 0"),
    ({"diameter": True}, "probes[3].diameter", "number"),
    ({"type": "elevation", "position": [0.1], "diameter": 0.01}, "probes[3].diameter", "only to 'pressure'"),
    ({"type": "front", "position": None, "window": 0.01}, "probes[3].window", "only to 'pressure'"),
    ({"position": [0.2, 0.1], "diameter": 0.01}, "probes[3].diameter", "must lie on a closed wall face"),
    ({"position": [0.0, 0.1], "diameter": 0.25}, "probes[3].diameter", "at most 0.2 m fits"),
    ({"position": [0.0, 0.299], "diameter": 0.01}, "probes[3].diameter", "at most 0.002 m fits"),
    ({"position": [0.2, 0.3], "diameter": 0.01}, "probes[3].diameter", "closed wall face"),
]


@pytest.mark.parametrize("keys, where, allowed", BAD, ids=[b[2] + " " + b[1] for b in BAD])
def test_bad_sensor_keys_are_refused_with_key_value_and_what_is_allowed(keys, where, allowed):
    probe = {"name": "S", "type": "pressure", "position": [0.0, 0.1]} | keys
    probe = {k: v for k, v in probe.items() if v is not None}
    with pytest.raises(CaseError) as error:
        case_with("hydrostatic", [probe])
    assert error.value.key == where and allowed in error.value.allowed, str(error.value)
    assert f"key '{where}'" in str(error.value)


def test_a_sensor_on_a_moving_wall_must_move_with_it():
    probe = {"name": "S", "type": "pressure", "position": [0.0, 0.05], "diameter": 0.01}
    with pytest.raises(CaseError) as error:
        case_with("tank-tilt", [probe])
    assert error.value.key == "probes[2].wall" and "set wall = 'tank'" in error.value.allowed
    case_with("tank-tilt", [probe | {"wall": "tank"}])  # Accepted
    assert case_with("tank-tilt", [probe | {"diameter": 0.0}]).probes[2].diameter == 0.0  # A point may stay


def test_the_resolved_case_with_sensors_loads_back(tmp_path):
    from pycpm.case import resolved_toml

    case = case_with("hydrostatic", [{"name": "S", "type": "pressure", "position": [0.0, 0.1], "diameter": 0.01}])
    text = resolved_toml(case)
    assert "diameter = 0.01" in text and "window = 0.0" in text
    (tmp_path / "case.toml").write_text(text)
    assert load_case(tmp_path / "case.toml").case == case


# (a) A wall sensor in hydrostatic water reads rho g d.

SENSORS = [
    {"name": "S_left", "type": "pressure", "position": [0.0, 0.1], "diameter": 0.01},
    {"name": "S_right", "type": "pressure", "position": [0.4, 0.05], "diameter": 0.01, "window": 0.004},
    {"name": "S_floor", "type": "pressure", "position": [0.1, 0.0], "diameter": 0.02},
]
DEPTH = {"S_left": 0.1, "S_right": 0.15, "S_floor": 0.2, "P_bottom": 0.2, "P_mid_depth": 0.1}


def test_hydrostatic_wall_sensors_read_rho_g_depth(tmp_path):
    case = case_with("hydrostatic", SENSORS, particle_spacing=0.01, end_time=0.01, output__probe_interval=0.002)
    summary = Simulation(case, tmp_path).run(progress=False)
    assert summary.status == "completed"
    probes = read_probes(tmp_path)
    for name, depth in DEPTH.items():
        assert probes[name][-1] == pytest.approx(RHO_G * depth, rel=5e-3), name
    # probes_raw.csv: every step and the start, every pressure probe, before the window, to 17 digits.
    names, raw = read_series(tmp_path / "probes_raw.csv")
    assert names == ["time", "P_bottom", "P_mid_depth", "S_left", "S_right", "S_floor"]
    assert len(raw) == summary.steps + 1 and np.allclose(raw[:, 0], np.arange(len(raw)) * 1e-3)
    assert np.abs(raw[0, 1:]).max() < 1e-6  # Before the first step every particle is at atmospheric pressure
    assert probes["S_right"][-1] == pytest.approx(window_mean(raw[:, 0], raw[:, 4], 0.004), rel=1e-9)
    # Its first row after the start: the mean over [0, 2 ms] of a value 0 at t = 0 that jumps to rho g d at 1 ms.
    assert probes["S_right"][1] == pytest.approx(0.25 * raw[0, 4] + 0.5 * raw[1, 4] + 0.25 * raw[2, 4], rel=1e-9)
    stats = json.loads((tmp_path / "summary.json").read_text())["probes"]
    assert set(stats) == {"P_bottom", "P_mid_depth", "S_left", "S_right", "S_floor"}
    assert stats["S_left"]["peak"] == pytest.approx(RHO_G * 0.1, rel=5e-3)
    # probes.csv rows every 2 ms: 0 at t = 0, then the peak; 20 % of it is crossed at 0.4 ms.
    assert stats["S_left"]["impulse_interval"] == pytest.approx([0.0004, 0.01], rel=1e-2)
    assert stats["S_left"]["impulse"] == pytest.approx(stats["S_left"]["peak"] * (0.6 * 0.0016 + 0.008), rel=5e-3)


def test_a_face_reading_on_a_lattice_at_rest_is_the_linear_field_at_its_centre():
    """On particles at rest holding an exact hydrostatic field, any face reads its centre's pressure (3D disc)."""
    case = case_with(
        "hydrostatic-3d",
        [
            {"name": "S_wall", "type": "pressure", "position": [0.0, 0.1, 0.05], "diameter": 0.03},
            {"name": "S_floor", "type": "pressure", "position": [0.1, 0.07, 0.0], "diameter": 0.05},
        ],
        particle_spacing=0.02,
    )
    particles = build_particles(case)
    particles.pressure[:] = case.atmospheric_pressure + RHO_G * (0.2 - particles.position[:, -1])
    probes = Probes(case, MovingWalls(case))
    n = len(particles)
    values = dict(zip(probes.names, probes.read(particles, 0.0, np.ones(n, bool), np.zeros(n, int), np.zeros(n, bool))))
    assert values["S_wall"] == pytest.approx(RHO_G * 0.15, rel=1e-10)
    assert values["S_floor"] == pytest.approx(RHO_G * 0.2, rel=1e-10)


# (b) A sensor on a moving wall moves with it.


def tilted_state(case, t):
    """The tank-tilt particles at time t, all carried rigidly with the tank, holding the pressure of water at rest
    in the world frame under a free surface at the height the turned tank's water has (0.15 cos theta)."""
    particles = build_particles(case)
    motion = MovingWalls(case).of("tank")
    particles.position[:] = motion.kinematics(particles.position, t).position
    angle = math.radians(10.0 * math.sin(math.pi / 4 * t))
    particles.pressure[:] = case.atmospheric_pressure + RHO_G * (0.15 * math.cos(angle) - particles.position[:, 1])
    return particles, angle


def test_a_sensor_on_a_turned_wall_reads_the_pressure_at_its_place_on_the_wall():
    moving = {"name": "S_moving", "type": "pressure", "position": [0.0, 0.05], "diameter": 0.02, "wall": "tank"}
    fixed = {"name": "S_fixed", "type": "pressure", "position": [0.0, 0.05]}  # A point left in place
    case = case_with("tank-tilt", [moving, fixed], particle_spacing=0.01)
    t = 2.0
    particles, angle = tilted_state(case, t)
    n = len(particles)
    values = dict(
        zip(
            [p.name for p in case.probes],
            Probes(case, MovingWalls(case)).read(particles, t, np.ones(n, bool), np.zeros(n, int), np.zeros(n, bool)),
        )
    )
    # The sensor's centre (0, 0.05) in the tank's frame is at (0.2, 0) + R(angle) (-0.2, 0.05) in the world.
    height = -0.2 * math.sin(angle) + 0.05 * math.cos(angle)
    expected = RHO_G * (0.15 * math.cos(angle) - height)
    assert values["S_moving"] == pytest.approx(expected, rel=1e-9)
    assert values["P_left_wall"] == pytest.approx(expected, rel=1e-9)  # The built-in point sensor at its centre
    assert abs(values["S_fixed"] - expected) > 0.2 * expected  # Not moved: 3.5 cm higher, far off


def test_a_sensor_on_a_tilting_tank_reads_hydrostatic_in_the_tank_frame(tmp_path):
    moving = {"name": "S_left", "type": "pressure", "position": [0.0, 0.05], "diameter": 0.01, "wall": "tank"}
    right = {"name": "S_right", "type": "pressure", "position": [0.4, 0.05], "diameter": 0.01, "wall": "tank"}
    end = 0.6
    case = case_with(
        "tank-tilt",
        [moving, right],
        particle_spacing=0.01,
        end_time=end,
        output__probe_interval=0.05,
    )
    summary = Simulation(case, tmp_path).run(progress=False)
    assert summary.status == "completed"
    probes = read_probes(tmp_path)
    angle = math.radians(10.0 * math.sin(math.pi / 4 * end))
    expected = {}
    for name, x in (("S_left", -0.2), ("S_right", 0.2)):
        height = x * math.sin(angle) + 0.05 * math.cos(angle)  # The centre's world height, turned with the tank
        expected[name] = RHO_G * (0.15 * math.cos(angle) - height)
        # The turn's start rocks the first sloshing mode (0.79 s), antisymmetric: +-1.9 % at the walls.
        assert probes[name][-1] == pytest.approx(expected[name], rel=0.025), name
    # Left plus right cancels that mode: rho g (2 x 0.1 m) cos(angle), the depth at the walls in the tank frame
    # (measured +0.34 % at L0 = 0.01 m; the sensors' centres have moved 1.5 cm with the walls by then).
    total = probes["S_left"][-1] + probes["S_right"][-1]
    assert total == pytest.approx(sum(expected.values()), rel=5e-3)


# A restart refills the windows from probes_raw.csv: the continued run is the uninterrupted one, bitwise.


def test_restart_continues_windowed_sensors_bitwise(tmp_path):
    import numba

    from pycpm.parallel import set_threads

    sensor = {"name": "S", "type": "pressure", "position": [0.0, 0.05], "diameter": 0.02, "wall": "tank"}
    sensors = [sensor | {"window": 0.013}, sensor | {"name": "S_point", "diameter": 0.0, "window": 0.004}]
    settings = dict(particle_spacing=0.02, output__probe_interval=0.002, output__checkpoint_interval=0.01)
    before = numba.get_num_threads()
    set_threads(1)
    try:
        whole, half = tmp_path / "whole", tmp_path / "half"
        Simulation(case_with("tank-tilt", sensors, end_time=0.06, **settings), whole).run(progress=False)
        first = Simulation(case_with("tank-tilt", sensors, end_time=0.03, **settings), half).run(progress=False)
        assert first.status == "completed"
        case = case_with("tank-tilt", sensors, end_time=0.06, **settings)
        second = Simulation(case, tmp_path / "elsewhere", restart=half).run(progress=False)
        assert second.status == "completed" and second.steps > first.steps
    finally:
        set_threads(before)
    for name in ("probes.csv", "probes_raw.csv"):
        assert (tmp_path / "elsewhere" / name).read_bytes() == (whole / name).read_bytes(), name
    a, b = (json.loads((d / "summary.json").read_text())["probes"] for d in (whole, tmp_path / "elsewhere"))
    assert a == b


def test_a_fit_with_too_few_or_collinear_particles_is_their_weighted_average():
    """The batched fit keeps the point reading's rule: below full rank (fewer than dim + 1 particles near, or all
    on a line) the weighted average, never an extrapolation; a point with no particle near reads atmospheric."""
    case = load_case("hydrostatic").case
    probes = Probes(case, MovingWalls(case))
    ambient = case.atmospheric_pressure
    point = np.array([[0.4, 0.01]])
    for position in ([[0.395, 0.012]], [[0.395, 0.012], [0.393, 0.011]], [[0.39, 0.01], [0.395, 0.01], [0.398, 0.01]]):
        position = np.asarray(position)
        pressure = ambient + 100.0 + 50.0 * np.arange(len(position))
        distance = np.linalg.norm(position - point, axis=1) / probes.radius
        weight = (1.0 - distance**2) ** 2
        expected = np.sum(weight * pressure) / np.sum(weight)
        assert probes._point_fits(position, pressure, point)[0] == pytest.approx(expected, rel=1e-14)
    far = np.array([[0.2, 0.1]])
    assert probes._point_fits(far, np.array([ambient + 5.0]), point)[0] == ambient
    # Three particles off a line: the plane through them, read at the point.
    position = np.array([[0.396, 0.008], [0.398, 0.014], [0.392, 0.012]])
    pressure = ambient + 3.0 + 2.0e4 * (position[:, 0] - 0.4) - 7.0e4 * (position[:, 1] - 0.01)
    assert probes._point_fits(position, pressure, point)[0] == pytest.approx(ambient + 3.0, abs=1e-8)
