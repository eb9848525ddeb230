"""The pressure Poisson equation (Eqs. 5, 19 and 21 of Luo & Koh 2017): its right-hand sides, its rows and
roles, its assembly as CSR, and the pressures and position potential read from its solution.

PPE source. The seed's Eq. (5) has the density source (rho0 - rho*)/(rho0 dt^2), which
over-corrects short waves and blows up a resting tank (docs/theory.md). The default
``split`` source solves the PPE twice with one matrix: with div(v*)/dt for the pressure,
which corrects the velocity (Eq. 11), and with alpha (rho0 - rho*)/(rho0 dt^2), alpha = 0.05,
for a potential q that corrects only the positions, dr = -dt^2 grad(q)/rho. Wall and dummy
particles enter div(v*) with v_wall + (g - a_wall) dt, the part of the flow the hydrostatic
Neumann condition removes, so fluid at rest has div(v*) = 0. ``mixed`` (Tanaka & Masunaga
2010, J. Comput. Phys. 229:4279) puts the density term into the pressure, so that a density
error that motion cannot remove pushes the velocity every step, growing as 1/dt.

A liquid with a ``sound_speed`` c is slightly compressible: its rows carry Eq. (21)'s
compressibility with rho0 c^2 for gamma p^n, p^(n+1) - p^n = -rho0 c^2 dt div(v^(n+1)), solved
implicitly, so c sets no time-step bound. Air rows: Eq. (21) linearised about p^n (physics/air.py).

Every row reads sum_j a_ij (p_j - p_i) - c_i p_i = source_i with one coefficient a_ij
per neighbour pair: for a fluid particle the operator of Eq. (19), for a wall particle
the weights of its wall-pressure relation (see :func:`row_operator`); c_i = 1 / (gamma p_i^n dt^2)
for air (Eq. 21, see physics/air.py), zero otherwise. Every particle has a
role: an unknown (interior fluid, wet wall), a known value (free-surface fluid at
atmospheric pressure, dry wall, fluid without a fit), or a dummy that
stands for its wall particle plus the hydrostatic head. Rows are stored negated
(-sum_j a_ij (p_j - p_i) + c_i p_i = -source_i), so the diagonal is positive; the pattern
is the neighbour list's restricted to the unknowns, plus the diagonal, written in
place without COO or sorting. The mean rows (wall particles, held fluid: shares
summing to one) are then scaled to the size of the fluid rows' couplings to them
(``balance_mean_rows``): same solution, a system AMG can coarsen.
"""

from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numba
import numpy as np
import scipy.sparse

from pycpm.neighbours import NeighbourList, squared_distance
from pycpm.operators import TaylorCoefficients, divergence, gradient
from pycpm.particles import Kind, ParticleSet
from pycpm.physics.boundary import dummy_heads
from pycpm.physics.free_surface import surface_fraction
from pycpm.physics.model import Model


#: Relative residual accepted for the position potential of the split source. It moves
#: particles by about alpha |rho0 - rho*| / rho0 L0 a step (1e-4 L0 at 0.2 % density error),
#: so a 1e-3 relative error in it is far below anything the step resolves.
POTENTIAL_RESIDUAL = 1e-3


class Role(IntEnum):
    """What a particle is in the pressure system."""

    UNKNOWN = 0  # A row of its own: interior fluid with a fit, a wet wall particle, a held particle
    DIRICHLET = 1  # A known value: free-surface fluid at p_atm, dry wall, fluid without a fit
    DUMMY = 2  # Its wall particle's pressure plus the hydrostatic head


@numba.njit(cache=True, parallel=True)
def row_lengths(offsets, indices, include, role, particle_of_row):
    """Entries per row: the diagonal plus every included neighbour that is an unknown."""
    n_rows = particle_of_row.shape[0]
    lengths = np.empty(n_rows, dtype=np.int64)
    for r in numba.prange(n_rows):
        i = particle_of_row[r]
        count = 1
        for p in range(offsets[i], offsets[i + 1]):
            if include[p] and role[indices[p]] == Role.UNKNOWN:
                count += 1
        lengths[r] = count
    return lengths


