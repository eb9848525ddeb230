"""The time step decomposed over MPI processes: blocks by recursive bisection, a halo recomputed redundantly, one
PETSc PPE.

Each rank owns the particles of one block (:func:`bisect`: the run's box cut in two, each part again, until
there is a block per rank, each cut at equal shares of the particles, from histograms summed over the ranks,
across the axis where it puts the fewest particles into the halo) and holds, besides them, every particle
within ``halo_width`` of its block along every axis: the halo. It runs the serial
:class:`~pycpm.physics.step.TimeStepper` on owned and halo particles together, so that no stage of the step
needs another message, with four exceptions:

- the PPE: each rank gives the rows of its owned unknowns, their columns numbered over all ranks,
  to one distributed PETSc system (:meth:`pycpm.linalg.petsc.PetscSolver.solve_rows`), and its
  halo's unknowns take their owners' solution;
- the largest fluid speed of the shifting (Lind et al. 2012), and the time step's bound, are taken
  over all ranks;
- after each step the halo particles take their owners' state;
- with air, whether any rank holds air, the grid of the empty space and the air's pocket graph (below).

What an owned particle computes in a step depends only on particles within a few influence radii,
one per stage of the step that reads a neighbour's result of an earlier stage (the predictor's
viscous term, r*, the free surface, wet walls and the surface band, the Taylor fit, the PPE rows'
neighbours' roles, the pressure gradient, the corrector's neighbour terms, shifting and the wall
clearance), each reaching less than r_e. On the dam break over 2 ranks, 20 steps (``MARGIN`` added,
the default band numerics): a halo of 1.9 r_e leaves owned velocities 2e-5 off, 2.9 r_e 7e-11, 3.9 r_e
round-off (1e-15); ``HALO_HOPS`` = 5 radii are taken (the tests hold the case's own numerics, the band
shifted along the surface, to 1e-12 with them). Owned particles therefore step as they do in one process (to
round-off: the sums run in another order); the halo's outer particles do not, and take their
owners' state after each step. The stepper's diagnostics by particle (``surface``, ``wet``, ...) are
this rank's rows', halo included; its totals (``unknowns``, ``density_error``, ``unfitted_fraction``)
are those of the owned rows over all ranks, as one process counts them.

Which particles a rank holds is fixed between repartitions, which come on the steps where the
serial stepper reorders its particles by cell (``numerics.reorder_interval``), so that the one
stage that keeps something from the last step (the viscous operators) is recomputed on the same
steps as in one process; and earlier where particles have moved by more than half the halo's
``MARGIN`` since, or where a rank owns more than ``IMBALANCE`` (10 %) over the mean (and more than
just after the last repartition). Such a
repartition comes on a step where one process keeps the viscous operators:
each particle's row of them goes with it, its neighbours renumbered as the new rows. A repartition
bisects anew and sends each particle to its new owner (migration) and its halo copies to
their holders.

Air: its pockets and the empty space around the particles are connected over the whole domain. The
grid of :func:`pycpm.physics.air.open_space` is the whole run's, its occupied cells the union of every
rank's (one allreduce of the grid), and each rank labels it; the pocket graph of
:func:`pycpm.physics.air.pocket_period` is gathered on every rank (its owned air particles and their
pairs), so that each rank finds the pockets and their period one process finds.

Refused (:class:`NotDecomposable`): ``numerics.trapped_gas`` (its gas is carried from step to step by the
grid's voids, not yet over ranks), and more processes than work (a block narrower than r_e).
"""

import time
from typing import NamedTuple

import numpy as np
import scipy.sparse

from pycpm.linalg import get_solver
from pycpm.linalg.petsc import PetscSolver, petsc_module
from pycpm.neighbours import NeighbourList
from pycpm.operators.taylor import TaylorCoefficients
from pycpm.operators import influence_radius
from pycpm.particles import ParticleSet
from pycpm.physics import air, integration
from pycpm.physics.step import DIAGNOSTIC_ARRAYS, TimeStepper

#: Influence radii of the halo (module docstring: 3.9 r_e already gives the one-process step).
HALO_HOPS = 5
#: Particle spacings added to the halo for the particles' motion between repartitions; a repartition comes
#: earlier when a particle has moved by half of it.
MARGIN = 4.0
#: Owned particles over the mean on one rank that call for a repartition before the next reorder.
IMBALANCE = 0.10
#: Bins of the histogram that places the cuts.
BINS = 4096
#: The state a halo particle takes from its owner after each step (nearest_wall and ident stay: they are
#: the rank's own indices and the particle's number).
_REFRESHED = ("position", "velocity", "pressure", "density", "normal", "mass")


