"""The velocity part of the PPE source (physics/pressure_system.velocity_source) and its advective term."""

from types import SimpleNamespace

import numpy as np
import pytest

from pycpm.case import load_case
from pycpm.generation import build_particles
from pycpm.neighbours import find_neighbours
from pycpm.operators import divergence, influence_radius, taylor_coefficients
from pycpm.physics import pressure_system
from pycpm.stepping import liquid_height, model_of

SPACING = 0.01


def _linear_flow(lattice, dim, matrix, offset):
    nodes, points = lattice(dim, 8, SPACING, 0.15, seed=dim, margin=2)
    neighbours = find_neighbours(points, influence_radius(SPACING))
    coefficients = taylor_coefficients(points, neighbours, SPACING)
    flow = points @ matrix.T + offset
    inner = np.all((nodes >= 0) & (nodes <= 8), axis=1)
    return neighbours, coefficients, flow, inner


@pytest.mark.parametrize("dim", [2, 3])
def test_advective_source_is_minus_grad_u_double_dot_its_transpose(lattice, dim):
    matrix = np.arange(1.0, dim * dim + 1).reshape(dim, dim) - 2.5  # u = A x + b, grad u : grad u^T = tr(A A)
    neighbours, coefficients, flow, inner = _linear_flow(lattice, dim, matrix, np.full(dim, 0.3))
    advection = pressure_system.advective_source(coefficients, neighbours, flow)
    assert advection[inner] == pytest.approx(-np.trace(matrix @ matrix), rel=1e-9)


def test_velocity_source_relaxes_only_the_left_over_divergence(lattice):
    matrix = np.array([[0.4, 1.5], [-0.7, 0.9]])
    neighbours, coefficients, flow, inner = _linear_flow(lattice, 2, matrix, np.zeros(2))
    flow_divergence = divergence(coefficients, neighbours, flow)
    dt = 1e-4
    off = SimpleNamespace(divergence_relaxation=None)
    assert np.array_equal(
        pressure_system.velocity_source(off, coefficients, neighbours, flow, flow_divergence, dt),
        flow_divergence / dt,
    )
    tau = 4 * dt
    relaxed = pressure_system.velocity_source(
        SimpleNamespace(divergence_relaxation=tau), coefficients, neighbours, flow, flow_divergence, dt
    )
    advection = -np.trace(matrix @ matrix)
    left_over = np.trace(matrix) / dt - advection  # div(v*)/dt = tr(A)/dt here, all of it left over but the advection
    assert relaxed[inner] == pytest.approx(advection + left_over * (1 - np.exp(-dt / tau)), rel=1e-9)
    # A compressible liquid's rows keep the whole divergence (its compression).
    whole = np.zeros(len(flow), bool)
    whole[::2] = True
    mixed = pressure_system.velocity_source(
        SimpleNamespace(divergence_relaxation=tau), coefficients, neighbours, flow, flow_divergence, dt, whole
    )
    np.testing.assert_array_equal(mixed[whole], flow_divergence[whole] / dt)
    np.testing.assert_array_equal(mixed[~whole], relaxed[~whole])


def test_error_compensation_weights_each_error_by_the_others_size():
    """Khayyer & Gotoh's (2011) term: zero at rest and where the density is unmeasured; compressed water that is
    still being compressed gets a more negative source (a higher pressure) from both of its parts."""
    dt, rho0 = 1e-4, 1000.0
    divergence = np.array([0.0, -2.0, -2.0, 3.0, -2.0])
    density = np.array([1001.0, 1000.0, 1002.0, 1002.0, 1002.0])
    reference = np.full(5, rho0)
    error = (reference - density) / reference / dt**2
    error[4] = 0.0  # Unmeasured (near the surface): masked by ``sources``
    term = pressure_system.error_compensation(divergence, density, reference, error, dt)
    relative = np.abs(density - rho0) / rho0
    assert term[0] == 0.0 and term[1] == 0.0 and term[4] == 0.0  # At rest, no density error, unmeasured
    assert term[2] == pytest.approx(relative[2] * -2.0 / dt + 2.0 * dt * error[2], rel=1e-12)
    assert term[2] < 0.0 and relative[2] * -2.0 / dt < 0.0 and 2.0 * dt * error[2] < 0.0
    assert term[3] == pytest.approx(relative[3] * 3.0 / dt + 3.0 * dt * error[3], rel=1e-12)


def test_relaxed_divergence_decays_as_exp_minus_t_over_tau_whatever_the_step():
    tau, dt = 1e-3, 3e-4
    left = {n: (1 - pressure_system.relaxed_fraction(dt / n, tau)) ** n for n in (1, 2, 7)}
    assert left == pytest.approx({n: np.exp(-dt / tau) for n in left}, rel=1e-12)
    assert pressure_system.relaxed_fraction(dt, None) == 1.0


def test_auto_relaxation_time_is_one_spacing_at_the_fall_speed_of_the_liquid_height():
    case = load_case("dam-break").case  # A 0.1 x 0.2 m column at L0 = 2.5 mm
    particles = build_particles(case)
    assert liquid_height(case, particles) == pytest.approx(0.2, rel=1e-12)
    model = model_of(case, particles)
    expected = 0.0025 / np.sqrt(2 * 9.81 * 0.2)  # 1.26 ms
    assert model.numerics.divergence_relaxation == pytest.approx(expected, rel=1e-12)
    off = load_case("dam-break", ["numerics.divergence_relaxation=0"]).case
    assert model_of(off, particles).numerics.divergence_relaxation is None
    no_gravity = load_case("dam-break", ["gravity=[0.0, 0.0]"]).case
    assert model_of(no_gravity, particles).numerics.divergence_relaxation is None