@numba.njit(cache=True, inline="always")
def _slot(columns, start, end, column):
    """Position of ``column`` in the sorted slice columns[start:end], or -1."""
    low, high = start, end - 1
    while low <= high:
        middle = (low + high) // 2
        value = columns[middle]
        if value == column:
            return middle
        if value < column:
            low = middle + 1
        else:
            high = middle - 1
    return -1


class Knowns(NamedTuple):
    """Per particle: its :class:`Role`, its row (-1 for none), the particle of each row, a dummy's wall particle,
    a dummy's hydrostatic head, a known particle's gauge pressure and every particle's previous one."""

    role: np.ndarray
    row_of: np.ndarray
    particle_of_row: np.ndarray
    nearest_wall: np.ndarray
    head: np.ndarray
    known: np.ndarray
    previous: np.ndarray


@numba.njit(cache=True, inline="always")
def _place_pattern(offsets, indices, include, role, row_of, columns, values, k, r, i):
    """Write row r's sorted columns from ``k`` on (its included unknown neighbours and the diagonal) with zero
    values; returns the end of the row."""
    placed = False
    for p in range(offsets[i], offsets[i + 1]):
        j = indices[p]
        if include[p] and role[j] == Role.UNKNOWN:
            column = row_of[j]
            if not placed and column > r:
                columns[k] = r
                values[k] = 0.0
                k += 1
                placed = True
            columns[k] = column
            values[k] = 0.0
            k += 1
    if not placed:
        columns[k] = r
        values[k] = 0.0
        k += 1
    return k


@numba.njit(cache=True, parallel=True)
def fill_rows(pairs, rows, knowns, indptr, columns, values, rhs):
    """Rows of -sum_j a_ij (p_j - p_i) + c_i p_i = -source_i as CSR, a_ij = ``rows.operator`` per pair, c_i =
    ``rows.compressibility`` (zero but for compressible rows, Eq. 21).

    ``pairs`` = (offsets, indices, include) of the neighbour list, ``rows`` = (operator, source,
    compressibility), ``knowns`` a :class:`Knowns`; the CSR arrays it fills are arguments of their own
    (a parallel loop's writes into arrays held in a tuple are lost). Unknowns are gauge pressures of
    interior fluid and wet wall particles. Known (Dirichlet) neighbours move to the right-hand side. A
    dummy neighbour stands for its wall particle plus the hydrostatic head (p_d = p_w + head_d); if that
    wall particle is an unknown outside the row's pattern, which the box and polyline builders never
    produce, its previous pressure is used explicitly.
    """
    offsets, indices, include = pairs
    operator, source, compressibility = rows
    role, row_of, particle_of_row, nearest_wall, head, known, previous = knowns
    for r in numba.prange(particle_of_row.shape[0]):
        i = particle_of_row[r]
        start = indptr[r]
        end = _place_pattern(offsets, indices, include, role, row_of, columns, values, start, r, i)
        diagonal = _slot(columns, start, end, r)
        b = source[i]
        for p in range(offsets[i], offsets[i + 1]):
            if not include[p]:
                continue
            j = indices[p]
            c = operator[p]
            if c == 0.0:
                continue
            values[diagonal] -= c
            if role[j] == Role.UNKNOWN:
                values[_slot(columns, start, end, row_of[j])] += c
            elif role[j] == Role.DIRICHLET:
                b -= c * known[j]
            else:
                w = nearest_wall[j]
                b -= c * head[j]
                if role[w] == Role.UNKNOWN:
                    slot = _slot(columns, start, end, row_of[w])
                    if slot >= 0:
                        values[slot] += c
                    else:
                        b -= c * previous[w]
                else:
                    b -= c * known[w]
        for q in range(start, end):
            values[q] = -values[q]
        values[diagonal] += compressibility[i]
        rhs[r] = -b


