"""A run over MPI processes (``mpiexec -n N pycpm run``): rank 0 runs the one-process time loop on a gathered copy
of the particles; every rank steps its own block (:mod:`pycpm.decomposition`).

Rank 0 runs :class:`~pycpm.simulation.Simulation` as one process does, with a :class:`GatheredStepper` as its
stepper. Each call of the loop that changes the particles (a step, taking out fluid that left an open tank, putting
a checkpoint back) is broadcast as a command to the other ranks, and every rank carries it out on its
:class:`~pycpm.decomposition.DecomposedTimeStepper` (:func:`follow`). After it, every rank sends its owned
particles' state to rank 0, which then holds the whole run's particles, rows in the order of their numbers, as one
process would. The rest of the loop runs on rank 0 alone, on that copy: the time step's bounds, the checks after
each step, probes, checkpoints and the summary; of a snapshot, rank 0 writes the parallel file and the index, and
every rank writes its own particles as its piece (a ``snapshot`` command). So the output folder is a one-process
run's (its snapshots a ``.pvtu`` of pieces), and a checkpoint written by any number of processes restarts on any
number, one included. The cost of this: rank 0 holds
the whole run's particle arrays beside its block, and each step every particle's state travels to it.

Stopping and failing:

- SIGINT or SIGTERM on rank 0 ends the run after the current step, with a checkpoint, as in one process. On another
  rank the signal reaches rank 0 with that step's state and has the same effect, once (a launcher that signals
  every rank gives one stop, not rank 0's "second SIGINT"). (Open MPI's ``mpiexec`` turns Ctrl-C into SIGTERM to
  every rank, and kills them a few seconds later.)
- A failure that rank 0's checks find (NaN, zero absolute pressure, a collapsed step), or a solver failure (which
  every rank meets in the same collective call), ends every rank. The summary says why, and the last checkpoint
  and the probes are kept.
- An error on one rank alone ends all of them (``MPI_Abort``), after the message.
"""

import resource
import signal
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from pycpm.case import CaseError
from pycpm.case.schema import Case
from pycpm.decomposition import DecomposedTimeStepper, NotDecomposable
from pycpm.io.vtk import write_piece
from pycpm.linalg import SolverError
from pycpm.motion import MovingWalls
from pycpm.neighbours import NeighbourList
from pycpm.particles import ParticleSet
from pycpm.physics.step import DIAGNOSTIC_ARRAYS, StepDiagnostics, TimeStepper
from pycpm.simulation import RunSummary, SignalScope, Simulation
from pycpm.stepping import model_of

ROOT = 0
#: What a step changes in a particle, gathered on rank 0 after each command (the rest stays as built).
_GATHERED = ("position", "velocity", "pressure", "density", "normal", "mass")


def run(case: Case, output: Path, solver_name: str, restart: Path | None, comm) -> tuple[Simulation, RunSummary]:
    """Rank 0: the run of ``case`` over the processes of ``comm`` into ``output`` (or continued from ``restart``),
    the other ranks following it; returns rank 0's simulation and summary, (None, None) on the others."""
    if comm.rank != ROOT:
        follow(case, solver_name, comm)
        return None, None
    stepper = None

    def gathered(case: Case, particles: ParticleSet, solver_name: str) -> GatheredStepper:
        nonlocal stepper
        stepper = GatheredStepper(_Rank(case, solver_name, comm), particles)
        stepper.start()  # Known to the handlers below before its first command
        return stepper

    try:
        try:
            simulation = Simulation(case, output, solver_name, restart, make_stepper=gathered)
        except NotDecomposable as reason:
            raise CaseError("processes", comm.size, str(reason)) from None
        return simulation, simulation.run()
    except BaseException:
        if stepper is not None and stepper.in_command:  # The others are inside that command's collective calls
            traceback.print_exc()
            comm.Abort(1)
        raise
    finally:
        if stepper is not None and stepper.in_command:
            print("pycpm: interrupted during a step: ending every process", file=sys.stderr, flush=True)
            comm.Abort(130)
        comm.bcast(("stop", None), root=ROOT)


def follow(case: Case, solver_name: str, comm) -> None:
    """A rank other than 0: carry out rank 0's commands until it says stop."""
    rank = _Rank(case, solver_name, comm)
    with _PassedSignals(rank):
        while True:
            name, argument = comm.bcast(None, root=ROOT)
            if name == "stop":
                return
            try:
                rank.carry_out(name, argument)
            except (SolverError, NotDecomposable):
                continue  # Rank 0 met it in the same collective call and ends the run
            except BaseException:
                print(f"pycpm: error on rank {comm.rank}:", file=sys.stderr)
                traceback.print_exc()
                sys.stderr.flush()
                comm.Abort(1)


def _of_local(name: str, doc: str | None = None) -> property:
    """A read-only attribute of :class:`GatheredStepper` that is its rank-0 block stepper's ``name``."""
    return property(lambda self: getattr(self.local, name), doc=doc or f"Rank 0's block stepper's ``{name}``.")