class _Rows(NamedTuple):
    """Where this rank's particles are while its rows keep their order (rebuilt after a reorder or repartition)."""

    ident: np.ndarray  # The particles' numbers the map was built for (its identity tells a reorder)
    by_ident: np.ndarray  # The rows in increasing ident (the order of the exchange's anchor positions)
    owned: np.ndarray  # Which rows this rank owns
    sent: dict  # Per rank, the rows of this rank's particles it holds as halo copies
    received: dict  # Per rank, the rows of the halo copies of that rank's particles


class NotDecomposable(ValueError):
    """A run that cannot be decomposed over these processes (``numerics.trapped_gas``, or more processes than work):
    the message says why."""


def mpi_world():
    """mpi4py's COMM_WORLD (imported here, so that one-process runs never load MPI)."""
    petsc_module()  # PETSc initialises MPI; mpi4py then works on the same world
    from mpi4py import MPI

    return MPI.COMM_WORLD


class DecomposedTimeStepper(TimeStepper):
    """A :class:`TimeStepper` on this rank's block of ``particles`` and its halo, the PPE solved by the PETSc
    solver ``solver_name`` over all ranks of ``comm``.

    ``particles`` is the whole run's initial set, the same on every rank; the stepper keeps this rank's rows.
    """

    def __init__(self, model, particles: ParticleSet, walls, solver_name: str, comm):
        if model.numerics.trapped_gas:
            raise NotDecomposable(
                "numerics.trapped_gas = true cannot be decomposed over processes yet: run it in one process, or "
                "set numerics.trapped_gas = false"
            )
        self.comm = comm
        self.halo_width = HALO_HOPS * influence_radius(model.spacing) + MARGIN * model.spacing
        whole = particles.select(np.ones(len(particles), bool))
        whole.ident = np.arange(len(whole))
        self.blocks = bisect(whole.position, comm.size, self.halo_width)
        mine = self.blocks.owner(whole.position) == comm.rank
        _check_blocks(whole.position, self.blocks, self.halo_width, influence_radius(model.spacing))
        self.exchange_time = 0.0  # Seconds in halo exchanges (those of the PPE solve are in times.solver too)
        self.repartitions, self.repartition_time = 0, 0.0  # How many, and their seconds
        local, _, self._owned_idents, self._sent, self._received = self._exchange(whole, mine, {}, self.blocks)
        self._rows: _Rows | None = None
        super().__init__(model, local, walls, "superlu")
        self.solver = DecomposedSolver(self, solver_name)
        self._anchor = local.position.copy()  # Rows by increasing ident, as the exchange leaves them
        self._settled = _imbalance(np.array(comm.allgather(len(self._owned_idents))))  # Just after the bisection

    # What the serial stepper does, over all ranks ------------------------------------------------------

    def step(self, dt: float) -> None:
        """Repartition where due, the serial step on owned and halo particles, then the halo from its owners."""
        shift = self.particles.position[self._map().by_ident] - self._anchor
        moved = np.sqrt(np.max(np.einsum("pd,pd->p", shift, shift), initial=0.0))
        due = self.steps % self.model.numerics.reorder_interval == 0
        ranks = self.comm.allgather((moved, int(self.owned.sum())))
        if self.steps > 0 and (due or _unbalanced(ranks, self.model, self._settled)):
            self._repartition(keep_operators=not due)
        super().step(dt)
        self._refresh_halo()

    def time_step_bounds(self) -> dict[str, float]:
        """Each bound the least over all ranks (halo values are their owners')."""
        return {name: self.comm.allreduce(value, op=_op("MIN")) for name, value in super().time_step_bounds().items()}

    def _largest_fluid_speed(self, velocity: np.ndarray, fluid: np.ndarray) -> float:
        return self.comm.allreduce(integration.largest_speed(velocity, fluid & self.owned), op=_op("MAX"))

    def _counted_rows(self) -> np.ndarray:
        return self.owned

    def _anywhere(self, flag: bool) -> bool:
        return bool(self.comm.allreduce(bool(flag), op=_op("LOR")))

    def _open_space(self, positions: np.ndarray) -> air.Space:
        """The whole run's grid (air.open_space over the ranks), each rank marking its owned particles' cells."""
        return air.open_space(positions, self.model.spacing, self._reduced, self.owned)

    def _reduced(self, array: np.ndarray, op: str) -> np.ndarray:
        """``array`` reduced elementwise over the ranks (``op`` "min", "max" or "sum")."""
        whole = np.empty_like(array)
        self.comm.Allreduce(np.ascontiguousarray(array), whole, op=_op(op.upper()))
        return whole

    def _whole_pockets(self, graph: air.PocketGraph) -> air.PocketGraph:
        """The pocket graph over all ranks, on every rank: each rank's owned air particles as nodes, with the pairs
        that have an owned end (every pair has one on some rank; a pair of two halo particles may be wrong at the
        halo's edge), numbered by increasing ident, the pairs in increasing first node."""
        ident, owned = self.particles.ident[graph.rows], self.owned[graph.rows]
        kept = owned[graph.first] | owned[graph.second]
        piece = (
            ident[owned],
            graph.interface[owned],
            graph.gamma_p[owned],
            graph.vented[owned],
            ident[graph.first[kept]],
            ident[graph.second[kept]],
        )
        nodes, interface, gamma_p, vented, first, second = (
            np.concatenate(column) for column in zip(*self.comm.allgather(piece))
        )
        order = np.argsort(nodes)
        nodes, interface, gamma_p, vented = nodes[order], interface[order], gamma_p[order], vented[order]
        first, second = np.searchsorted(nodes, first), np.searchsorted(nodes, second)
        by_first = np.argsort(first, kind="stable")  # The pairs as the graph's rows
        return air.PocketGraph(nodes, interface, gamma_p, vented, first[by_first], second[by_first])

    def _totals(self, values: np.ndarray) -> np.ndarray:
        return self.comm.allreduce(values)

    def remove(self, leaving: np.ndarray) -> None:
        """Take the rows ``leaving`` out (every rank the copies it holds of the same particles): as one process
        does, and out of the halo's send and receive lists."""
        gone = self.particles.ident[leaving]
        held = np.sort(self.particles.ident)  # The anchor's order
        self._anchor = self._anchor[~np.isin(held, gone)]
        super().remove(leaving)
        kept = lambda idents: idents[~np.isin(idents, gone)]  # noqa: E731
        self._owned_idents = kept(self._owned_idents)
        self._sent = {rank: kept(idents) for rank, idents in self._sent.items()}
        self._received = {rank: kept(idents) for rank, idents in self._received.items()}
        self._rows = None

    def state(self) -> tuple[dict, dict]:
        raise NotImplementedError("a run over processes is checkpointed whole: pycpm.ranks.GatheredStepper.state")

    def plain_state(self) -> dict:
        """The plain values of :meth:`TimeStepper.state` (the diagnostics' totals over the ranks); the arrays by
        particle are the whole run's (:meth:`pycpm.ranks.GatheredStepper.state`)."""
        return super().state()[1]

    def restore(self, arrays: dict, values: dict) -> None:
        """:meth:`TimeStepper.restore` from a state whose arrays run over the whole run's particles by ident (its
        viscous operators' rows too, their neighbours numbered so): this rank's rows of them, each row's neighbours
        those this rank holds (all, for an owned row: they are within r_e)."""
        ident = self.particles.ident
        local = {  # Before the first step they are empty
            name: arrays[name][ident] if len(arrays[name]) else arrays[name]
            for name in arrays
            if name.startswith("diagnostics.")
        }
        if "viscous.offsets" in arrays:
            whole = NeighbourList(arrays["viscous.offsets"], arrays["viscous.indices"], self.radius)
            renumber = np.full(len(whole.offsets) - 1, -1)
            renumber[ident] = np.arange(len(ident))
            neighbours, pairs = whole.select(ident, renumber)
            local |= {
                "viscous.offsets": neighbours.offsets,
                "viscous.indices": neighbours.indices,
                "viscous.gradient": arrays["viscous.gradient"][pairs],
                "viscous.laplacian": arrays["viscous.laplacian"][pairs],
                "viscous.fit_order": arrays["viscous.fit_order"][ident],
            }
        super().restore(local, values)
        self._anchor = self.particles.position[self._map().by_ident].copy()

    def owned_operators(self) -> dict | None:
        """The owned rows of the viscous operators the next step reuses (None before the first step): their idents,
        their neighbour lists numbered by ident, and the coefficients of those pairs and rows."""
        if self.viscous_operators is None:
            return None
        neighbours, coefficients = self.viscous_operators
        rows = np.flatnonzero(self.owned)
        mine, pairs = neighbours.select(rows, self.particles.ident)
        return {
            "ident": self.particles.ident[rows],
            "counts": mine.counts(),
            "indices": mine.indices,
            "gradient": coefficients.gradient[pairs],
            "laplacian": coefficients.laplacian[pairs],
            "fit_order": coefficients.fit_order[rows],
        }

    # Rows ------------------------------------------------------------------------------------------------

    @property
    def owned(self) -> np.ndarray:
        """Which of this rank's rows it owns."""
        return self._map().owned

    def _map(self) -> _Rows:
        """The rows of the particles by ident, the owned rows and the halo's send and receive rows, rebuilt when the
        stepper has reordered its rows or a repartition has replaced them."""
        ident = self.particles.ident
        if self._rows is None or self._rows.ident is not ident:
            by_ident = np.argsort(ident, kind="stable")
            in_order = ident[by_ident]

            def rows_of(idents: np.ndarray) -> np.ndarray:
                place = np.minimum(np.searchsorted(in_order, idents), len(in_order) - 1)
                if not np.array_equal(in_order[place], idents):
                    raise RuntimeError("a particle the exchange names is not held by this rank")
                return by_ident[place]

            owned = np.isin(ident, self._owned_idents, assume_unique=True)
            sent = {rank: rows_of(idents) for rank, idents in self._sent.items()}
            received = {rank: rows_of(idents) for rank, idents in self._received.items()}
            self._rows = _Rows(ident, by_ident, owned, sent, received)
        return self._rows

    def exchange_values(self, values: list[np.ndarray]) -> list[np.ndarray]:
        """Give the halo rows of per-row ``values`` their owners' values, in place (owned rows are sent, kept)."""
        started = time.perf_counter()
        rows = self._map()
        outgoing = [
            [array[rows.sent[rank]] for array in values] if rank in rows.sent else None
            for rank in range(self.comm.size)
        ]
        for rank, arrays in enumerate(self.comm.alltoall(outgoing)):
            if arrays is not None:
                for array, received in zip(values, arrays):
                    array[rows.received[rank]] = received
        self.exchange_time += time.perf_counter() - started
        return values

    def _refresh_halo(self) -> None:
        p, d = self.particles, self.diagnostics
        arrays = [getattr(p, name) for name in _REFRESHED]
        arrays += [getattr(d, name) for name in DIAGNOSTIC_ARRAYS if len(getattr(d, name)) == len(p)]
        self.exchange_values(arrays)

    # Repartition -----------------------------------------------------------------------------------------

    def _repartition(self, keep_operators: bool) -> None:
        """New blocks from the owned particles' positions; each owned particle sent to its new owner and its halo
        holders. The viscous operators go with their particles where ``keep_operators`` (a repartition between the
        reorders, which one process does not do), else are recomputed at the next step (as after a reorder)."""
        started = time.perf_counter()
        p, d = self.particles, self.diagnostics
        owned = self.owned
        self.blocks = bisect(p.position[owned], self.comm.size, self.halo_width, self._reduced)
        carried = {name: getattr(d, name) for name in DIAGNOSTIC_ARRAYS if len(getattr(d, name)) == len(p)}
        operators = self.owned_operators() if keep_operators else None
        local, extra, self._owned_idents, self._sent, self._received = self._exchange(
            p, owned, carried, self.blocks, operators
        )
        for name in DIAGNOSTIC_ARRAYS:
            setattr(d, name, extra.get(name, np.zeros(0, getattr(d, name).dtype)))
        self.particles = local
        self.viscous_operators = None
        if "viscous" in extra:
            rows, gradient, laplacian, fit_order = extra["viscous"]
            neighbours = NeighbourList(rows.offsets, rows.indices, self.radius)
            self.viscous_operators = neighbours, TaylorCoefficients(gradient, laplacian, fit_order)
        self._anchor = local.position.copy()
        self._rows = None
        self._settled = _imbalance(np.array(self.comm.allgather(len(self._owned_idents))))
        self.repartitions += 1
        self.repartition_time += time.perf_counter() - started

    def _exchange(
        self, particles: ParticleSet, owned: np.ndarray, carried: dict, blocks: "Blocks", operators: dict | None = None
    ):
        """Send every owned row to each rank whose block, widened by the halo, holds it, with its ``operators`` row
        (:meth:`owned_operators`) if given. Returns this rank's new set (rows by increasing ident), the ``carried``
        arrays for it (and under "viscous" its operators' rows), its owned idents, and per rank the idents of the
        halo copies it sends that rank after each step and of those it receives from it."""
        owned_rows = np.flatnonzero(owned)  # Only they are sent: a pass over them a target, not over every row
        position, size = particles.position[owned_rows], self.comm.size
        owner = blocks.owner(position)
        outgoing = []
        for target in range(size):
            near = np.flatnonzero(blocks.holds(target, position, self.halo_width))
            outgoing.append(_pack(particles, owned_rows[near], carried, owner[near] == target))
            if operators is not None:
                outgoing[-1] |= _operator_rows(operators, near)
        local, extra, mine, lost = _unpack(self.comm.alltoall(outgoing), particles)
        if self.comm.allreduce(lost):  # Every rank raises, or none
            raise RuntimeError("an owned dummy particle's wall particle is on no rank near it: the halo is too thin")
        holder = blocks.owner(local.position)  # The new owner (the sender may be the old one)
        received = [local.ident[(holder == owner_rank) & ~mine] for owner_rank in range(size)]
        sent = self.comm.alltoall(received)  # What each rank holds of this one's particles as halo copies
        keep = lambda lists: {rank: idents for rank, idents in enumerate(lists) if len(idents)}  # noqa: E731
        return local, extra, local.ident[mine], keep(sent), keep(received)


