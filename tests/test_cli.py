"""The command line and the output folder of `pycpm run` (initial state)."""

import json
import tomllib
import xml.etree.ElementTree as ElementTree

from pathlib import Path

import matplotlib.image
import numpy as np
import PIL.Image
import pytest

from pycpm.case import builtin_cases, load_case, resolved_toml, validate_case
from pycpm.generation.builder import build_particles
from pycpm.cli import main
from pycpm.io.vtk import read_snapshot


def test_cases_lists_builtin_cases(capsys):
    assert main(["cases"]) == 0
    out = capsys.readouterr().out
    for name in ("dam-break", "hydrostatic"):
        assert name in out


#: Cases whose tanks are too large for the spacings below (SPHERIC Test 2's 3.22 m tank: 1.5e6 particles at 0.01 m).
COARSER = {"spheric-dam-break-3d": 0.05}


@pytest.mark.parametrize("name", sorted(builtin_cases()))
def test_every_builtin_case_builds_at_coarse_resolution(name):
    loaded = load_case(name, [f"particle_spacing={COARSER.get(name, 0.01)}"])
    particles = build_particles(loaded.case)
    assert particles.count(0) > 0


def test_run_writes_the_output_folder(tmp_path, capsys):
    out = tmp_path / "run"
    overrides = ["--set", "particle_spacing=0.01", "--set", "end_time=0.05", "--set", "output.snapshot_interval=0.025"]
    assert main(["run", "dam-break", "--out", str(out), *overrides, "--threads", "1", "--solver", "superlu"]) == 0
    resolved = tomllib.loads((out / "case.toml").read_text())
    assert resolved["particle_spacing"] == 0.01
    assert resolved["atmospheric_pressure"] == 101300.0  # Defaults are filled in
    assert resolved["time_step"]["cfl"] == 0.2
    summary = json.loads((out / "summary.json").read_text())
    assert summary["particles"]["fluid"] == 10 * 20
    assert summary["status"] == "completed"
    assert summary["simulated_time"] == pytest.approx(0.05)
    for key in ("steps", "wall_time_s", "solver", "time_solver_s", "time_other_s", "peak_memory_mb"):
        assert key in summary
    assert "max_density_error" in summary
    assert 0.0 <= summary["max_unfitted_fraction"] < 0.1  # The collapsing column keeps its second-order fits
    probes = np.genfromtxt(out / "probes.csv", delimiter=",", names=True)
    assert probes.dtype.names == ("time", "front", "column_height", "P_far_wall")
    np.testing.assert_allclose(probes["time"], np.arange(51) * 0.001, atol=1e-12)
    index = ElementTree.parse(out / "snapshots" / "particles.pvd").getroot()
    files = [d.get("file") for d in index.iter("DataSet")]
    assert files == ["particles_000000.vtu", "particles_000001.vtu", "particles_000002.vtu"]
    arrays = read_snapshot(out / "snapshots" / files[0])
    n = sum(summary["particles"].values())
    assert arrays["points"].shape == (n, 3)
    assert {"pressure", "velocity", "density", "kind"} <= set(arrays)
    assert np.all(arrays["pressure"] == 0.0)  # Gauge pressure at rest, before any step
    assert np.all(arrays["density"] == 1000.0)
    image = matplotlib.image.imread(out / "particles.png")
    assert image.shape[0] > 100 and image.shape[1] > 100
    assert not list(out.rglob("*.tmp*"))  # No temporary file left behind


def test_resolved_case_loads_back_to_the_same_case(tmp_path):
    loaded = load_case("dam-break", ["end_time=0.25", "probes.P_far_wall.position=[0.4, 0.02]"])
    path = tmp_path / "case.toml"
    path.write_text(resolved_toml(loaded.case))
    again = load_case(path)
    assert again.case == loaded.case
    assert again.case.end_time == 0.25
    assert next(p for p in again.case.probes if p.name == "P_far_wall").position == [0.4, 0.02]