class GatheredStepper:
    """On rank 0, the stepper of a :class:`~pycpm.simulation.Simulation` run over the processes of ``rank.comm``:
    what :class:`~pycpm.physics.step.TimeStepper` offers the time loop, on ``particles`` (the whole run's, kept up to
    date from every rank after each command)."""

    def __init__(self, rank: "_Rank", particles: ParticleSet):
        self._rank = rank
        self.particles = particles
        particles.ident = np.arange(len(particles))
        self.in_command = False  # Between a command's broadcast and the end of its gather
        self.diagnostics = StepDiagnostics()
        self.stop_requested: str | None = None  # A signal another rank received: the loop stops after the step

    def start(self) -> None:
        """Every rank builds its block's stepper from the whole run's particles."""
        self._command("start", self.particles)

    @property
    def local(self) -> DecomposedTimeStepper:
        """Rank 0's own block's stepper."""
        return self._rank.stepper

    model = _of_local("model")
    walls = _of_local("walls")
    solver = _of_local("solver")
    times = _of_local("times", "Rank 0's seconds in the solve and in the rest (every rank's: :meth:`per_process`).")
    steps = _of_local("steps")
    time = _of_local("time")

    # The bounds of the whole run's velocities, as one process takes them (from particles, model, diagnostics)
    time_step_bounds = TimeStepper.time_step_bounds
    stable_time_step = TimeStepper.stable_time_step

    def step(self, dt: float) -> None:
        self._command("step", dt)

    def remove(self, leaving: np.ndarray) -> None:
        """Take the rows ``leaving`` of the whole run's particles out, on every rank."""
        self._command("remove", self.particles.ident[leaving], leaving)

    def state(self) -> tuple[dict, dict]:
        """:meth:`TimeStepper.state` of the whole run, as one process would write it: the diagnostics by particle
        from the gathered copy, the viscous operators gathered from their owners, the plain values from rank 0
        (whose diagnostics are the totals over the ranks)."""
        arrays = {f"diagnostics.{name}": getattr(self.diagnostics, name) for name in DIAGNOSTIC_ARRAYS}
        pieces = self._command("operators")
        if pieces[0] is not None:  # After the first step
            arrays |= self._whole_operators(pieces)
        return arrays, self.local.plain_state()

    def _whole_operators(self, pieces: list[dict]) -> dict:
        """The ranks' owned rows of the viscous operators joined into the whole run's, rows and neighbours numbered
        as its particles' rows."""
        p = self.particles
        joined = {name: np.concatenate([piece[name] for piece in pieces]) for name in pieces[0]}
        renumber = np.full(int(p.ident.max()) + 1, -1)
        renumber[p.ident] = np.arange(len(p))
        offsets = np.concatenate([[0], np.cumsum(joined["counts"])])
        rows = np.argsort(renumber[joined["ident"]])  # Every particle is one rank's: row k of the whole is row k
        whole, pairs = NeighbourList(offsets, joined["indices"], self.local.radius).select(rows, renumber)
        return {
            "viscous.offsets": whole.offsets,
            "viscous.indices": whole.indices,
            "viscous.gradient": joined["gradient"][pairs],
            "viscous.laplacian": joined["laplacian"][pairs],
            "viscous.fit_order": joined["fit_order"][rows],
        }

    def restore(self, arrays: dict, values: dict) -> None:
        """Put a checkpoint's state back on every rank: the particles as ``self.particles`` now hold them (the
        checkpoint's) and :meth:`DecomposedTimeStepper.restore` of ``arrays`` and ``values``."""
        p = self.particles
        self._command("restore", (p.position, p.velocity, p.normal, arrays, values))

    @property
    def processes(self) -> int:
        """The number of processes the run is over."""
        return self._rank.comm.size

    def write_pieces(self, folder: Path) -> None:
        """Every rank writes its owned particles as ``folder/rank_K.vtu`` (a snapshot's pieces)."""
        self._command("snapshot", str(folder))

    def per_process(self) -> list[dict]:
        """Each rank's particles (owned, held), repartitions and seconds (:meth:`_Rank.figures`)."""
        if self.in_command:  # Interrupted inside a command: the other ranks cannot answer
            return []
        return self._command("figures")

    def _command(self, name: str, argument=None, leaving: np.ndarray | None = None):
        """Broadcast command ``name``, carry it out here, and take every rank's gathered state (or figures)."""
        self.in_command = True
        self._rank.comm.bcast((name, argument), root=ROOT)
        try:
            pieces = self._rank.carry_out(name, argument)
        except (SolverError, NotDecomposable):
            self.in_command = False  # Every rank met it in the same collective call: they wait for the next command
            raise
        self.in_command = False
        if name in ("figures", "operators", "snapshot"):
            return pieces
        if leaving is not None:
            self.particles.remove(leaving)
        self._take(pieces)

    def _take(self, pieces: list[dict]) -> None:
        """Every rank's owned state into the whole run's particles and diagnostics; another rank's signal kept as
        :attr:`stop_requested` (the time loop stops after this step, as for its own)."""
        p, d = self.particles, self.local.diagnostics
        arrays = {name: np.zeros(len(p), getattr(d, name).dtype) for name in DIAGNOSTIC_ARRAYS}
        for piece in pieces:
            rows = np.searchsorted(p.ident, piece["ident"])  # This rank's rows
            for name in _GATHERED:
                getattr(p, name)[rows] = piece[name]
            for name in DIAGNOSTIC_ARRAYS:
                arrays[name][rows] = piece[f"diagnostics.{name}"]
        if not self.steps:  # Before the first step no flags are known, as in one process
            arrays = {name: values[:0] for name, values in arrays.items()}
        self.diagnostics = StepDiagnostics(
            **arrays,
            unknowns=d.unknowns,
            density_error=d.density_error,
            unfitted_fraction=d.unfitted_fraction,
            pocket_period=d.pocket_period,
            cavitating=d.cavitating,
        )
        received = [(rank, piece["signal"]) for rank, piece in enumerate(pieces) if piece["signal"]]
        if received and self.stop_requested is None:
            rank, number = received[0]
            self.stop_requested = f"{signal.Signals(number).name} on rank {rank}"