class DecomposedSolver:
    """The PETSc solver ``name`` on the rows of the owned unknowns of a :class:`DecomposedTimeStepper`'s PPE.

    The owned unknowns are numbered over the ranks in rank order, on each rank in its row order; a halo unknown
    takes its owner's number, and after the solve its owner's solution.
    """

    def __init__(self, stepper: DecomposedTimeStepper, name: str):
        base = get_solver(name)
        if not isinstance(base, PetscSolver):
            raise ValueError(f"a run over processes solves its PPE with a PETSc solver (petsc-...), not '{name}'")
        self.base, self.stepper = base, stepper
        self.name = f"{base.name} over {stepper.comm.size} processes"
        self.collective = True  # Every rank takes part in each solve, also one with no owned unknown
        self.residual_limit = base.residual_limit
        self._owned_rows = np.zeros(0, bool)

    def solve(self, matrix, rhs, initial_guess=None, limits=None):
        st, comm = self.stepper, self.stepper.comm
        particle_of_row = st.last_system.particle_of_row
        owned = st.owned[particle_of_row]
        self._owned_rows = owned
        first = comm.exscan(int(owned.sum())) or 0
        number = np.full(len(st.particles), -1.0)  # Each particle's unknown number over all ranks, -1: none
        number[particle_of_row[owned]] = first + np.arange(owned.sum())
        st.exchange_values([number])
        rows = matrix.tocsr()[owned]
        columns = number[particle_of_row[rows.indices]]
        unnumbered = particle_of_row[rows.indices[columns < 0]]
        if comm.allreduce(len(unnumbered)):  # Every rank raises, or none
            where = st.particles.position[unnumbered[0]] if len(unnumbered) else None
            raise RuntimeError(
                f"an owned row reaches an unknown that its owner does not solve (on rank {comm.rank}: "
                f"{len(unnumbered)}, one at {where}): the halo is too thin"
            )
        total = int(comm.allreduce(int(owned.sum())))
        rows = scipy.sparse.csr_matrix((rows.data, columns.astype(np.int32), rows.indptr), shape=(rows.shape[0], total))
        rows.sort_indices()  # In place: the numbers over ranks reorder each row's columns
        guess = None if initial_guess is None else initial_guess[owned]
        mine = self.base.solve_rows(rows, rhs[owned], first, guess, limits, petsc_module().Comm(comm))
        solution = np.zeros(rhs.shape)
        solution[owned] = mine
        by_particle = np.zeros((len(st.particles),) + rhs.shape[1:])
        by_particle[particle_of_row] = solution
        st.exchange_values([by_particle])
        return by_particle[particle_of_row]

    def relative_residual(self, matrix, x, rhs) -> np.ndarray:
        """||A x - b|| / ||b|| per column over the owned rows of all ranks."""
        owned, width = self._owned_rows, 1 if rhs.ndim == 1 else rhs.shape[1]
        columns = lambda a: a.reshape(len(a), width)[owned]  # noqa: E731  (a rank may hold no row)
        squares = np.stack([np.sum(columns(matrix @ x - rhs) ** 2, axis=0), np.sum(columns(rhs) ** 2, axis=0)])
        residual, scale = np.sqrt(self.stepper.comm.allreduce(squares))
        return residual / np.where(scale > 0, scale, 1.0)


