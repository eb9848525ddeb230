"""Short regression runs of the built-in cases: run, reduce to a record, compare with the stored record.

Used by ``tests/test_regression.py`` and ``tests/reference/regenerate.py`` (see README.md here). Only
the public API: ``pycpm.load_case``, ``pycpm.Simulation``, ``pycpm.read_probes``, the run folder's
``summary.json`` and ``checkpoint.npz`` (read with NumPy).
"""

import json
import math
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import pycpm

REFERENCE_DIR = Path(__file__).resolve().parent

#: Relative tolerance of every figure (statistics and probe samples), against the figure's scale.
TOLERANCE = 1e-6

#: Overrides of each built-in case: coarse, a few hundred steps at most, about 2-15 s each (one thread).
#: A case added to src/pycpm/cases needs an entry here and a reference (``regenerate.py NAME``).
OVERRIDES = {
    "air-pocket": ["particle_spacing=0.01", "time_step.fixed=0.001", "end_time=0.3"],
    "air-water-hydrostatic": ["particle_spacing=0.005", "end_time=0.15"],
    "dam-break": ["particle_spacing=0.01", "end_time=0.35"],  # Through the far-wall impact (t = 0.21 s)
    "dam-break-3d": ["particle_spacing=0.02", "end_time=0.25"],  # Through the far-wall impact
    "hydrostatic": ["particle_spacing=0.005", "end_time=0.2"],
    "hydrostatic-3d": ["particle_spacing=0.02", "end_time=0.4"],
    "hydrostatic-chamfered": ["particle_spacing=0.02", "end_time=0.2"],
    "hydrostatic-cylinder": ["particle_spacing=0.02", "end_time=0.2"],
    "lobovsky-dam-break": ["particle_spacing=0.025", "end_time=0.5"],  # Through the first impact (t = 0.45 s)
    "seawall": ["particle_spacing=0.02", "time_step.max=0.004", "end_time=0.3"],
    "sloshing-2d": ["particle_spacing=0.01", "end_time=0.8"],
    "sloshing-3d": ["particle_spacing=0.02", "time_step.fixed=0.002", "end_time=0.2"],
    "sloshing-3d-prismatic": ["particle_spacing=0.02", "time_step.fixed=0.002", "end_time=0.2"],
    "sloshing-cylinder": ["particle_spacing=0.02", "end_time=0.3"],
    "sloshing-long": ["particle_spacing=0.01", "end_time=0.6"],
    "sloshing-modes-3d": ["particle_spacing=0.02", "end_time=0.2"],
    "sloshing-release": ["particle_spacing=0.01", "end_time=0.4"],
    "spheric-dam-break-3d": ["particle_spacing=0.05", "end_time=0.1"],
    "tank-acceleration": ["particle_spacing=0.005", "end_time=0.4"],
    "tank-tilt": ["particle_spacing=0.005", "end_time=0.5"],
    "u-tube-air": ["particle_spacing=0.01", "end_time=0.15"],
    "u-tube-air-open": ["particle_spacing=0.01", "end_time=0.15"],
    "wave-flume": ["particle_spacing=0.02", "end_time=0.8"],
}

#: Kind codes of ``particles.kind`` in checkpoint.npz (checked against summary.json's counts).
KINDS = ("fluid", "wall", "dummy")
GRAVITY = 9.81
WATER_DENSITY = 1000.0


def builtin_cases() -> list[str]:
    """The names of the built-in cases (the TOML files shipped in the package's ``cases`` folder)."""
    return sorted(path.stem for path in (Path(pycpm.__file__).parent / "cases").glob("*.toml"))


def reference_path(name: str) -> Path:
    return REFERENCE_DIR / f"{name}.json"


def referenced_cases() -> list[str]:
    return sorted(path.stem for path in REFERENCE_DIR.glob("*.json"))


def load_reference(name: str) -> dict | None:
    path = reference_path(name)
    return json.loads(path.read_text()) if path.is_file() else None


def save_reference(name: str, record: dict) -> Path:
    path = reference_path(name)
    path.write_text(json.dumps(record, indent=1) + "\n")
    return path


def one_thread() -> None:
    """Run the kernels (Numba) and MKL on one thread: the runs are then bitwise repeatable."""
    try:
        from pycpm.parallel import set_threads
    except ImportError:  # Moved: set the libraries directly
        import numba
        from threadpoolctl import threadpool_limits

        numba.set_num_threads(1)
        threadpool_limits(1)
    else:
        set_threads(1)


