"""Bad case files: exit status 2, a message naming the key, and never a traceback."""

import copy
import subprocess
import sys

import pytest
import tomli_w

from pycpm.case import load_case
from pycpm.cli import main

BASE = {
    "name": "check",
    "dimensions": 2,
    "particle_spacing": 0.01,
    "end_time": 0.1,
    "gravity": [0.0, -9.81],
    "fluids": {"water": {"density": 1000.0, "viscosity": 0.001}},
    "regions": [{"fluid": "water", "box": [[0.0, 0.0], [0.1, 0.1]]}],
    "walls": [{"name": "tank", "box": [[0.0, 0.0], [0.2, 0.2]], "open": ["top"]}],
    "motions": {"shake": {"type": "translation", "axis": "x", "amplitude": 0.01, "omega": 2.0}},
    "probes": [{"name": "P1", "type": "pressure", "position": [0.2, 0.01]}],
}


def _edit(path, value):
    case = copy.deepcopy(BASE)
    target = case
    for key in path[:-1]:
        target = target[key]
    if value is _DELETE:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return case


_DELETE = object()

# (description, edited case, key that the message must name, a word of what is allowed)
ERRORS = [
    ("unknown top-level key", _edit(["partcle_spacing"], 0.01), "partcle_spacing", "particle_spacing"),
    ("unknown nested key", _edit(["fluids", "water", "densty"], 1.0), "fluids.water.densty", "density"),
    ("unknown motion key", _edit(["motions", "shake", "amplitud"], 1.0), "motions.shake.amplitud", "amplitude"),
    ("wrong type", _edit(["particle_spacing"], "fine"), "particle_spacing", "number"),
    ("wrong type in a list", _edit(["gravity"], [0.0, "down"]), "gravity[1]", "number"),
    ("negative spacing", _edit(["particle_spacing"], -0.01), "particle_spacing", "greater than 0"),
    ("zero end time", _edit(["end_time"], 0.0), "end_time", "greater than 0"),
    ("cfl above one", _edit(["time_step"], {"cfl": 1.5}), "time_step.cfl", "less than or equal to 1"),
    ("nan value", _edit(["end_time"], float("nan")), "end_time", "finite"),
    ("missing key", _edit(["end_time"], _DELETE), "end_time", "required"),
    ("undefined fluid", _edit(["regions", 0, "fluid"], "oil"), "regions[0].fluid", "water"),
    ("undefined motion", _edit(["walls", 0, "motion"], "sway"), "walls[0].motion", "shake"),
    ("bad motion type", _edit(["motions", "shake", "type"], "wobble"), "motions.shake", "translation"),
    ("duplicate probe", _edit(["probes"], BASE["probes"] * 2), "probes[1].name", "unique"),
    ("3D face in 2D", _edit(["walls", 0, "open"], ["z+"]), "walls[0].open", "3D key"),
    ("3D vector in 2D", _edit(["gravity"], [0.0, 0.0, -9.81]), "gravity", "2 components"),
    ("3D axis in 2D", _edit(["motions", "shake", "axis"], "z"), "motions.shake.axis", "3D key"),
    ("inverted box", _edit(["regions", 0, "box"], [[0.1, 0.0], [0.0, 0.1]]), "regions[0].box", "below"),
    ("box and polygon", _edit(["regions", 0, "polygon"], [[0, 0], [1, 0], [0, 1]]), "regions[0]", "exactly one"),
    (
        "self-intersecting polygon",
        _edit(["regions", 0], {"fluid": "water", "polygon": [[0, 0], [0.1, 0.1], [0.1, 0], [0, 0.1]]}),
        "regions[0].polygon",
        "intersect",
    ),
    (
        "front with position",
        _edit(["probes", 0], {"name": "F", "type": "front", "position": [0.1]}),
        "probes[0].position",
        "no position",
    ),
    (
        "elevation position length",
        _edit(["probes", 0], {"name": "E", "type": "elevation", "position": [0.1, 0.1]}),
        "probes[0].position",
        "1 component",
    ),
    ("probe on unknown wall", _edit(["probes", 0, "wall"], "flap"), "probes[0].wall", "tank"),
    ("surface blend into the bulk", _edit(["numerics"], {"surface_blend": 0.6}), "numerics.surface_blend", "0.75"),
    (
        "surface blend into a 3D bulk",
        {
            **_edit(["numerics"], {"surface_blend": 0.8}),
            "dimensions": 3,
            "gravity": [0.0, 0.0, -9.81],
            "regions": [{"fluid": "water", "box": [[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]]}],
            "walls": [{"name": "tank", "box": [[0.0, 0.0, 0.0], [0.2, 0.2, 0.2]], "open": ["top"]}],
            "probes": [],
        },
        "numerics.surface_blend",
        "0.95",
    ),
    ("trapped gas without air", _edit(["numerics"], {"trapped_gas": True}), "numerics.trapped_gas", "compressible"),
    (
        "trapped gas of two gammas",
        {
            **_edit(["numerics"], {"trapped_gas": True}),
            "fluids": BASE["fluids"]
            | {
                "air": {"density": 1.2, "viscosity": 2e-5, "compressible": True, "gamma": 1.4},
                "gas": {"density": 1.8, "viscosity": 2e-5, "compressible": True, "gamma": 1.3},
            },
        },
        "numerics.trapped_gas",
        "one gamma",
    ),
    (
        "stop before start",
        _edit(["motions", "shake"], BASE["motions"]["shake"] | {"start": 2.0, "stop": 1.0}),
        "motions.shake.stop",
        "greater than start",
    ),
]