def _unbalanced(ranks: list[tuple[float, int]], model, settled: float) -> bool:
    """Whether a repartition is due between the reorders, from each rank's (farthest move since the last one, owned
    particles): a particle moved by half the halo's ``MARGIN``, or a rank owns more than ``IMBALANCE`` over the
    mean and half of it more than just after the last repartition (``settled``: where the cuts cannot do better,
    not every step)."""
    moved, owned = np.array(ranks).T
    return bool(
        moved.max() > 0.5 * MARGIN * model.spacing or _imbalance(owned) > max(IMBALANCE, settled + 0.5 * IMBALANCE)
    )


def _imbalance(owned: np.ndarray) -> float:
    """The most particles a rank owns over the mean, as a fraction of it."""
    return float(np.max(owned) / np.mean(owned) - 1.0)


def _op(name: str):
    """The MPI reduction ``name`` (MIN, MAX, SUM, LOR) of mpi4py, imported where a run is decomposed."""
    from mpi4py import MPI

    return getattr(MPI, name)


class Blocks(NamedTuple):
    """The ranks' blocks: rank r owns the points p with low[r] <= p < high[r] along every axis (the outer sides at
    infinity), so that every point has one owner; ``levels``: the bisection's cuts, level by level, each a
    (first rank, ranks, ranks on the low side, axis, cut) row per block cut at that level."""

    low: np.ndarray  # (ranks, dim)
    high: np.ndarray
    levels: tuple

    def holds(self, rank: int, positions: np.ndarray, widened: float = 0.0) -> np.ndarray:
        """Which ``positions`` lie in the block of ``rank``, widened by ``widened`` on every side."""
        return np.all((positions >= self.low[rank] - widened) & (positions < self.high[rank] + widened), axis=1)

    def owner(self, positions: np.ndarray) -> np.ndarray:
        """The rank whose block holds each of ``positions``: down the bisection's cuts, one pass a level."""
        first, ranks = np.zeros(len(positions), np.int64), np.full(len(positions), len(self.low))
        for level in self.levels:
            first, ranks = _descend(level, len(self.low), positions, first, ranks)
        return first