def source_commit() -> str:
    """The commit of the pycpm sources that run, with ``+dirty`` when they differ from it."""
    source = Path(pycpm.__file__).resolve().parent

    def git(*args):
        return subprocess.run(["git", *args], cwd=source, capture_output=True, text=True, check=True).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def run_case(name: str, directory: Path | None = None) -> dict:
    """Run ``name`` with its :data:`OVERRIDES` (into ``directory``, or a temporary folder) and reduce it to a record."""
    if name not in OVERRIDES:
        raise KeyError(f"no regression settings for the case {name!r}: add it to OVERRIDES in {__file__}")
    if directory is None:
        with tempfile.TemporaryDirectory(prefix=f"regression-{name}-") as temporary:
            return run_case(name, Path(temporary))
    overrides = list(OVERRIDES[name])
    case = pycpm.load_case(name, overrides).case
    end = case.end_time
    # One snapshot at the start and one at the end (the step is shortened to land on snapshot times,
    # so this is part of the configuration and fixed here).
    case = pycpm.load_case(name, overrides + [f"output.snapshot_interval={end!r}"]).case
    summary = pycpm.Simulation(case, directory).run(progress=False)
    return record_of(case, name, overrides, directory, summary.wall_time_s)


def record_of(case, name: str, overrides: list[str], directory: Path, wall_time: float) -> dict:
    summary = json.loads((directory / "summary.json").read_text())
    with np.load(directory / "checkpoint.npz", allow_pickle=False) as archive:
        state = {key: archive[key] for key in archive.files if key.startswith("particles.")}
        meta = json.loads(archive["meta"].tobytes().decode("utf-8")) if "meta" in archive.files else {}
    kind = state["particles.kind"]
    counts = {k: int(np.count_nonzero(kind == code)) for code, k in enumerate(KINDS)}
    if counts != {k: summary["particles"].get(k, 0) for k in KINDS} or len(kind) != sum(counts.values()):
        raise AssertionError(f"kind codes {KINDS} do not match summary.json's counts {summary['particles']}")
    groups = {k: kind == code for code, k in enumerate(KINDS)}
    fluids = np.unique(state["particles.fluid"][kind == 0])
    fluid_names = _find(meta, "fluid_names") or []
    if len(fluids) > 1 and len(fluid_names) < len(fluids):
        raise AssertionError(f"checkpoint.npz names no fluids for the fluid indices {fluids.tolist()}")
    if len(fluid_names) > 1:  # Water and air: each fluid apart too
        for index, fluid in enumerate(fluid_names):
            groups[f"fluid.{fluid}"] = (kind == 0) & (state["particles.fluid"] == index)
    position = state["particles.position"]
    speed = np.linalg.norm(state["particles.velocity"], axis=1)
    gauge = state["particles.pressure"] - case.atmospheric_pressure
    density = state["particles.density"]
    statistics = {}
    for group, rows in groups.items():
        figures = {"count": int(rows.sum())}
        if rows.any():
            figures |= {"speed_mean": speed[rows].mean(), "speed_max": speed[rows].max()}
            figures |= {f"gauge_pressure_{f}": getattr(np, f)(gauge[rows]) for f in ("mean", "min", "max")}
            figures |= {f"density_{f}": getattr(np, f)(density[rows]) for f in ("mean", "min", "max")}
            for axis, label in enumerate("xyz"[: position.shape[1]]):
                figures |= {f"{label}_{f}": getattr(np, f)(position[rows, axis]) for f in ("mean", "min", "max")}
        statistics[group] = {key: float(value) if key != "count" else value for key, value in figures.items()}
    probes = pycpm.read_probes(directory)
    return {
        "case": name,
        "overrides": overrides,
        "commit": source_commit(),
        "wall_time_s": round(wall_time, 1),
        "summary": {
            "status": summary["status"],
            "steps": summary["steps"],
            "simulated_time": summary["simulated_time"],
            "particles": summary["particles"],
            "max_density_error": summary["max_density_error"],
            "max_unfitted_fraction": summary["max_unfitted_fraction"],
        },
        "scales": scales(case),
        "probe_types": probe_types(case),
        "statistics": statistics,
        "probes": {key: [float(v) for v in np.asarray(values)] for key, values in probes.items()},
    }


def _find(tree, key: str):
    """The value of ``key`` anywhere in a JSON tree (the checkpoint's metadata), or None."""
    if isinstance(tree, dict):
        if key in tree:
            return tree[key]
        tree = list(tree.values())
    if isinstance(tree, list):
        for item in tree:
            found = _find(item, key)
            if found is not None:
                return found
    return None


