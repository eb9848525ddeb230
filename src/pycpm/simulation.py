"""The time loop: steps, the checks after each, the outputs that observe it (pycpm.outputs), the summary and
failure handling."""

import json
import math
import resource
import signal
import sys
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pycpm import checkpoint
from pycpm.case import CaseError, resolved_toml
from pycpm.case.schema import Case
from pycpm.checkpoint import Schedule
from pycpm.generation.builder import build_particles
from pycpm.generation.walls import encloses, opens
from pycpm.io.atomic import write_text
from pycpm.io.probe_file import read_series
from pycpm.linalg import SolverError
from pycpm.particles import Kind
from pycpm.physics.integration import STEPS_PER_POCKET_PERIOD
from pycpm.outputs import standard_outputs
from pycpm.probes import Probes, pulse_statistics
from pycpm.stepping import stepper_for

#: A step below this fraction of the initial stable step is a collapsed time step.
TIME_STEP_FLOOR = 1e-4


class SimulationFailure(RuntimeError):
    """The run stopped on a numerical failure; the message says which and where."""


@dataclass
class RunSummary:
    status: str
    reason: str
    steps: int
    simulated_time: float
    wall_time_s: float
    particles: dict
    solver: str
    time_solver_s: float
    time_other_s: float
    peak_memory_mb: float
    max_density_error: float
    max_unfitted_fraction: float
    removed_particles: int  # Fluid particles that left an open domain (Simulation._leave)
    vented_air_particles: int  # Air particles that left an open tank's walls (Simulation._vent)
    pocket_limited_steps: int  # Steps whose length an air pocket's natural period set (Simulation._time_step)
    trapped_gas_steps: int  # Steps with a closed void holding its gas (Simulation._count_trapped_gas)
    trapped_gas_gauge: list | None  # The least and largest gauge pressure of such a void over those steps [Pa]
    cavitation_steps: int  # Steps in which liquid was raised to its vapour pressure (Simulation._count_cavitation)
    warnings: list = field(default_factory=list)
    probes: dict = field(default_factory=dict)  # Each pressure probe's peak, its time and impulse (probes.csv)
    processes: list = field(default_factory=list)  # Over MPI processes: each one's particles and seconds (pycpm.ranks)