def _descend(level: np.ndarray, size: int, positions: np.ndarray, first: np.ndarray, ranks: np.ndarray):
    """Each point's block (its first rank and rank count) after the cuts of ``level`` (rows of :class:`Blocks`)."""
    cut_here = np.zeros(size, bool)
    left, axis, cut = np.zeros(size, np.int64), np.zeros(size, np.int64), np.zeros(size)
    starts = level[:, 0].astype(np.int64)
    cut_here[starts], left[starts], axis[starts], cut[starts] = True, level[:, 2], level[:, 3], level[:, 4]
    rows = np.flatnonzero(cut_here[first] & (ranks > 1))
    block, total = first[rows], ranks[rows]
    high_side = positions[rows, axis[block]] >= cut[block]
    first, ranks = first.copy(), ranks.copy()
    first[rows] = np.where(high_side, block + left[block], block)
    ranks[rows] = np.where(high_side, total - left[block], left[block])
    return first, ranks


def _alone(array: np.ndarray, op: str) -> np.ndarray:
    return array


def bisect(positions: np.ndarray, size: int, halo_width: float, reduce=_alone) -> Blocks:
    """Blocks for ``size`` ranks by recursive bisection: a block of n ranks is cut in two, of n // 2 ranks and the
    rest, at the bin edge (of BINS across its particles' extent) nearest to the share n // 2 / n of its particles,
    across the axis whose cut has the fewest particles within ``halo_width`` of it (the halo it makes; ties: the
    longest extent). ``positions``: the particles this rank counts; ``reduce(array, op)`` the array reduced
    elementwise over the ranks (op "min", "max" or "sum"; by default one process's, unreduced). Every block of a
    level is cut in one round of reductions; each point is followed down the cuts, so a level costs one pass over
    the points."""
    n, dim = positions.shape
    low, high = np.full((size, dim), -np.inf), np.full((size, dim), np.inf)
    first, ranks = np.zeros(n, np.int64), np.full(n, size)  # Each point's block
    pending = [(0, size)] if size > 1 else []  # (first rank, ranks) of the blocks to cut: low[first]..high[first]
    levels = []
    while pending:
        slot = np.full(size, -1)
        slot[[f for f, _ in pending]] = np.arange(len(pending))
        rows = np.flatnonzero(slot[first] >= 0)
        block = slot[first[rows]]
        least, most = np.full((len(pending), dim), np.inf), np.full((len(pending), dim), -np.inf)
        np.minimum.at(least, block, positions[rows])
        np.maximum.at(most, block, positions[rows])
        least, most = reduce(least, "min"), reduce(most, "max")
        empty = ~(least <= most)  # No particle in the block: its cut is clipped into the block below
        least, most = np.where(empty, 0.0, least), np.where(empty, 0.0, most)
        counts = np.zeros((len(pending), dim, BINS))
        for axis in range(dim):
            width = most[block, axis] - least[block, axis]
            where = (positions[rows, axis] - least[block, axis]) / np.where(width > 0, width, 1.0)
            bins = np.clip((where * BINS).astype(np.int64), 0, BINS - 1)
            counts[:, axis] = np.bincount(block * BINS + bins, minlength=len(pending) * BINS).reshape(-1, BINS)
        counts = reduce(counts, "sum")
        level, after = [], []
        for b, (start, count) in enumerate(pending):
            left = count // 2
            options = []
            for axis in range(dim):
                edges = np.linspace(least[b, axis], most[b, axis], BINS + 1)
                cumulative = np.concatenate([[0.0], np.cumsum(counts[b, axis])])
                share = cumulative[-1] * left / count
                past = min(int(np.searchsorted(cumulative, share)), BINS)  # The first edge at or past the share
                nearest = past - 1 if past > 0 and share - cumulative[past - 1] < cumulative[past] - share else past
                cut = float(np.clip(edges[nearest], low[start, axis], high[start, axis]))  # Inside the block
                centres = 0.5 * (edges[1:] + edges[:-1])
                halo = counts[b, axis][np.abs(centres - cut) <= halo_width].sum()
                options.append((halo, -(most[b, axis] - least[b, axis]), axis, cut))
            _, _, axis, cut = min(options)
            high[start : start + left, axis] = cut
            low[start + left : start + count, axis] = cut
            level.append((start, count, left, axis, cut))
            after += [(start, left), (start + left, count - left)]
        levels.append(np.array(level, dtype=np.float64))
        first, ranks = _descend(levels[-1], size, positions, first, ranks)
        pending = [(start, count) for start, count in after if count > 1]
    return Blocks(low, high, tuple(levels))