def scales(case) -> dict:
    """The smallest magnitude each kind of figure is measured against (round-off near zero is no change)."""
    spacing = case.particle_spacing
    return {
        "length": spacing,
        "speed": math.sqrt(GRAVITY * spacing),
        "pressure": WATER_DENSITY * GRAVITY * spacing,
        "density": 1.0,
        "fraction": 1e-3,
    }


def probe_types(case) -> dict:
    types = {}
    for probe in case.probes:
        absolute = getattr(probe, "absolute", False)
        types[probe.name] = "absolute_pressure" if probe.type == "pressure" and absolute else probe.type
    return types


def _scale_of(key: str, scales: dict) -> float:
    if "pressure" in key:
        return scales["pressure"]
    if "speed" in key:
        return scales["speed"]
    if "density_error" in key or "fraction" in key:
        return scales["fraction"]
    if "density" in key:
        return scales["density"]
    if key.split("_")[0] in ("x", "y", "z"):
        return scales["length"]
    return 0.0  # Relative to the figure itself (simulated time)


def _same(old, new, scale: float) -> bool:
    if isinstance(old, float) and isinstance(new, float) and math.isnan(old) and math.isnan(new):
        return True
    return abs(new - old) <= TOLERANCE * max(abs(old), scale)


def differences(old: dict, new: dict) -> tuple[list[str], list[str]]:
    """Two lists of lines, ``figure: old -> new``: the figures beyond :data:`TOLERANCE` and those changed within it."""
    beyond, within = [], []

    def note(label, a, b, scale):
        if a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
            return
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a, b))
        exact = not numeric or (isinstance(a, int) and isinstance(b, int))
        if exact or not _same(float(a), float(b), scale):
            relative = ""
            if numeric and a:
                relative = f" ({(b - a) / abs(a):+.2e} relative)"
            beyond.append(f"{label}: {a!r} -> {b!r}{relative}")
        else:
            within.append(f"{label}: {a!r} -> {b!r}")

    for key in ("overrides",):
        note(key, old.get(key), new.get(key), 0.0)
    scales = old.get("scales", new["scales"])
    for key in sorted(set(old.get("summary", {})) | set(new["summary"])):
        a, b = old.get("summary", {}).get(key), new["summary"].get(key)
        note(f"summary.{key}", a, b, _scale_of(key, scales))
    for group in sorted(set(old.get("statistics", {})) | set(new["statistics"])):
        a, b = old.get("statistics", {}).get(group, {}), new["statistics"].get(group, {})
        for key in sorted(set(a) | set(b)):
            note(f"statistics.{group}.{key}", a.get(key), b.get(key), _scale_of(key, scales))
    old_probes, new_probes = old.get("probes", {}), new["probes"]
    for key in sorted(set(old_probes) | set(new_probes)):
        if key not in old_probes or key not in new_probes:
            beyond.append(f"probes.{key}: {'missing' if key not in new_probes else 'new'} series")
            continue
        a, b = np.asarray(old_probes[key], float), np.asarray(new_probes[key], float)
        if a.shape != b.shape:
            beyond.append(f"probes.{key}: {a.size} samples -> {b.size}")
            continue
        kind = new.get("probe_types", {}).get(key, "time" if key == "time" else "")
        magnitude = np.nanmax(np.abs(a)) if np.isfinite(a).any() else 0.0
        floors = {"pressure": scales["pressure"], "elevation": scales["length"], "front": scales["length"]}
        floor = floors.get(kind, 0.0)
        if kind == "absolute_pressure":  # Its scale is the gauge signal's, not the atmosphere's
            magnitude = np.nanmax(np.abs(a - np.nanmedian(a))) if np.isfinite(a).any() else 0.0
            floor = scales["pressure"]
        scale = max(magnitude, floor)
        nan_differs = np.isnan(a) != np.isnan(b)
        both = ~np.isnan(a) & ~np.isnan(b)
        error = np.where(both, np.abs(b - a), 0.0)
        changed = nan_differs | (error > 0)
        if not changed.any():
            continue
        worst = int(np.argmax(np.where(nan_differs, np.inf, error)))
        times = new_probes.get("time", range(a.size))
        where = f"t = {times[worst]:.6g}" if "time" in new_probes else f"sample {worst}"
        line = (
            f"probes.{key}: {int(changed.sum())} of {a.size} samples changed, largest at {where}: "
            f"{a[worst]!r} -> {b[worst]!r} (scale {scale:.4g})"
        )
        (beyond if nan_differs.any() or (error > TOLERANCE * scale).any() else within).append(line)
    return beyond, within
