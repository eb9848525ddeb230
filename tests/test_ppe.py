"""The pressure system: every solver on the same assembled systems, a manufactured problem, failures."""

import numpy as np
import pytest
import scipy.sparse
import scipy.spatial

from pycpm.case import load_case
from pycpm.generation.builder import build_particles
from pycpm.linalg import SolverError, available_solvers, get_solver, registered_solvers, solve
from pycpm.neighbours import find_neighbours
from pycpm.operators import influence_radius, taylor_coefficients
from pycpm.physics import pressure_system as ppe
from pycpm.particles import Kind
from pycpm.stepping import stepper_for


def _systems():
    systems = {}
    for name, steps in (("hydrostatic", 1), ("dam-break", 40)):
        case = load_case(name, ["particle_spacing=0.01"]).case
        stepper = stepper_for(case, build_particles(case), "superlu")
        for _ in range(steps):
            stepper.step(0.002)
        systems[name] = stepper.last_system
    return systems


SYSTEMS = _systems()
ITERATIVE = {"amg", "petsc-hypre", "petsc-gamg"}  # Checked at 1e-4 by the registry


def test_the_registry_has_the_paper_solvers():
    assert {"pardiso", "superlu", "gmres", "amg", "auto"} <= set(registered_solvers())
    assert available_solvers()["superlu"] == ""


@pytest.mark.parametrize("solver_name", [name for name, reason in available_solvers().items() if not reason])
@pytest.mark.parametrize("system_name", sorted(SYSTEMS))
def test_every_available_solver_solves_the_same_systems(solver_name, system_name):
    # Direct solvers and the GMRES baseline to 1e-8; the AMG-preconditioned ones to their physics-tied 1e-4
    # (see solvers.py).
    system = SYSTEMS[system_name]
    solver = get_solver(solver_name)
    x = solve(solver, system.matrix, system.rhs)
    residual = np.linalg.norm(system.matrix @ x - system.rhs) / np.linalg.norm(system.rhs)
    limit = 1e-4 if solver.name in ITERATIVE else 1e-8  # auto: below 4000 unknowns, the direct solver
    assert getattr(solver, "residual_limit", 1e-8) == limit
    assert residual < limit
    reference = scipy.sparse.linalg.spsolve(system.matrix.tocsc(), system.rhs)
    agreement = 1e-4 if solver.name in ITERATIVE else 1e-6
    np.testing.assert_allclose(x, reference, rtol=agreement, atol=agreement * np.abs(reference).max())


@pytest.mark.parametrize("solver_name", [name for name, reason in available_solvers().items() if not reason])
def test_two_right_hand_sides_solve_as_two_systems(solver_name):
    # The split source solves for the pressure and the position potential with one matrix.
    system = SYSTEMS["dam-break"]
    rng = np.random.default_rng(3)
    right = np.column_stack([system.rhs, rng.normal(size=len(system.rhs))])
    both = solve(get_solver(solver_name), system.matrix, right)
    assert both.shape == right.shape
    for column in range(2):
        alone = scipy.sparse.linalg.spsolve(system.matrix.tocsc(), right[:, column])
        agreement = 1e-4 if solver_name in ITERATIVE else 1e-6
        np.testing.assert_allclose(both[:, column], alone, rtol=agreement, atol=agreement * np.abs(alone).max())


def test_matrix_is_canonical_csr_with_positive_diagonal():
    for system in SYSTEMS.values():
        matrix = system.matrix
        assert matrix.has_canonical_format
        assert np.all(matrix.diagonal() > 0)
        assert np.all(np.diff(matrix.indptr) >= 1)


