"""Checkpoints: the whole state of a run in one NumPy archive, written atomically.

``DIR/checkpoint.npz`` holds every particle array, the stepper's clock, step count,
timers, last-step diagnostics and the operators its next viscous term reuses, and the
time loop's schedule (next probe, snapshot and checkpoint times, snapshots written),
with the resolved case it belongs to. A run restarted from it takes exactly the steps
the uninterrupted run would have taken: with one thread the probe series are bitwise
identical (``tests/test_checkpoint.py``). The archive is written to a temporary file
beside it and renamed over it, so a kill at any moment leaves the previous checkpoint
or the new one, never a part.
"""

import json
import os
import tempfile
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from pycpm.particles import ParticleSet
from pycpm.physics.step import TimeStepper

FILE_NAME = "checkpoint.npz"
_PARTICLE_ARRAYS = [f.name for f in fields(ParticleSet) if f.type is np.ndarray]


@dataclass
class Schedule:
    """What the time loop has done and will do next, in simulated time."""

    next_probe: float
    next_snapshot: float
    next_checkpoint: float
    snapshots: list  # [(file name, time)] written so far
    max_density_error: float
    max_unfitted_fraction: float
    warnings: list
    wall_time_s: float  # Wall time of the run so far, over all its restarts
    removed: int = 0  # Fluid particles that left an open domain and were taken out of the run
    removed_mass: float = 0.0  # Their mass [kg, or kg/m in 2D]
    vented: int = 0  # Air particles that left an open tank's walls into the atmosphere (Simulation._vent)
    pocket_limited: int = 0  # Steps whose length an air pocket's natural period set (Simulation._time_step)
    trapped_steps: int = 0  # Steps with a trapped void (Simulation._count_trapped_gas)
    trapped_gauge: tuple | None = None  # Least and largest gauge pressure of a trapped void over those steps [Pa]
    cavitation_steps: int = 0  # Steps in which liquid was raised to its vapour pressure (Simulation._count_cavitation)
    fixed_step_ratio: float = 0.0  # Largest time_step.fixed / stable step warned of (Simulation._check_fixed_step)


def save(directory: Path, case_toml: str, stepper: TimeStepper, schedule: Schedule) -> Path:
    """Write the state of ``stepper`` and the loop's ``schedule`` to ``directory/checkpoint.npz``."""
    p = stepper.particles
    arrays = {f"particles.{name}": getattr(p, name) for name in _PARTICLE_ARRAYS}
    stepped, values = stepper.state()
    arrays |= {f"stepper.{name}": value for name, value in stepped.items()}
    meta = {
        "case": case_toml,
        "fluid_names": list(p.fluid_names),
        "wall_names": list(p.wall_names),
        "stepper": values,
        "schedule": schedule.__dict__,
    }
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
    directory = Path(directory)
    handle, temporary = tempfile.mkstemp(dir=directory, prefix=".checkpoint.", suffix=".npz")
    try:
        with os.fdopen(handle, "wb") as stream:
            np.savez(stream, **arrays)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, directory / FILE_NAME)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return directory / FILE_NAME


@dataclass(frozen=True)
class Checkpoint:
    case_toml: str
    particles: ParticleSet
    schedule: Schedule
    _archive: dict
    _meta: dict

    def restore(self, stepper: TimeStepper) -> None:
        """Put the saved clock, counters, diagnostics and viscous operators into ``stepper`` (built on
        ``self.particles``)."""
        archive = self._archive
        for name in ("position", "velocity", "normal"):  # The stepper placed moving walls at t = 0
            getattr(stepper.particles, name)[...] = archive[f"particles.{name}"]
        prefix = "stepper."
        stepper.restore(
            {key[len(prefix) :]: value for key, value in archive.items() if key.startswith(prefix)},
            self._meta["stepper"],
        )


def load(directory: Path) -> Checkpoint:
    """Read ``directory/checkpoint.npz``; OSError or ValueError if it is missing or unreadable."""
    with np.load(Path(directory) / FILE_NAME, allow_pickle=False) as data:
        archive = {key: data[key] for key in data.files}
    meta = json.loads(archive.pop("meta").tobytes().decode("utf-8"))
    if not {"divergence_relaxation", "liquid_height"} <= meta.get("stepper", {}).keys():
        raise ValueError("a checkpoint of an older format, without the stepper's full state: run the case anew")
    particles = ParticleSet(
        **{name: archive[f"particles.{name}"].copy() for name in _PARTICLE_ARRAYS},  # The archive stays as saved
        fluid_names=tuple(meta["fluid_names"]),
        wall_names=tuple(meta["wall_names"]),
    )
    schedule = Schedule(**meta["schedule"])
    schedule.snapshots = [tuple(s) for s in schedule.snapshots]
    return Checkpoint(meta["case"], particles, schedule, archive, meta)