def _block_widths(positions: np.ndarray, blocks: Blocks) -> np.ndarray:
    """Per block, its narrowest side within the particles' bounding box along the axes it is cut on (infinite where
    it is cut on none)."""
    least, most = positions.min(axis=0), positions.max(axis=0)
    sides = np.minimum(blocks.high, most) - np.maximum(blocks.low, least)
    cut = np.isfinite(blocks.low) | np.isfinite(blocks.high)
    return np.where(cut, sides, np.inf).min(axis=1)


def _check_blocks(positions: np.ndarray, blocks: Blocks, halo_width: float, radius: float) -> None:
    """Refuse (NotDecomposable) ``blocks`` of which one is narrower than the influence radius: its rank would own
    less than one particle's neighbourhood and hold mostly halo."""
    size = len(blocks.low)
    widths = _block_widths(positions, blocks)
    if widths.min() >= radius:
        return
    fits = lambda n: _block_widths(positions, bisect(positions, n, halo_width)).min() >= radius  # noqa: E731
    most = next((n for n in range(size - 1, 1, -1) if fits(n)), 1)
    raise NotDecomposable(
        f"{size} processes are more than this case's work: the block of rank {int(np.argmin(widths))} is "
        f"{widths.min():.3g} m across, narrower than the influence radius r_e = {radius:.3g} m; start at most {most} "
        "processes"
    )