@numba.njit(cache=True, parallel=True)
def balance_mean_rows(indptr, columns, values, rhs, mean_row):
    """Scale each ``mean_row`` row (and its right-hand side) by the coupling of the other rows to its unknown.

    A mean row has unit diagonal, the fluid rows around it diagonals of order 1/(rho L0^2),
    so that the system is symmetric in pattern but not in size, and classical AMG, which
    reads strength row by row, built interpolations that diverged as V-cycles. The scale
    s_w = -sum_f A_fw over the rows f in row w's pattern (the entries of column w, found
    by bisection in the sorted rows) makes A_wf about A_fw; a row nobody couples to keeps
    its scale 1. Scaling a row leaves the solution as it was.
    """
    n_rows = indptr.shape[0] - 1
    for r in numba.prange(n_rows):
        if not mean_row[r]:
            continue
        coupling = 0.0
        for q in range(indptr[r], indptr[r + 1]):
            f = columns[q]
            if f == r or mean_row[f]:
                continue
            slot = _slot(columns, indptr[f], indptr[f + 1], r)
            if slot >= 0:
                coupling -= values[slot]
        if coupling > 0.0:
            for q in range(indptr[r], indptr[r + 1]):
                values[q] *= coupling
            rhs[r] *= coupling


class RowGeometry(NamedTuple):
    """What the mean rows read per particle: positions, kind, which rows are mean rows, phase, pair density and
    the (effective) gravity."""

    positions: np.ndarray
    kind: np.ndarray
    mean_row: np.ndarray
    phase: np.ndarray
    density: np.ndarray
    gravity: np.ndarray


@numba.njit(cache=True, parallel=True)
def pair_operator(offsets, indices, geometry, weights, laplacian, radius, source):
    """Per-pair coefficients a_ij and per-row sources of the pressure system (see :func:`row_operator`).

    Fluid (and dummy) rows: a_ij = f_ij C_ij (Eq. 19, f_ij = ``weights``). ``mean_row``
    rows (wall particles, held fluid): the shares W_ij / sum W_ij of the fluid neighbours
    of the row's own ``phase`` (water's hydrostatics carried into air would be 10^3 too
    steep; all fluid neighbours where none is of that phase), W = (1 - (r/r_e)^2)^2, and
    the source -sum_j share_j rho_j (g_i . (r_i - r_j)).
    """
    positions, kind, mean_row, phase, density, gravity = geometry
    n, dim = positions.shape
    operator = np.zeros(indices.shape[0])
    row_source = source.copy()
    limit = radius * radius
    for i in numba.prange(n):
        if not mean_row[i]:
            for p in range(offsets[i], offsets[i + 1]):
                operator[p] = laplacian[p] * weights[p]
            continue
        total = 0.0
        for any_phase in (False, True):
            for p in range(offsets[i], offsets[i + 1]):
                j = indices[p]
                if kind[j] != Kind.FLUID or (phase[j] != phase[i] and not any_phase):
                    continue
                w = (1.0 - squared_distance(positions, i, j) / limit) ** 2
                operator[p] = w
                total += w
            if total > 0.0:
                break
        b = 0.0
        for p in range(offsets[i], offsets[i + 1]):
            j = indices[p]
            if operator[p] == 0.0:
                continue
            operator[p] /= total
            head = 0.0
            for a in range(dim):
                head += gravity[i, a] * (positions[i, a] - positions[j, a])
            b -= operator[p] * density[j] * head
        row_source[i] = b
    return operator, row_source


@numba.njit(cache=True, parallel=True)
def blend_rows(offsets, include, blended, theta, operator, source, density_source, compressibility):
    """In place, for each ``blended`` row i: (1 - theta_i) times its row and sources, plus theta_i D_i on its
    diagonal term, D_i = sum_j a_ij over its included pairs (see blend_surface_rows); ``density_source``
    may be empty (no position potential)."""
    for i in numba.prange(blended.shape[0]):
        if not blended[i]:
            continue
        keep = 1.0 - theta[i]
        diagonal = 0.0
        for p in range(offsets[i], offsets[i + 1]):
            if include[p]:
                diagonal += operator[p]
            operator[p] *= keep
        source[i] *= keep
        compressibility[i] = keep * compressibility[i] + theta[i] * diagonal
        if density_source.shape[0] > 0:
            density_source[i] *= keep