def test_singular_system_raises_a_clear_error():
    matrix = scipy.sparse.csr_matrix(np.array([[1.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(SolverError, match="solver 'superlu' failed") as failure:
        solve(get_solver("superlu"), matrix, np.array([1.0, 2.0]))
    assert "--solver superlu" not in str(failure.value)  # No advice to try the solver that failed
    assert "time step" in str(failure.value)
    with pytest.raises(SolverError, match="--solver superlu"):  # Another solver's failure points to SuperLU
        solve(get_solver("gmres"), matrix, np.array([1.0, 2.0]))


def test_unavailable_solver_names_itself():
    from pycpm.linalg import SolverUnavailable

    with pytest.raises(SolverUnavailable, match="registered"):
        get_solver("no-such-solver")


def _manufactured_error(cells: int, compressibility: float = 0.0) -> float:
    """Solve lap p - c p = f on a perturbed unit square with p exact on a boundary band (c > 0: the air rows of
    Eq. 21)."""
    spacing = 1.0 / cells
    rng = np.random.default_rng(cells)
    axis = np.arange(-2, cells + 3)
    nodes = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    points = (nodes + rng.uniform(-0.2, 0.2, nodes.shape)) * spacing
    exact = np.sin(np.pi * points[:, 0]) * np.sinh(points[:, 1]) + points[:, 0] ** 2
    forcing = np.full(len(points), 2.0) - (np.pi**2 - 1.0) * np.sin(np.pi * points[:, 0]) * np.sinh(points[:, 1])
    forcing -= compressibility * exact
    neighbours = find_neighbours(points, influence_radius(spacing))
    coefficients = taylor_coefficients(points, neighbours, spacing)
    inside = np.all((nodes >= 0) & (nodes <= cells), axis=1)
    role = np.where(inside, ppe.Role.UNKNOWN, ppe.Role.DIRICHLET).astype(np.int8)
    known = np.where(inside, 0.0, exact)
    include = np.ones(neighbours.n_pairs, bool)
    rows = ppe.Rows(coefficients.laplacian, forcing, None, np.full(len(points), compressibility))
    system = ppe.assemble(
        neighbours, include, rows, role, np.full(len(points), -1), np.zeros(len(points)), known, np.zeros(len(points))
    )
    x = solve(get_solver("superlu"), system.matrix, system.rhs)
    return float(np.sqrt(np.mean((x - exact[system.particle_of_row]) ** 2)))


def test_manufactured_poisson_problem_converges():
    errors = np.array([_manufactured_error(n) for n in (16, 32, 64)])
    orders = -np.diff(np.log(errors)) / np.log(2.0)
    # Measured: RMS errors 7.5e-4, 1.7e-4, 4.0e-5, orders 2.17 and 2.07: the solution
    # converges at second order although the perturbed Laplacian is first order pointwise.
    assert errors[-1] < 1e-4
    assert orders == pytest.approx([2.0, 2.0], abs=0.25)


def test_compressible_rows_converge():
    # The air rows' diagonal term c p (Eq. 21) as strong as the Laplacian at this scale (c = 50 against pi^2):
    # measured RMS errors 2.1e-4, 4.7e-5, 1.2e-5 (orders 2.13, 2.04), second order as without it.
    errors = np.array([_manufactured_error(n, compressibility=50.0) for n in (16, 32, 64)])
    orders = -np.diff(np.log(errors)) / np.log(2.0)
    assert errors[-1] < 1e-4
    assert orders == pytest.approx([2.0, 2.0], abs=0.25)


@pytest.mark.slow  # 20 s: 60 steps of the 40-across dam break
def test_mean_rows_are_balanced_without_changing_the_solution(monkeypatch):
    # Wall rows (shares summing to one, unit diagonal) scaled to the fluid rows' couplings to them.
    # On this 3213-unknown dam-break system (L0 = 0.0025 m, 60 steps of 1 ms) a classical-AMG
    # V-cycle reduced the residual by 0.865 per cycle unbalanced and by 0.39 balanced (the default band numerics).
    import pyamg

    calls, assemble = [], ppe.assemble
    monkeypatch.setattr(ppe, "assemble", lambda *args: calls.append(args) or assemble(*args))
    band = ["numerics.surface_shifting=false", "numerics.surface_viscosity=0.1"]
    case = load_case("dam-break", ["particle_spacing=0.0025", *band]).case
    stepper = stepper_for(case, build_particles(case), "superlu")
    for _ in range(60):
        stepper.step(0.001)
    args = calls[-1]
    balanced, plain = assemble(*args), assemble(*args[:-1])
    mean = args[-1][balanced.particle_of_row]
    assert mean.sum() > 100
    for system, share in ((balanced, 0.1), (plain, None)):  # Mean rows' diagonal against the fluid rows'
        diagonal = system.matrix.diagonal()
        ratio = np.median(diagonal[mean]) / np.median(diagonal[~mean])
        assert ratio > share if share else ratio < 0.01
    solutions = [scipy.sparse.linalg.spsolve(s.matrix.tocsc(), s.rhs) for s in (balanced, plain)]
    np.testing.assert_allclose(solutions[0], solutions[1], rtol=0, atol=1e-9 * np.abs(solutions[1]).max())
    residuals = []
    pyamg.ruge_stuben_solver(balanced.matrix).solve(balanced.rhs, tol=1e-8, maxiter=40, residuals=residuals)
    assert (residuals[-1] / residuals[0]) ** (1.0 / (len(residuals) - 1)) < 0.5


def test_auto_picks_by_size():
    solver = get_solver("auto")
    small = SYSTEMS["dam-break"]
    solve(solver, small.matrix, small.rhs)
    assert solver.residual_limit == 1e-8  # The direct solver took it
    large = scipy.sparse.diags([-1.0, 4.0, -1.0], [-1, 0, 1], shape=(5_000, 5_000), format="csr")
    x = solve(solver, large, np.ones(5_000))
    assert solver.residual_limit == 1e-4  # AMG took it
    assert np.linalg.norm(large @ x - 1.0) / np.sqrt(5_000) < 1e-4
    solve(solver, large[:3_000, :3_000].tocsr(), np.ones(3_000))
    assert solver.residual_limit == 1e-8
    # A 3D-like system (27-point stencil, 27 entries a row) goes to AMG from 1000 unknowns.
    band = scipy.sparse.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(12, 12))
    cube = scipy.sparse.kron(band, scipy.sparse.kron(band, band))
    wide = (27.0 * scipy.sparse.identity(12**3) - cube).tocsr()
    assert wide.nnz > 20 * wide.shape[0]
    solve(solver, wide, np.ones(12**3))
    assert solver.residual_limit == 1e-4
    solve(solver, wide[:900, :900].tocsr(), np.ones(900))
    assert solver.residual_limit == 1e-8


@pytest.mark.parametrize("failure", ["wrong", "raises"])
def test_auto_solves_again_directly_where_amg_fails(failure, monkeypatch):
    # A system that AMG leaves unsolved (a wrong answer, or an error) is not the end of the run: the direct
    # solver takes it, the solver counts it, and the registry checks the direct solver's residual.
    from pycpm.linalg.solvers import Amg

    def fail(self, matrix, rhs, initial_guess=None, limits=None):
        if failure == "raises":
            raise ArithmeticError("breakdown")
        return np.zeros_like(rhs)

    monkeypatch.setattr(Amg, "solve", fail)
    solver = get_solver("auto")
    large = scipy.sparse.diags([-1.0, 4.0, -1.0], [-1, 0, 1], shape=(5_000, 5_000), format="csr")
    x = solve(solver, large, np.ones(5_000))
    assert solver.fallbacks == 1 and solver.residual_limit == 1e-8
    assert np.linalg.norm(large @ x - 1.0) / np.sqrt(5_000) < 1e-8


def test_amg_tolerance_leaves_the_flow_unchanged():
    # 40 steps of the collapsing dam break with AMG-BiCGStab (relative tolerance 1e-5) and
    # with the direct SuperLU: the pressures agree to 0.1 % of the largest.
    pressures = {}
    for name in ("superlu", "amg"):
        case = load_case("dam-break", ["particle_spacing=0.01"]).case
        stepper = stepper_for(case, build_particles(case), name)
        for _ in range(40):
            stepper.step(0.002)
        pressures[name] = stepper.particles.pressure - case.atmospheric_pressure
    scale = np.abs(pressures["superlu"]).max()
    assert scale > 1000.0
    assert np.abs(pressures["amg"] - pressures["superlu"]).max() < 1e-3 * scale


def test_amg_tolerance_holds_the_impact_pressure():
    # The dam break's surge hitting the far wall (the first step, from t = 0.2 s, whose pressure exceeds three
    # times the column's hydrostatic head): that step's system solved by AMG-BiCGStab from the previous
    # pressure, as in a run, agrees with SuperLU's to 0.1 % of the largest pressure (measured: 2x10^-5).
    # Without the blended surface rows and with the one-step divergence removal: the sharpest impact system
    # (and the default band numerics, which the figure above was measured with).
    band = ["numerics.surface_shifting=false", "numerics.surface_viscosity=0.1"]
    case = load_case("dam-break", ["particle_spacing=0.004", "numerics.divergence_relaxation=0", *band]).case
    case = case.model_copy(update={"numerics": case.numerics.model_copy(update={"surface_blend": None})})
    stepper = stepper_for(case, build_particles(case), "superlu")
    impact = 3 * case.fluids["water"].density * 9.81 * 0.2  # The impact, not the hydrostatics
    for _ in range(600):
        previous = stepper.particles.pressure - case.atmospheric_pressure
        stepper.step(0.0004)
        if stepper.time > 0.2 and (stepper.particles.pressure - case.atmospheric_pressure).max() > impact:
            break
    else:
        pytest.fail("no impact above three hydrostatic heads by t = 0.24 s")
    system = stepper.last_system
    exact = solve(get_solver("superlu"), system.matrix, system.rhs)
    assert np.abs(exact).max() > impact
    amg = solve(get_solver("amg"), system.matrix, system.rhs, previous[system.particle_of_row])
    assert np.abs(amg - exact).max() < 1e-3 * np.abs(exact).max()


@pytest.mark.parametrize("solver_name", ["amg", "gmres"])
def test_a_loosened_column_is_solved_to_its_own_limit(solver_name):
    # The split source asks 1e-3 of the position potential; the pressure keeps the solver's limit.
    # 1e-2 here: on this 207-unknown system AMG reaches 1e-7 in the iteration that passes 1e-4.
    system = SYSTEMS["dam-break"]
    right = np.column_stack([system.rhs, system.rhs])
    x = solve(get_solver(solver_name), system.matrix, right, limits=[None, 1e-2])
    residual = np.linalg.norm(system.matrix @ x - right, axis=0) / np.linalg.norm(right, axis=0)
    own = 1e-4 if solver_name == "amg" else 1e-8
    assert residual[0] < own and residual[1] < 1e-2
    assert residual[1] > 10 * residual[0]  # It did stop earlier


def test_one_and_two_threads_give_the_same_flow():
    import numba

    from pycpm.parallel import set_threads

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one core only")
    states = []
    for threads in (1, 2):
        set_threads(threads)
        case = load_case("dam-break", ["particle_spacing=0.01"]).case
        stepper = stepper_for(case, build_particles(case), "superlu")
        for _ in range(30):
            stepper.step(0.002)
        states.append((stepper.particles.position.copy(), stepper.particles.pressure.copy()))
    set_threads(numba.config.NUMBA_NUM_THREADS)
    (r1, p1), (r2, p2) = states
    np.testing.assert_allclose(r2, r1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p2, p1, rtol=1e-10, atol=1e-8)


def _pressures_after_a_step(blend, lift):
    """Gauge pressures, positions and fluid flags after one step of the resting tank at L0 = 0.01 m, its top
    particle at x = 0.2 m lifted by ``lift`` L0, in the order of the particles at a reference run's positions
    (the step reorders the particles)."""
    overrides = ["particle_spacing=0.01"] + ([] if blend is None else [f"numerics.surface_blend={blend}"])
    case = load_case("hydrostatic", overrides).case
    particles = build_particles(case)
    fluid = particles.kind == Kind.FLUID
    x, y = particles.position[:, 0], particles.position[:, 1]
    particles.position[fluid & np.isclose(x, 0.2) & np.isclose(y, y[fluid].max()), 1] += lift * 0.01
    start = particles.position.copy()
    stepper = stepper_for(case, particles, "superlu")
    stepper.step(0.001)
    _, order = scipy.spatial.cKDTree(particles.position).query(start)
    pressure = particles.pressure[order] - case.atmospheric_pressure
    return pressure, start, (particles.kind == Kind.FLUID)[order]


def test_blended_rows_move_a_pressure_towards_atmospheric_as_its_void_opens():
    # The particle under the lifted one has a void-ball clearance of 0.875 (surface fraction 0.5 at
    # onset 0.75): its row is half its PPE row, half p = p_atm, so its pressure about halves; the bulk
    # (fraction 0) keeps its pressure, and without the lift the blend changes nothing.
    plain, position, fluid = _pressures_after_a_step(None, 0.875)
    blended, _, _ = _pressures_after_a_step(0.75, 0.875)
    under = np.flatnonzero(fluid & np.isclose(position[:, 0], 0.2) & np.isclose(position[:, 1], 0.19))
    assert len(under) == 1  # The lattice's top layer is at y = 0.2 m
    ratio = blended[under[0]] / plain[under[0]]
    assert 0.3 < ratio < 0.7
    deep = fluid & (position[:, 1] < 0.1)
    np.testing.assert_allclose(blended[deep], plain[deep], rtol=0.01)
    resting_plain, _, _ = _pressures_after_a_step(None, 0.0)
    resting_blended, _, _ = _pressures_after_a_step(0.75, 0.0)
    np.testing.assert_array_equal(resting_blended, resting_plain)