def _pack(particles: ParticleSet, rows: np.ndarray, carried: dict, owned_there: np.ndarray) -> dict:
    """The rows sent to one rank: every array, nearest_wall as an ident, and whether that rank owns each."""
    arrays = {name: value[rows] for name, value in _arrays(particles).items()}
    wall = particles.nearest_wall[rows]
    arrays["nearest_wall"] = np.where(wall >= 0, particles.ident[np.maximum(wall, 0)], -1)
    arrays |= {f"extra.{name}": value[rows] for name, value in carried.items()}
    arrays["owned_there"] = owned_there
    return arrays


def _operator_rows(operators: dict, rows: np.ndarray) -> dict:
    """Rows ``rows`` of :meth:`DecomposedTimeStepper.owned_operators`: per row its neighbour count and fit order, per
    pair (``pairs.``) the neighbour's ident and the coefficients."""
    offsets = np.concatenate([[0], np.cumsum(operators["counts"])])
    everyone = np.arange(int(operators["indices"].max(initial=0)) + 1)
    selected, pairs = NeighbourList(offsets, operators["indices"], 0.0).select(rows, everyone)
    return {
        "ops.counts": selected.counts(),
        "ops.fit_order": operators["fit_order"][rows],
        "pairs.indices": selected.indices,
        "pairs.gradient": operators["gradient"][pairs],
        "pairs.laplacian": operators["laplacian"][pairs],
    }