def _run(tmp_path, case, *extra):
    path = tmp_path / "case.toml"
    path.write_text(tomli_w.dumps(case), encoding="utf-8")
    return main(["run", str(path), "--out", str(tmp_path / "out"), *extra])


@pytest.mark.parametrize("description, case, key, allowed", ERRORS, ids=[e[0] for e in ERRORS])
def test_bad_case_exits_2_naming_the_key(tmp_path, capsys, description, case, key, allowed):
    assert _run(tmp_path, case) == 2
    message = capsys.readouterr().err
    assert f"key '{key}'" in message
    assert allowed in message
    assert "Traceback" not in message
    assert message.count("\n") == 1  # One paragraph
    assert not (tmp_path / "out").exists()  # Nothing started


def test_valid_base_case_runs(tmp_path):
    assert _run(tmp_path, BASE) == 0


def test_toml_syntax_error(tmp_path, capsys):
    path = tmp_path / "broken.toml"
    path.write_text("name = \n", encoding="utf-8")
    assert main(["run", str(path)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_non_utf8_file(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    assert main(["run", str(path)]) == 2
    assert "UTF-8" in capsys.readouterr().err


def test_a_folder_named_as_a_built_in_case_does_not_hide_it(tmp_path, monkeypatch):
    # A run's output folder in the working directory (pycpm run NAME --out NAME) is not a case file.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "hydrostatic").mkdir()
    assert load_case("hydrostatic").case.name == "hydrostatic"


def test_unknown_case_name(capsys):
    assert main(["run", "no-such-case"]) == 2
    assert "dam-break" in capsys.readouterr().err


@pytest.mark.parametrize(
    "override, key",
    [
        ("particle_spacing=-1", "particle_spacing"),
        ("probes.P9.position=[0.1,0.1]", "--set"),
        ("end_time", "--set"),
        ("end_time=none", "end_time"),
    ],
)
def test_bad_override(tmp_path, capsys, override, key):
    assert _run(tmp_path, BASE, "--set", override) == 2
    assert f"key '{key}'" in capsys.readouterr().err


def test_bad_thread_count(tmp_path, capsys):
    assert _run(tmp_path, BASE, "--threads", "0") == 2
    assert "--threads" in capsys.readouterr().err


def test_no_traceback_from_the_console_command(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(tomli_w.dumps(_edit(["particle_spacing"], "fine")), encoding="utf-8")
    result = subprocess.run([sys.executable, "-m", "pycpm.cli", "run", str(path)], capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "particle_spacing" in result.stderr