class Simulation:
    """A case run into an output folder (its files: README, "Command line")."""

    def __init__(
        self, case: Case, output: Path, solver: str | None = None, restart: Path | None = None, make_stepper=stepper_for
    ):
        """A new run of ``case``, or with ``restart`` (a run's output folder) the continuation of that run;
        ``make_stepper(case, particles, solver)``: its stepper (a run over MPI processes: :mod:`pycpm.ranks`)."""
        self.case = case
        self.output = Path(output)
        resumed = None if restart is None else _read_checkpoint(Path(restart), case)
        self.particles = build_particles(case) if resumed is None else resumed.particles
        self.stepper = make_stepper(case, self.particles, solver)
        if resumed is not None:
            resumed.restore(self.stepper)
        self.schedule = (
            Schedule(0.0, 0.0, case.output.checkpoint_interval, [], 0.0, 0.0, [], 0.0)
            if resumed is None
            else resumed.schedule
        )
        self.probes = Probes(case, self.stepper.walls)
        self.warnings: list[str] = self.schedule.warnings
        self._restart = None if restart is None else Path(restart)
        self._compressible = self.stepper.model.per_fluid("compressible").astype(bool)
        # Open: no closed container, or a wall with a way out (a polyline, a box with an open face, an open mesh)
        walls, spacing = case.walls, case.particle_spacing
        self._open = not any(encloses(w, spacing) for w in walls) or any(opens(w, spacing) for w in walls)
        solid = self.particles.kind != Kind.FLUID
        # Fixed walls (or none): one box for the whole run; moving walls: their box at each check.
        self._fixed_bounds = None if self.stepper.walls else self._box(solid if solid.any() else ~solid)

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.stepper.time

    def run(self, progress: bool | None = None, on_step=None) -> RunSummary:
        """Run (or go on running) to the end time; ``on_step(simulation)``, if given, is called after every step.

        The outputs (pycpm.outputs) observe the loop. SIGINT and SIGTERM end the run after the
        current step, with a checkpoint and the status ``interrupted``; a second SIGINT stops at
        once (files stay whole, the last checkpoint stays the restartable state).
        """
        case, out, plan = self.case, self.output, self.schedule
        out.mkdir(parents=True, exist_ok=True)
        write_text(out / "case.toml", resolved_toml(case))
        started = time.perf_counter()
        observers = standard_outputs(self, self._restart, progress, started)
        status, reason = "completed", ""
        initial_step = self.stepper.stable_time_step()
        stop = _StopRequests()
        try:
            with stop:
                while True:
                    for observer in observers:
                        observer.observe(self)
                    if self.time >= case.end_time * (1 - 1e-12):
                        break
                    requested = stop.requested or getattr(self.stepper, "stop_requested", None)  # pycpm.ranks
                    if requested:
                        status = "interrupted"
                        reason = f"stopped by {requested} after the step to t = {self.time:.6g} s"
                        break
                    dt = self._time_step(min([case.end_time] + [o.next_time() for o in observers]))
                    self._step(dt, initial_step, on_step)
                    for observer in observers:
                        observer.after_step(self, dt)
            observers[2].save()  # Completed or stopped between steps: restartable
        except (SimulationFailure, SolverError) as failure:
            status, reason = "failed", f"{failure}; the last checkpoint in {out} holds the last good state"
        except KeyboardInterrupt:
            status, reason = "interrupted", "interrupted during a step; the last checkpoint holds the last whole state"
        finally:
            for observer in observers:
                observer.close()
        summary = RunSummary(
            status=status,
            reason=reason,
            steps=self.stepper.steps,
            simulated_time=self.time,
            wall_time_s=plan.wall_time_s + time.perf_counter() - started,
            particles=self.particles.counts_by_kind(),
            removed_particles=plan.removed,
            vented_air_particles=plan.vented,
            pocket_limited_steps=plan.pocket_limited,
            trapped_gas_steps=plan.trapped_steps,
            trapped_gas_gauge=None if plan.trapped_gauge is None else list(plan.trapped_gauge),
            cavitation_steps=plan.cavitation_steps,
            solver=self.stepper.solver.name,
            time_solver_s=self.stepper.times.solver,
            time_other_s=self.stepper.times.other,
            peak_memory_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            max_density_error=plan.max_density_error,
            max_unfitted_fraction=plan.max_unfitted_fraction,
            warnings=self.warnings + self._removal_warnings() + self._fallback_warnings(),
            probes=self._pressure_peaks(),
            processes=getattr(self.stepper, "per_process", list)(),
        )
        write_text(out / "summary.json", json.dumps(summary.__dict__, indent=2) + "\n")
        return summary

    def _pressure_peaks(self) -> dict:
        """Each pressure probe's peak, its time and its impulse (:func:`pycpm.probes.pulse_statistics`), over
        the whole of probes.csv (the rows a restart continued too)."""
        names, rows = read_series(self.output / "probes.csv")
        return {
            name: pulse_statistics(rows[:, 0], rows[:, names.index(name)])
            for name in self.probes.pressure_names
            if name in names
        }

    def _step(self, dt: float, initial_step: float, on_step) -> None:
        """One step of ``dt`` with the checks around it: a collapsed step, the state after it, the run's maxima."""
        self._check_fixed_step()
        if dt < TIME_STEP_FLOOR * initial_step:
            raise SimulationFailure(
                f"time step collapsed to {dt:.3g} s at t = {self.time:.6g} s (floor "
                f"{TIME_STEP_FLOOR * initial_step:.3g} s): velocities grew without bound"
            )
        self.stepper.step(dt)
        self._check_state()
        if on_step is not None:
            on_step(self)
        plan, diagnostics = self.schedule, self.stepper.diagnostics
        plan.max_density_error = max(plan.max_density_error, diagnostics.density_error)
        plan.max_unfitted_fraction = max(plan.max_unfitted_fraction, diagnostics.unfitted_fraction)
        self._count_trapped_gas(diagnostics.trapped_gauge)
        self._count_cavitation(diagnostics.cavitating)

    def _count_cavitation(self, particles: int) -> None:
        """Count a step in which the solve's floor raised liquid to its vapour pressure; say so at the first."""
        if not particles:
            return
        plan = self.schedule
        plan.cavitation_steps += 1
        if plan.cavitation_steps == 1:
            print(
                f"pycpm: note: at t = {self.time:.4g} s the pressure of {particles} liquid particles fell below their "
                "vapour pressure and was raised to it (cavitation); the steps with such particles are counted in "
                "summary.json",
                file=sys.stderr,
            )

    def _count_trapped_gas(self, gauge: tuple[float, float] | None) -> None:
        """Count a step with a trapped void (physics.trapped_gas) and its pressures; say so at the first."""
        if gauge is None:
            return
        plan = self.schedule
        plan.trapped_steps += 1
        low, high = gauge if plan.trapped_gauge is None else plan.trapped_gauge
        plan.trapped_gauge = (min(low, gauge[0]), max(high, gauge[1]))
        if plan.trapped_steps == 1:
            print(
                f"pycpm: note: from t = {self.time:.4g} s a closed void holds the gas it closed over (gauge "
                f"{gauge[1]:.3g} Pa); the steps with one and their pressures are in summary.json",
                file=sys.stderr,
            )

    def _time_step(self, target: float) -> float:
        """The fixed step, or the stable step shortened so that whole steps reach ``target``; a step that an air
        pocket's period sets is counted, and said once (:meth:`_say_pocket_limit`)."""
        if self.case.time_step.fixed is not None:
            return min(self.case.time_step.fixed, self.case.end_time - self.time)
        bounds = self.stepper.time_step_bounds()
        stable = min(bounds.values())
        remaining = target - self.time
        steps = max(1, math.ceil(remaining / stable - 1e-9))
        if bounds.get("air pocket") == stable and steps > 1:  # Not where the next output time is nearer
            self._say_pocket_limit(bounds)
        return remaining / steps

    def _say_pocket_limit(self, bounds: dict[str, float]) -> None:
        """Count a step whose length an air pocket's natural period sets; say so at the first."""
        plan = self.schedule
        plan.pocket_limited += 1
        if plan.pocket_limited == 1:
            others = min(value for name, value in bounds.items() if name != "air pocket")
            print(
                f"pycpm: note: from t = {self.time:.4g} s an air pocket's natural period sets the time step: "
                f"{bounds['air pocket']:.3g} s, {STEPS_PER_POCKET_PERIOD} steps a period of "
                f"{bounds['air pocket'] * STEPS_PER_POCKET_PERIOD:.3g} s (without it: {others:.3g} s); the steps "
                "it sets are counted in summary.json",
                file=sys.stderr,
            )

    def _check_fixed_step(self) -> None:
        """Warn when a fixed step exceeds the stable step, naming the bound it exceeds: the first time, and again
        each time it exceeds it at least twice as far as last warned (the flow grows faster under a fixed step)."""
        fixed, plan = self.case.time_step.fixed, self.schedule
        if fixed is None:
            return
        bounds = self.stepper.time_step_bounds()
        name = min(bounds, key=bounds.get)
        stable = bounds[name]
        ratio = fixed / stable
        if ratio <= 1.0 or ratio < 2.0 * plan.fixed_step_ratio:
            return
        why = {
            "courant": f"Eq. (13): the CFL number there is {self.case.time_step.cfl * ratio:.2f}",
            "rest": "Eq. (13) at rest, C_max sqrt(L0 / |g|)",
            "viscosity": "the viscous bound L0^2 / (8 nu)",
            "time_step.max": "time_step.max",
            "air pocket": f"{STEPS_PER_POCKET_PERIOD} steps in an air pocket's natural period of "
            f"{stable * STEPS_PER_POCKET_PERIOD:.3g} s",
        }[name]
        again = (
            f", {ratio:.3g} times the stable step (last warned: {plan.fixed_step_ratio:.3g})"
            if plan.fixed_step_ratio
            else ""
        )
        message = f"time_step.fixed = {fixed:g} s exceeds the stable step {stable:.3g} s at t = {self.time:.4g} s"
        message += f"{again}: {why}"
        plan.fixed_step_ratio = ratio
        self.warnings.append(message)
        print(f"pycpm: warning: {message}", file=sys.stderr)

    def flags(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wet flags, fluid-neighbour counts and surface flags of the last step (before the first:
        all wet, all in bulk, no surface known)."""
        diagnostics, n = self.stepper.diagnostics, len(self.particles)
        if len(diagnostics.wet) == n:
            return diagnostics.wet, diagnostics.fluid_neighbours, diagnostics.surface
        return np.ones(n, bool), np.full(n, self.particles.dimensions + 1), np.zeros(n, bool)

    def _box(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box of the particles ``rows`` now, widened by its own size, upwards (the last axis) by three
        times its height: a run-up jet out of an open tank may rise well above it and fall back."""
        position = self.particles.position[rows]
        low, high = position.min(axis=0), position.max(axis=0)
        size = np.maximum(high - low, self.case.particle_spacing)
        high = high + size
        high[-1] += 2 * size[-1]
        return low - size, high

    def _domain_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Where fluid may be: the walls' box now (they may move), widened by its size; with no wall, the
        initial fluid's (:meth:`_leave` says what happens to fluid beyond it)."""
        if self._fixed_bounds is not None:
            return self._fixed_bounds
        return self._box(self.particles.kind != Kind.FLUID)

    def _leave(self, outside: np.ndarray, low: np.ndarray, high: np.ndarray) -> None:
        """Fluid particles ``outside`` the domain ``[low, high]``: out of an open tank (a box wall with open faces,
        a polyline wall, or no walls) they are spray that left it, taken out of the run and counted; out of a
        tank of closed boxes only they crossed a wall, a failure. Which face a particle left by is not known
        here: fluid that crossed a wall of an open tank is counted as spray."""
        p, plan = self.particles, self.schedule
        where = np.round(p.position[np.flatnonzero(outside)[0]], 4).tolist()
        if outside.sum() == p.count(Kind.FLUID):
            raise SimulationFailure(f"all the fluid left the domain by t = {self.time:.6g} s (one particle at {where})")
        if not self._open:
            raise SimulationFailure(
                f"{outside.sum()} fluid particles left the closed tank at t = {self.time:.6g} s (one at {where}, "
                f"domain {np.round(low, 4).tolist()} to {np.round(high, 4).tolist()}); try a smaller time_step.cfl"
            )
        if plan.removed == 0:
            print(
                f"pycpm: warning: fluid left the domain at t = {self.time:.6g} s (one particle at {where}); "
                "particles that leave it are taken out of the run and counted in summary.json",
                file=sys.stderr,
            )
        plan.removed += int(outside.sum())
        plan.removed_mass += float(p.mass[outside].sum())
        self.stepper.remove(outside)

    def _vent(self) -> None:
        """Air that has left the box of an open tank's wall particles by more than L0 / 2 has gone into the
        atmosphere (whose pressure the air's open top already takes, :func:`pycpm.physics.air.open_space`): it is
        taken out of the run and counted. Left in, such particles, of the air's density, are flung by
        pressure differences of a pascal (1 Pa over L0 = 5 mm is 170 m/s^2) and shrink the step."""
        if not self._open or not self._compressible.any():
            return
        p = self.particles
        air = (p.kind == Kind.FLUID) & self._compressible[p.fluid]
        walls = p.position[p.kind == Kind.WALL]
        if not air.any() or not len(walls):
            return
        margin = 0.5 * self.case.particle_spacing
        low, high = walls.min(axis=0) - margin, walls.max(axis=0) + margin
        out = air & np.any((p.position < low) | (p.position > high), axis=1)
        if out.any() and out.sum() < p.count(Kind.FLUID):
            self.schedule.vented += int(out.sum())
            self.stepper.remove(out)

    def _fallback_warnings(self) -> list[str]:
        """The run's note on the systems that the ``auto`` solver's AMG failed on (linalg.solvers.Auto), if any."""
        fallbacks = getattr(self.stepper.solver, "fallbacks", 0)
        if not fallbacks:
            return []
        return [
            f"AMG failed on {fallbacks} pressure systems of this run (since its start or restart); "
            "the direct solver took them"
        ]

    def _removal_warnings(self) -> list[str]:
        """The run's note on fluid taken out of it (:meth:`_leave`), if any."""
        plan = self.schedule
        if plan.removed == 0:
            return []
        remaining = float(self.particles.mass[self.particles.kind == Kind.FLUID].sum())
        share = plan.removed_mass / (plan.removed_mass + remaining)
        return [
            f"{plan.removed} fluid particles ({100 * share:.3g} % of the fluid's mass) left the domain through its "
            "open faces and were taken out of the run"
        ]

    def _check_state(self) -> None:
        p = self.particles
        fluid = p.kind == Kind.FLUID
        for name in ("position", "velocity", "pressure"):
            values = getattr(p, name)
            if not np.all(np.isfinite(values)):
                raise SimulationFailure(
                    f"{name} became NaN or inf at t = {self.time:.6g} s "
                    f"(step {self.stepper.steps}); try a smaller time_step.cfl"
                )
        vacuum = fluid & (p.pressure <= 0.0)
        if vacuum.any():  # Air only: a liquid's pressure is kept at or above its vapour pressure
            where = p.position[np.flatnonzero(vacuum)[0]]
            raise SimulationFailure(
                f"{vacuum.sum()} fluid particles reached zero absolute pressure at t = {self.time:.6g} s "
                f"(one at {np.round(where, 4).tolist()}): a vacuum the model cannot represent (air expanded into it; "
                "a liquid cavitates at its vapour pressure first); try a smaller time step or a gentler excitation"
            )
        low, high = self._domain_bounds()
        outside = fluid & np.any((p.position < low) | (p.position > high), axis=1)
        if outside.any():
            self._leave(outside, low, high)
        self._vent()
        unfitted, limit = self.stepper.diagnostics.unfitted_fraction, self.case.numerics.max_unfitted_fraction
        if unfitted > limit:
            raise SimulationFailure(
                f"{100 * unfitted:.1f} % of the fluid particles were interior with only a first-order or no Taylor "
                f"fit at t = {self.time:.6g} s (numerics.max_unfitted_fraction = {limit:g}): the particle "
                "distribution is disordered; try a smaller time_step.cfl or a larger numerics.shifting"
            )


def _read_checkpoint(directory: Path, case: Case) -> checkpoint.Checkpoint:
    """The checkpoint in ``directory``, refused (CaseError) if unreadable or of another case (end_time may differ)."""
    try:
        saved = checkpoint.load(directory)
    except (OSError, ValueError, KeyError) as error:
        raise CaseError(
            "--restart", str(directory), f"must be a run folder with a readable {checkpoint.FILE_NAME} ({error})"
        )
    theirs, ours = (tomllib.loads(text) for text in (saved.case_toml, resolved_toml(case)))
    for data in (theirs, ours):
        data.pop("end_time")
        data.get("output", {}).pop("directory", None)
    if theirs != ours:
        differing = sorted(k for k in theirs.keys() | ours.keys() if theirs.get(k) != ours.get(k))
        raise CaseError(
            "--restart",
            str(directory),
            f"holds a checkpoint of another case: {', '.join(differing)} differ (only end_time may change)",
        )
    if saved.particles.dimensions != case.dimensions:
        raise CaseError("--restart", str(directory), "holds a checkpoint of another dimension")
    return saved


class SignalScope:
    """While active (in the main thread), SIGINT and SIGTERM go to :meth:`_handle`; the previous handlers come back
    after."""

    def __init__(self):
        self._previous = {}

    def _handle(self, number, frame):
        raise NotImplementedError

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for number in (signal.SIGINT, signal.SIGTERM):
                self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *exc):
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        return False


class _StopRequests(SignalScope):
    """While active, SIGINT and SIGTERM ask the loop to stop after the current step; a second SIGINT stops at once."""

    def __init__(self):
        super().__init__()
        self.requested: str | None = None

    def _handle(self, number, frame):
        if self.requested is not None and number == signal.SIGINT:
            raise KeyboardInterrupt
        self.requested = signal.Signals(number).name
        print(f"pycpm: {self.requested}: stopping after this step (SIGINT again to stop at once)", file=sys.stderr)