@dataclass(frozen=True)
class PressureSystem:
    matrix: scipy.sparse.csr_matrix
    rhs: np.ndarray
    particle_of_row: np.ndarray  # Particle index of each unknown


def assemble(
    neighbours: NeighbourList,
    include: np.ndarray,
    rows: "Rows",
    role: np.ndarray,
    nearest_wall: np.ndarray,
    head: np.ndarray,
    known: np.ndarray,
    previous: np.ndarray,
    mean_row: np.ndarray | None = None,
) -> PressureSystem:
    """Assemble -sum_j a_ij (p_j - p_i) + c_i p_i = -s_i over the unknown particles (a_ij, s_i and c_i from
    ``rows``; c_i zero but for compressible rows, Eq. 21). ``mean_row`` flags the particles whose row is a
    weighted mean of its neighbours (balanced, see the module docstring); None: none."""
    particle_of_row = np.flatnonzero(role == Role.UNKNOWN)
    row_of = np.full(len(role), -1, dtype=np.int64)
    row_of[particle_of_row] = np.arange(len(particle_of_row))
    lengths = row_lengths(neighbours.offsets, neighbours.indices, include, role, particle_of_row)
    # SciPy's own index type: with int64 indices that fit in int32 it scans and copies them to int32.
    index = np.int32 if neighbours.n_pairs + len(role) <= np.iinfo(np.int32).max else np.int64
    indptr = np.zeros(len(particle_of_row) + 1, dtype=index)
    np.cumsum(lengths, out=indptr[1:])
    columns = np.empty(indptr[-1], dtype=index)
    values = np.empty(indptr[-1])
    rhs = np.empty(len(particle_of_row))
    knowns = Knowns(role, row_of, particle_of_row, nearest_wall, head, known, previous)
    terms = (rows.operator, rows.source, rows.compressibility)
    fill_rows((neighbours.offsets, neighbours.indices, include), terms, knowns, indptr, columns, values, rhs)
    if mean_row is not None:
        balance_mean_rows(indptr, columns, values, rhs, mean_row[particle_of_row])
    size = len(particle_of_row)
    matrix = scipy.sparse.csr_matrix((values, columns, indptr), shape=(size, size))
    matrix.has_sorted_indices = True
    return PressureSystem(matrix, rhs, particle_of_row)


def advective_source(coefficients: TaylorCoefficients, neighbours: NeighbourList, flow: np.ndarray) -> np.ndarray:
    """-grad v : grad v^T per particle (the gradient of Eq. 16 of each component): the pressure source of a
    divergence-free flow, Delta p / rho = -grad u : grad u^T, that div(v*)/dt at r* holds besides the divergence
    the last step left."""
    dim = flow.shape[1]
    rows = np.stack([gradient(coefficients, neighbours, flow[:, b]) for b in range(dim)], axis=1)  # d v_b / d x_a
    return -np.einsum("iba,iab->i", rows, rows)


def relaxed_fraction(dt: float, tau: float | None) -> float:
    """The share 1 - exp(-dt / tau) of the left-over divergence that a step of ``dt`` removes, so that it decays
    as exp(-t / tau) whatever the step; 1 (all of it, the one-step removal) without a ``tau``."""
    return 1.0 if tau is None else -float(np.expm1(-dt / tau))


def sound_speed_liquid(model: Model, particles: ParticleSet, air: np.ndarray) -> np.ndarray | None:
    """The fluid particles of a slightly compressible liquid (a ``sound_speed``), not air; None where no fluid
    has a sound speed."""
    compressible = np.array([f.sound_speed is not None for f in model.fluids])
    if not compressible.any():
        return None
    return (particles.kind == Kind.FLUID) & ~air & compressible[particles.fluid]