def test_overrides_by_name_index_and_alias():
    case = load_case(
        "dam-break",
        [
            "probe.front.name=surge",
            "regions.0.box=[[0.0, 0.0], [0.05, 0.1]]",
            "walls.tank.open=['top', 'x-']",  # The far wall (x+) holds the wall sensor
            "description=quick",
        ],
    ).case
    assert case.probes[0].name == "surge"
    assert case.regions[0].box == [[0.0, 0.0], [0.05, 0.1]]
    assert case.walls[0].open == ["top", "x-"]
    assert case.description == "quick"


def test_an_override_of_none_restores_the_default():
    assert load_case("dam-break").case.numerics.surface_blend == 0.75
    assert load_case("dam-break", ["numerics.surface_blend=none"]).case.numerics.surface_blend is None
    assert load_case("dam-break", ["time_step.max=none"]).case.time_step.max is None
    assert load_case("dam-break", ["description='none'"]).case.description == "none"


def test_case_accepts_every_documented_example_key():
    """The example of the core issue's case file, all keys at once, 2D and its 3D analogue."""
    example = {
        "name": "dam-break",
        "dimensions": 2,
        "particle_spacing": 0.005,
        "end_time": 1.0,
        "gravity": [0.0, -9.81],
        "atmospheric_pressure": 101300.0,
        "time_step": {"cfl": 0.2, "max": 0.001},
        "fluids": {
            "water": {"density": 1000.0, "viscosity": 0.001},
            "air": {"density": 1.204, "viscosity": 1.983e-5, "compressible": True, "gamma": 1.4},
        },
        "regions": [
            {"fluid": "water", "box": [[0.0, 0.0], [0.146, 0.292]]},
            {"fluid": "water", "polygon": [[0, 0], [0.8, 0], [0.8, 0.205], [0, 0.195]]},
        ],
        "walls": [
            {"name": "tank", "box": [[0.0, 0.0], [0.584, 0.4]], "open": ["y+"], "motion": "shake"},
            {"name": "slope", "polyline": [[0.3, 0.0], [0.5, 0.1]]},
        ],
        "motions": {
            "shake": {
                "type": "translation",
                "axis": "x",
                "amplitude": 0.002,
                "omega": 5.0,
                "phase": 0.0,
                "start": 0.0,
                "stop": 1.25,
            }
        },
        "probes": [
            {"name": "P1", "type": "pressure", "position": [0.584, 0.016]},
            {"name": "G1", "type": "elevation", "position": [0.3]},
            {"name": "F", "type": "front"},
        ],
        "output": {"probe_interval": 0.001, "snapshot_interval": 0.02},
    }
    assert validate_case(example).dimensions == 2
    three = example | {
        "dimensions": 3,
        "gravity": [0.0, 0.0, -9.81],
        "regions": [{"fluid": "water", "box": [[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]]}],
        "walls": [{"name": "tank", "box": [[0.0, 0.0, 0.0], [0.5, 0.3, 0.4]], "open": ["z+"], "motion": "roll"}],
        "motions": {
            "roll": {
                "type": "rotation",
                "pivot": [0.25, 0.15, 0.0],
                "roll": {"amplitude": 3.0, "omega": 5.969},
                "pitch": {"amplitude": 3.0, "omega": 5.969},
            }
        },
        "probes": [
            {"name": "P1", "type": "pressure", "position": [0.5, 0.15, 0.05], "wall": "tank"},
            {"name": "G1", "type": "elevation", "position": [0.1, 0.1]},
        ],
    }
    assert validate_case(three).dimensions == 3