def _arrays(particles: ParticleSet) -> dict:
    return {name: value for name, value in vars(particles).items() if isinstance(value, np.ndarray)}


def _unpack(incoming: list[dict], like: ParticleSet):
    """This rank's set from what every rank sent it, by increasing ident; a dummy whose wall particle did not come
    (the halo's outer edge) is left out. Returns the set, the carried arrays, the owned mask and how many owned
    rows were left out so (none, unless the halo is too thin)."""
    names = [name for name in incoming[0] if name != "owned_there" and not name.startswith("pairs.")]
    joined = {name: np.concatenate([packet[name] for packet in incoming]) for name in names}
    pairs = {name: np.concatenate([packet[name] for packet in incoming]) for name in incoming[0] if "pairs." in name}
    mine = np.concatenate([packet["owned_there"] for packet in incoming])
    order = np.argsort(joined["ident"], kind="stable")
    joined = {name: value[order] for name, value in joined.items()}
    mine = mine[order]
    ident, wall = joined["ident"], joined["nearest_wall"]
    wall_row = np.minimum(np.searchsorted(ident, wall), len(ident) - 1)  # Of a dummy's wall particle, if it came
    keep = (wall < 0) | (ident[wall_row] == wall)
    new_row = np.cumsum(keep) - 1
    joined = {name: value[keep] for name, value in joined.items()}
    joined["nearest_wall"] = np.where(joined["nearest_wall"] >= 0, new_row[wall_row[keep]], -1)
    extra = {name.removeprefix("extra."): joined.pop(name) for name in list(joined) if name.startswith("extra.")}
    if pairs:  # The operators' rows, in the new row order, their neighbours renumbered as the new rows (or left out)
        joined.pop("ops.counts")
        fit_order = joined.pop("ops.fit_order")  # In the new row order, as every per-row array
        counts = np.concatenate([packet["ops.counts"] for packet in incoming])  # In the order the pairs came
        arriving = NeighbourList(np.concatenate([[0], np.cumsum(counts)]), pairs["pairs.indices"], 0.0)
        renumber = np.full(int(max(ident.max(initial=0), arriving.indices.max(initial=0))) + 1, -1)
        renumber[joined["ident"]] = np.arange(len(joined["ident"]))
        rows = np.flatnonzero(keep)
        neighbours, kept_pairs = arriving.select(order[rows], renumber)
        extra["viscous"] = (
            neighbours,
            pairs["pairs.gradient"][kept_pairs],
            pairs["pairs.laplacian"][kept_pairs],
            fit_order,
        )
    local = ParticleSet(**joined, fluid_names=like.fluid_names, wall_names=like.wall_names)
    return local, extra, mine[keep], int(np.sum(mine & ~keep))