def velocity_source(numerics, coefficients, neighbours, flow, flow_divergence, dt: float, whole=None):
    """The velocity part of the pressure's source: div(v*)/dt (Eq. 5 in its velocity form), or with a
    ``divergence_relaxation`` time tau the divergence the last step left removed over tau instead of one step,
    -grad v* : grad v*^T + f (div(v*)/dt + grad v* : grad v*^T) with f = :func:`relaxed_fraction` (dt, tau);
    div(v*)/dt where ``whole`` (a compressible liquid: its divergence is its compression, not an error)."""
    fraction = relaxed_fraction(dt, numerics.divergence_relaxation)
    removed = flow_divergence / dt
    if fraction == 1.0:
        return removed
    advection = advective_source(coefficients, neighbours, flow)
    source = advection + fraction * (removed - advection)
    if whole is not None:
        source[whole] = removed[whole]
    return source


def sources(
    numerics,
    velocity: np.ndarray,
    density: np.ndarray,
    reference: np.ndarray,
    unmeasured: np.ndarray,
    kind: np.ndarray,
    dt: float,
    flow_divergence: np.ndarray,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Right-hand sides of div(grad p / rho) = source: the pressure's and the position potential's (or None).

    ``velocity``: the velocity part (:func:`velocity_source`). Eq. (5) alone for the ``density`` source.
    Otherwise the density term is left out where ``unmeasured``: on and next to the free surface, where
    the support of Eq. (6) is cut off and rho* measures the surface, not the compression, and at a
    water-air interface, where rho* counts the other phase. ``reference``: water's rho0, air's state at
    p^n, so that the split source's potential keeps the air's particles as dense as its pressure says.
    """
    density_error = (reference - density) / reference / dt**2
    form = numerics.pressure_source
    if form == "density":
        return density_error, None
    density_error[unmeasured | (kind != Kind.FLUID)] = 0.0
    if numerics.error_compensation:
        velocity = velocity + error_compensation(flow_divergence, density, reference, density_error, dt)
    alpha = numerics.density_relaxation
    if form == "mixed":
        return velocity + alpha * density_error, None
    return velocity, alpha * density_error


def error_compensation(flow_divergence, density, reference, density_error, dt: float) -> np.ndarray:
    """The error-compensating source of Khayyer & Gotoh (2011, Appl. Ocean Res. 33:9), in the velocity form:
    |rho* - rho0| / rho0 div(v*) / dt + |div(v*)| dt (rho0 - rho*) / (rho0 dt^2), each error weighted by the
    other's size, so that it vanishes at rest and grows where water is compressed fast; ``density_error`` is
    (rho0 - rho*) / (rho0 dt^2) with the unmeasured particles at zero."""
    relative = np.where(density_error != 0.0, np.abs(reference - density) / reference, 0.0)
    return relative * flow_divergence / dt + np.abs(flow_divergence) * dt * density_error


def compressible_rows(
    model: Model,
    particles: ParticleSet,
    air: np.ndarray,
    liquid: np.ndarray | None,
    held: np.ndarray,
    flow_divergence: np.ndarray,
    source: np.ndarray,
    dt: float,
) -> np.ndarray:
    """The diagonal c_i of the compressible rows (Eq. 21), with their -c_i (p^n - p_atm) added to ``source`` in
    place: the ``liquid`` particles' (:func:`sound_speed_liquid`; their velocity part the whole div(v*)/dt)
    c = 1 / (rho0 c_s^2 dt^2), air's 1 / (gamma p^n dt^2) with the velocity source div(v*)/dt whatever the
    water's; zero for incompressible and ``held`` rows (mean rows)."""
    p = particles
    atmospheric = model.atmospheric_pressure
    compressibility = np.zeros(len(p))
    if liquid is not None:
        compliance = np.array(
            [0.0 if f.sound_speed is None else 1.0 / (f.density * f.sound_speed**2) for f in model.fluids]
        )
        compressibility[liquid] = compliance[p.fluid[liquid]] / dt**2
        source[liquid] -= compressibility[liquid] * (p.pressure[liquid] - atmospheric)
    if air.any():
        gamma = model.per_fluid("gamma")[p.fluid[air]]
        compressibility[air] = 1.0 / (gamma * p.pressure[air] * dt * dt)
        source[air] = flow_divergence[air] / dt - compressibility[air] * (p.pressure[air] - atmospheric)
    compressibility[held] = 0.0
    return compressibility


def roles(kind: np.ndarray, surface: np.ndarray, wet: np.ndarray, fit_order: np.ndarray, held: np.ndarray):
    """The :class:`Role` of every particle and the gauge pressure of the known ones (all atmospheric, zero).

    Unknowns: interior fluid with a fit (order 1 has the positive Laplacian), wet wall particles
    (their row needs fluid neighbours, which wet implies, not a fit of their own) and the ``held``
    surface particles (the mean row of a wall particle).
    """
    fluid = kind == Kind.FLUID
    role = np.full(len(kind), Role.DIRICHLET, dtype=np.int8)
    role[kind == Kind.DUMMY] = Role.DUMMY
    role[(fluid & ~surface & (fit_order >= 1)) | ((kind == Kind.WALL) & wet)] = Role.UNKNOWN
    role[held] = Role.UNKNOWN
    return role, np.zeros(len(kind))


def row_operator(neighbours, coefficients, positions, kind, mean_row, phases, weights, source, gravity, radius):
    """Per-pair coefficients and per-row sources of the pressure system.

    Fluid rows: Eq. (19), a_ij = f_ij C_ij with the pair ``weights`` f_ij. ``mean_row`` rows (wall
    particles and held fluid, voids inside air), over neighbours of the row's phase: the pressure is
    the weighted mean of its fluid neighbours' pressures carried to the wall by hydrostatics,
    p_w = sum_f a_wf (p_f + rho_f (g - a_w).(r_w - r_f)), a_wf = W_wf / sum_f W_wf with
    W = (1 - (r/r_e)^2)^2 (the wall condition of Adami et al. 2012, J. Comput. Phys. 231:7057,
    solved implicitly). It is exact for a hydrostatic field and obeys a maximum principle, so a
    wall particle under a thin toe cannot take a pressure beyond its neighbours'; a continuity row
    there (the MPS habit) has one-sided Laplacian coefficients of both signs (docs/theory.md, "The time step": walls).
    """
    geometry = RowGeometry(positions, kind, mean_row, phases.phase, phases.pair_density, gravity)
    return pair_operator(
        neighbours.offsets, neighbours.indices, geometry, weights, coefficients.laplacian, radius, source
    )


@dataclass
class Rows:
    """The system's terms before assembly: a_ij per pair, and per particle the pressure's source s_i, the
    position potential's source (None without one) and the compressibility c_i."""

    operator: np.ndarray
    source: np.ndarray
    density_source: np.ndarray | None
    compressibility: np.ndarray


def blend_surface_rows(rows: Rows, theta: np.ndarray, neighbours, include, blended) -> None:
    """Blend the PPE row of each ``blended`` particle towards p = p_atm by its surface fraction ``theta``, in place.

    The surface flag is a step: as the particles move, one turns interior or surface in one step,
    and its pressure jumps between p_atm and its row's solution. With theta (free_surface.surface_fraction,
    continuous in the positions) the row becomes (1 - theta) (sum_j a_ij (p_j - p_i) - s_i) - theta D_i p_i = 0,
    D_i = sum_j a_ij its own diagonal: the row unchanged at theta = 0, p = p_atm at theta = 1, and a pressure
    that moves with the particles between.
    """
    blend_rows(
        neighbours.offsets,
        include,
        blended & (theta > 0.0),
        theta,
        rows.operator,
        rows.source,
        np.empty(0) if rows.density_source is None else rows.density_source,
        rows.compressibility,
    )


@dataclass(frozen=True)
class PressureProblem:
    """The assembled system with its right-hand sides (one column, or two with the position potential), initial
    guesses and residual limits, and what is needed to read the particles' pressures from its solution."""

    system: PressureSystem
    right: np.ndarray
    guess: np.ndarray
    limits: list | None
    role: np.ndarray
    known: np.ndarray
    head: np.ndarray


def build(model: Model, particles: ParticleSet, prediction, around, flow: np.ndarray, dt: float):
    """The pressure problem of the step for the flow ``flow`` (v*, walls and dummies v_wall + (g - a_wall) dt):
    sources (Eq. 5 / split), compressible rows (Eq. 21), roles, the row operator (Eq. 19 and the wall rows), the
    blended surface rows and the assembly."""
    p, numerics = particles, model.numerics
    phases, positions, neighbours = around.phases, prediction.position, around.neighbours
    flow_divergence = divergence(around.coefficients, neighbours, flow)
    liquid = sound_speed_liquid(model, p, phases.air)
    velocity = velocity_source(numerics, around.coefficients, neighbours, flow, flow_divergence, dt, liquid)
    unmeasured = around.near_surface | phases.interface
    source, density_source = sources(
        numerics, velocity, around.density, phases.pair_density, unmeasured, p.kind, dt, flow_divergence
    )
    compressibility = compressible_rows(model, p, phases.air, liquid, around.held, flow_divergence, source, dt)
    role, known = roles(p.kind, around.surface, around.wet, around.coefficients.fit_order, around.held)
    if around.void_pressure is not None:  # Trapped voids' gas (trapped_gas)
        known = np.where(role == Role.DIRICHLET, around.void_pressure, known)
    head = dummy_heads(positions, p.kind, p.nearest_wall, phases.pair_density, prediction.gravity)
    gauge = p.pressure - model.atmospheric_pressure
    mean_row = (p.kind == Kind.WALL) | around.held
    operator, source = row_operator(
        neighbours,
        around.coefficients,
        positions,
        p.kind,
        mean_row,
        phases,
        around.weights,
        source,
        prediction.gravity,
        neighbours.influence_radius,
    )
    rows = Rows(operator, source, density_source, compressibility)
    if numerics.surface_blend is not None:
        theta = surface_fraction(positions, neighbours, p.kind, p.normal, model.spacing, numerics.surface_blend)
        blend_surface_rows(rows, theta, neighbours, around.include, (role == Role.UNKNOWN) & ~mean_row)
    system = assemble(neighbours, around.include, rows, role, p.nearest_wall, head, known, gauge, mean_row)
    particle_rows = system.particle_of_row
    if density_source is None:
        return PressureProblem(system, system.rhs, gauge[particle_rows], None, role, known, head)
    right = np.column_stack([system.rhs, -density_source[particle_rows]])  # The potential: zero known values
    guess = np.column_stack([gauge[particle_rows], np.zeros(len(particle_rows))])
    return PressureProblem(system, right, guess, [None, POTENTIAL_RESIDUAL], role, known, head)


def read_solution(problem: PressureProblem, solution: np.ndarray, kind, nearest_wall, floor: np.ndarray):
    """The gauge pressure of every particle (knowns, unknowns, dummies from their wall particle plus the head), the
    position potential (None without one) and which particles' pressures were raised to ``floor`` (per particle,
    the least gauge pressure kept; -inf: none)."""
    rows = problem.system.particle_of_row
    two = solution.ndim == 2
    gauge = np.where(problem.role == Role.DIRICHLET, problem.known, 0.0)
    gauge[rows] = solution[:, 0] if two else solution
    raised = gauge < floor
    gauge[raised] = floor[raised]
    dummy = kind == Kind.DUMMY
    gauge[dummy] = gauge[nearest_wall[dummy]] + problem.head[dummy]
    if not two:
        return gauge, None, raised
    potential = np.zeros(len(kind))
    potential[rows] = solution[:, 1]
    potential[dummy] = potential[nearest_wall[dummy]]
    return gauge, potential, raised