class _Rank:
    """One rank's part of the run: its block's stepper, how it carries out a command, what it reports to rank 0."""

    def __init__(self, case: Case, solver_name: str, comm):
        self.case, self.solver_name, self.comm = case, solver_name, comm
        self.stepper: DecomposedTimeStepper | None = None
        self.signal = 0  # The last SIGINT or SIGTERM this rank received (rank 0's own go to the time loop)
        self.wait_time = 0.0  # Seconds waiting for the slowest rank after a command
        self.gather_time = 0.0  # Seconds sending the particles' state to rank 0 (not figures or operators)

    def carry_out(self, name: str, argument) -> list[dict] | None:
        """Command ``name`` on this rank's stepper, then every rank's report gathered on rank 0 (None elsewhere)."""
        if name == "start":
            walls = MovingWalls(self.case)
            model = model_of(self.case, argument)
            self.stepper = DecomposedTimeStepper(model, argument, walls, self.solver_name, self.comm)
        elif name == "step":
            self.stepper.step(argument)
        elif name == "remove":
            self.stepper.remove(np.isin(self.stepper.particles.ident, argument))
        elif name == "restore":
            self._restore(*argument)
        elif name == "snapshot":
            piece = Path(argument) / f"rank_{self.comm.rank}"
            write_piece(piece, self.stepper.particles, self.stepper.owned, self.case.atmospheric_pressure)
        started = time.perf_counter()
        self.comm.Barrier()
        waited = time.perf_counter()
        if name == "snapshot":  # Every piece is on disk: nothing to gather
            return None
        if name == "figures":
            return self.comm.gather(self.figures(), root=ROOT)
        if name == "operators":
            return self.comm.gather(self.stepper.owned_operators(), root=ROOT)
        pieces = self.comm.gather(self.state(), root=ROOT)
        self.wait_time += waited - started
        self.gather_time += time.perf_counter() - waited
        return pieces

    def _restore(self, position, velocity, normal, arrays: dict, values: dict) -> None:
        p = self.stepper.particles
        for name, value in (("position", position), ("velocity", velocity), ("normal", normal)):
            getattr(p, name)[...] = value[p.ident]
        self.stepper.restore(arrays, values)

    def state(self) -> dict:
        """The owned particles' numbers, their state that a step changes, their diagnostic flags, the signal."""
        st = self.stepper
        owned = st.owned
        piece = {name: getattr(st.particles, name)[owned] for name in _GATHERED}
        piece["ident"] = st.particles.ident[owned]
        for name in DIAGNOSTIC_ARRAYS:
            values = getattr(st.diagnostics, name)
            known = len(values) == len(owned)  # Before the first step: none
            piece[f"diagnostics.{name}"] = values[owned] if known else np.zeros(int(owned.sum()), values.dtype)
        piece["signal"] = self.signal
        return piece

    def figures(self) -> dict:
        """Particles owned and held, repartitions, seconds (the solve, the rest of the step, halo exchange within
        both, repartitions, waiting for the slowest rank after a command, sending its state to rank 0) and the
        process's peak memory."""
        st = self.stepper
        return {
            "rank": self.comm.rank,
            "owned_particles": int(st.owned.sum()),
            "held_particles": len(st.particles),
            "repartitions": st.repartitions,
            "solve_s": st.times.solver,
            "other_s": st.times.other,
            "halo_exchange_s": st.exchange_time,
            "repartition_s": st.repartition_time,
            "wait_s": self.wait_time,
            "gather_s": self.gather_time,
            "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        }


class _PassedSignals(SignalScope):
    """On a rank other than 0, while active: SIGINT and SIGTERM are kept for rank 0 (sent with the next state)."""

    def __init__(self, rank: _Rank):
        super().__init__()
        self._rank = rank

    def _handle(self, number, frame):
        self._rank.signal = number
