"""What a run writes as it goes, as observers of the time loop: probe series, snapshots, checkpoints, progress.

The loop (:meth:`pycpm.simulation.Simulation.run`) calls every observer's ``observe`` at each state it
reaches (the start, and after every step), ``after_step`` after every step, and ``close`` at the end,
failed or not; ``next_time`` is the next simulated time an observer wants a state at, so that steps land
on it. None of them is part of the time step.
"""

import math
import shutil
import sys
import time
from pathlib import Path

from tqdm import tqdm

from pycpm import checkpoint
from pycpm.case import resolved_toml
from pycpm.io.probe_file import RAW_FILE_NAME, ProbeFile
from pycpm.io.vtk import SnapshotWriter


def _due(t: float, target: float) -> bool:
    """Whether time ``t`` has reached ``target``, up to round-off of the accumulated steps."""
    return t >= target - 1e-12 * max(1.0, target)


class Observer:
    """An output of the run; every hook does nothing unless an output overrides it."""

    def next_time(self) -> float:
        return math.inf

    def observe(self, simulation) -> None:
        pass

    def after_step(self, simulation, dt: float) -> None:
        pass

    def close(self) -> None:
        pass


class ProbeOutput(Observer):
    """``probes.csv`` every ``output.probe_interval`` and ``probes_raw.csv`` (the pressure probes' values) every
    state; a continued run appends to the series of the run it continues (copied here when that was elsewhere)."""

    def __init__(self, simulation, restart: Path | None):
        out, plan, probes = simulation.output, simulation.schedule, simulation.probes
        if restart is not None and restart.resolve() != out.resolve():
            for series in ("probes.csv", RAW_FILE_NAME):
                if (restart / series).is_file():
                    shutil.copyfile(restart / series, out / series)
        self._plan = plan
        self._interval = simulation.case.output.probe_interval
        self._file = ProbeFile(out / "probes.csv", probes.names, resume_before=plan.next_probe if restart else None)
        self._raw = None  # Every state's pressure-probe values, before the window; a restart refills the windows
        if probes.pressure_names:
            self._raw = ProbeFile(
                out / RAW_FILE_NAME,
                probes.pressure_names,
                resume_before=simulation.time if restart else None,
                digits=17,
            )
            if restart:
                probes.restore(*self._raw.kept_rows())

    def next_time(self) -> float:
        return self._plan.next_probe

    def observe(self, simulation) -> None:
        probes, particles, t = simulation.probes, simulation.particles, simulation.time
        flags = simulation.flags()
        sampled = probes.sample(particles, t, flags[0])
        if self._raw is not None:
            self._raw.write(t, sampled)
        if _due(t, self._plan.next_probe):
            self._file.write(t, probes.read(particles, t, *flags, sampled))
            self._plan.next_probe = self._interval * (math.floor(t / self._interval + 1e-9) + 1)

    def close(self) -> None:
        self._file.close()
        if self._raw is not None:
            self._raw.close()


class SnapshotOutput(Observer):
    """A VTK snapshot every ``output.snapshot_interval`` (``snapshots/particles.pvd``; over MPI processes a
    ``.pvtu`` of one piece per process)."""

    def __init__(self, simulation):
        case, plan = simulation.case, simulation.schedule
        self._plan = plan
        self._interval = case.output.snapshot_interval
        self.writer = SnapshotWriter(simulation.output / "snapshots", case.atmospheric_pressure, plan.snapshots)

    def next_time(self) -> float:
        return self._plan.next_snapshot

    def observe(self, simulation) -> None:
        if _due(simulation.time, self._plan.next_snapshot):
            processes = getattr(simulation.stepper, "processes", 1)  # Over MPI processes: pycpm.ranks
            if processes > 1:
                write = simulation.stepper.write_pieces
                self.writer.write_parallel(simulation.particles, simulation.time, processes, write)
            else:
                self.writer.write(simulation.particles, simulation.time)
            self._plan.next_snapshot += self._interval


class CheckpointOutput(Observer):
    """``checkpoint.npz`` every ``output.checkpoint_interval`` of simulated time, and on :meth:`save`."""

    def __init__(self, simulation, snapshots: SnapshotOutput, started: float):
        self._simulation = simulation
        self._snapshots = snapshots
        self._started = started

    def after_step(self, simulation, dt: float) -> None:
        plan = simulation.schedule
        if _due(simulation.time, plan.next_checkpoint):
            plan.next_checkpoint += simulation.case.output.checkpoint_interval
            self.save()

    def save(self) -> None:
        """Write the run's whole state now, its wall time so far included."""
        simulation = self._simulation
        plan = simulation.schedule
        saved = plan.wall_time_s
        plan.wall_time_s = saved + time.perf_counter() - self._started
        plan.snapshots = list(self._snapshots.writer.written)
        checkpoint.save(simulation.output, resolved_toml(simulation.case), simulation.stepper, plan)
        plan.wall_time_s = saved


class Progress(Observer):
    """A progress bar on a terminal (``show``), else a line every 30 s of wall time."""

    def __init__(self, simulation, show: bool, started: float):
        self._show = show
        self._started = started
        self._first_step = simulation.stepper.steps
        self._last_log = time.perf_counter()
        self._bar = tqdm(
            total=simulation.case.end_time, initial=simulation.time, unit="s", disable=not show, bar_format=_BAR
        )

    def after_step(self, simulation, dt: float) -> None:
        self._bar.update(dt)
        steps = simulation.stepper.steps
        rate = (steps - self._first_step) / max(time.perf_counter() - self._started, 1e-9)
        self._bar.set_postfix_str(f"step {steps}, dt {dt:.2e} s, {rate:.1f} steps/s", refresh=False)
        if not self._show and time.perf_counter() - self._last_log > 30.0:
            self._last_log = time.perf_counter()
            self._log(simulation, dt, rate)

    def _log(self, simulation, dt: float, rate: float) -> None:
        elapsed = time.perf_counter() - self._started
        end, t = simulation.case.end_time, simulation.time
        remaining = (end - t) / max(t, 1e-12) * elapsed
        print(
            f"t = {t:.4f} s of {end:g} s, step {simulation.stepper.steps}, dt = {dt:.3e} s, "
            f"{rate:.1f} steps/s, ETA {remaining:.0f} s",
            flush=True,
        )

    def close(self) -> None:
        self._bar.close()


_BAR = "{l_bar}{bar}| {n:.4f}/{total:.4f} s [{elapsed}<{remaining}, {postfix}]"


def standard_outputs(simulation, restart: Path | None, progress: bool | None, started: float) -> list[Observer]:
    """The outputs of every run, in the order they act: probes, snapshots, checkpoints, progress."""
    probes = ProbeOutput(simulation, restart)
    snapshots = SnapshotOutput(simulation)
    show = sys.stdout.isatty() if progress is None else progress
    return [probes, snapshots, CheckpointOutput(simulation, snapshots, started), Progress(simulation, show, started)]