def test_fixed_step_beyond_eq13_warns(tmp_path, capsys):
    out = tmp_path / "run"
    overrides = ["particle_spacing=0.01", "end_time=0.1", "time_step.fixed=0.05"]
    # At rest the stable step of Eq. (13) is bounded by C sqrt(L0 / g) = 6.4 ms.
    assert main(["run", "hydrostatic", "--out", str(out), *sum([["--set", o] for o in overrides], [])]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert any("exceeds the stable step" in w for w in summary["warnings"])
    assert "warning" in capsys.readouterr().err


def test_a_fixed_step_warns_again_each_time_it_exceeds_the_stable_step_twice_as_far(tmp_path):
    # The collapsing column speeds up under a fixed 3 ms step at L0 = 0.01 m: past the case's CFL 0.2 near t = 0.04 s
    # (the warning gives it to two digits), twice that near 0.08 s.
    out = tmp_path / "run"
    overrides = ["particle_spacing=0.01", "time_step.max=none", "time_step.fixed=0.003", "end_time=0.15"]
    assert main(["run", "dam-break", "--out", str(out), *sum([["--set", o] for o in overrides], [])]) == 0
    warned = [w for w in json.loads((out / "summary.json").read_text())["warnings"] if w.startswith("time_step.fixed")]
    cfl = [float(w.rsplit("CFL number there is ", 1)[1]) for w in warned]
    assert len(cfl) == 2 and 0.2 <= cfl[0] < 0.25 and cfl[1] >= 2 * cfl[0]
    assert "times the stable step (last warned: " in warned[1]


@pytest.mark.parametrize("name", sorted(builtin_cases()))
def test_plot_writes_probe_figures_a_snapshot_and_an_animation(name, tmp_path, capsys):
    """Every built-in case, run briefly at a coarse spacing, gives its figures and a valid animation."""
    out = tmp_path / "run"
    sets = ["--set", f"particle_spacing={COARSER.get(name, 0.02)}", "--set", "end_time=0.03"]
    sets += ["--set", "output.snapshot_interval=0.005"]
    sets += ["--set", "output.probe_interval=0.005"]
    assert main(["run", name, "--out", str(out), "--threads", "1", *sets]) == 0
    capsys.readouterr()
    assert main(["plot", str(out)]) == 0
    written = capsys.readouterr().out.split()
    kinds = {p["type"] for p in load_case(name).case.model_dump()["probes"]}
    expected = {f"{kind}.png" for kind in kinds} | {"particles.png", "animation.gif"}
    assert {Path(p).name for p in written} == expected
    for image in expected - {"animation.gif"}:
        pixels = matplotlib.image.imread(out / "plots" / image)
        assert pixels.shape[0] > 100 and pixels.std() > 0  # A real picture, not a blank
    with PIL.Image.open(out / "plots" / "animation.gif") as gif:
        assert gif.n_frames == 7  # Snapshots at t = 0, 0.005, ..., 0.03


def test_plot_refuses_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    assert "DIR" in capsys.readouterr().err


def test_validate_writes_a_report_with_checks_and_figure(tmp_path, capsys):
    assert main(["validate", "tank-acceleration", "--resolution", "coarse", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "| tank-acceleration | coarse | PASS |" in report
    assert "surface slope / (a/g) - 1" in report and "![tank-acceleration](tank-acceleration.png)" in report
    assert (tmp_path / "tank-acceleration.png").is_file()
    assert main(["validate"]) == 2 and "--all" in capsys.readouterr().err


def test_python_api_parameter_study(tmp_path):
    """The README's scripting example: load, change, run, read probes as arrays."""
    import pycpm

    fronts = {}
    for spacing in (0.02, 0.01):
        case = pycpm.load_case("dam-break", [f"particle_spacing={spacing}", "end_time=0.05"]).case
        summary = pycpm.Simulation(case, tmp_path / str(spacing)).run(progress=False)
        probes = pycpm.read_probes(tmp_path / str(spacing))
        assert summary.status == "completed" and set(probes) == {"time", "front", "column_height", "P_far_wall"}
        fronts[spacing] = probes["front"][-1]
    assert all(0.1 < front < 0.2 for front in fronts.values())  # The front has left the column (a = 0.1 m)
