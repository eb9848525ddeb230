"""Taylor-series weighted-least-squares derivatives of CPM (Eqs. 14-19 of Luo & Koh 2017).

For particle i and neighbour j, with P_j the Taylor basis of the offset r_j - r_i
(Eq. 14) and w_j the least-squares weight, M_i = sum_j w_j^2 P_j P_j^T and the
per-pair coefficient vector is C_ij = w_j^2 M_i^-1 P_j (Eqs. 15-17). pycpm stores
only what the solver uses, aligned with the neighbour CSR: the gradient
coefficients (``dim`` per pair) and the Laplacian coefficient (the sum of the pure
second-derivative entries). The two-phase forms (Eqs. 18-19) weight each pair by
2 / (rho_i + rho_j).

Fallback for poor fits. The moment matrix is equilibrated to unit diagonal and
Cholesky-factored; a pivot below ``MIN_PIVOT`` (1e-6) means the neighbours cannot
support that Taylor term. Then
- order 2: all pivots pass, gradient and Laplacian exact for quadratics;
- order 1: a second-order pivot fails (e.g. neighbours on only two rows), or,
  with ``positive=True`` (the PPE's choice), the second-order Laplacian has a
  negative weight (a lopsided cloud: a splash, a thin jet). The gradient comes
  from the linear fit (exact for linear fields); its Laplacian is zero, or with
  ``positive=True`` has positive weights C_ij = 2 d w_j^2 / sum_k w_k^2 r_k^2, exact
  for |r - r_i|^2 only but with a maximum principle: a PPE row with negative
  weights can have a diagonal near zero, and one such row in a dam-break splash
  (weights -1.55 to 1.43 / L0^2, diagonal 7e-4 / L0^2) took 399 kPa among
  neighbours at 0 to 59 kPa. Likewise a particle with fewer than
  ``SECOND_ORDER_MARGIN`` (3) neighbours beyond the Taylor terms (8 in 2D, 12 in
  3D), whose second-order fit nearly interpolates them (a crest particle of the
  sea-wall run with six took 16.7 kPa among neighbours below 2 kPa). A fit capped
  at order 1 (``max_order``) has no Laplacian;
- a gradient the neighbours resolve poorly (an eigenvalue of the gradient block
  of the moment matrix below ``GRADIENT_EIGENVALUE`` = 1e-2 of the largest:
  neighbours on one line, or two of them within 11.4 degrees of one, as at a
  splash's tip) is projected on the directions they resolve: the least-squares
  gradient through the truncated eigen-decomposition, exact for linear fields
  along those directions and zero across them, instead of the pressure
  difference along a line amplified across it (order 1, positive Laplacian as
  above);
- order 0: no direction resolved (an isolated particle); all coefficients are zero.
``TaylorCoefficients.fit_order`` records which applies to each particle, so that
the physics can treat such particles deliberately; no coefficient is ever NaN.
"""

from dataclasses import dataclass

import numpy as np

from pycpm.neighbors import NeighbourList, find_neighbours
from pycpm.operators import _taylor_kernels as kernels
from pycpm.operators.weights import influence_radius

# Particles per task in the parallel coefficient kernel (scratch is allocated per task).
_CHUNK = 256

MIN_PIVOT = kernels.MIN_PIVOT
SECOND_ORDER_MARGIN = kernels.SECOND_ORDER_MARGIN

_NO_DENSITY = np.empty(0)
_ALL_PAIRS = np.empty(0, dtype=np.bool_)  # An empty mask: every pair
_NO_LIMIT = np.empty(0, dtype=np.int8)  # No cap on any fit


@dataclass(frozen=True)
class TaylorCoefficients:
    """Operator coefficients aligned with a :class:`NeighbourList`."""

    gradient: np.ndarray  # (n_pairs, dim): C_ij for d/dx_a (Eq. 16)
    laplacian: np.ndarray  # (n_pairs,): sum of C_ij for d2/dx_a2 (Eq. 17)
    fit_order: np.ndarray  # (n,) int8: 2, 1 or 0, see the module docstring


def taylor_coefficients(
    positions: np.ndarray,
    neighbours: NeighbourList,
    particle_spacing: float,
    include: np.ndarray | None = None,
    max_order: np.ndarray | None = None,
    positive: bool = False,
) -> TaylorCoefficients:
    """Coefficients of every particle's fit from its neighbours at ``positions``.

    ``include`` (one flag per pair of the neighbour list) leaves pairs out of the
    fit; their coefficients are zero. The time step uses it to keep dry wall
    particles out of the stencils of wetted particles. ``max_order`` (one int8 per
    particle) caps each fit: 1 asks for the first-order fit, 0 for none (zero
    coefficients), 2 leaves it to the neighbours.
    """
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    if positions.shape[0] != neighbours.n_particles:
        raise ValueError(f"{positions.shape[0]} positions for a neighbour list of {neighbours.n_particles}")
    if include is None:
        include = _ALL_PAIRS
    elif include.shape != (neighbours.n_pairs,):
        raise ValueError(f"include has shape {include.shape}, expected ({neighbours.n_pairs},)")
    if max_order is None:
        max_order = _NO_LIMIT
    elif max_order.shape != (neighbours.n_particles,):
        raise ValueError(f"max_order has shape {max_order.shape}, expected ({neighbours.n_particles},)")
    fit = kernels.coefficients_2d if positions.shape[1] == 2 else kernels.coefficients_3d
    gradient, laplacian, order = fit(
        positions,
        neighbours.offsets,
        neighbours.indices,
        np.ascontiguousarray(include, dtype=np.bool_),
        np.ascontiguousarray(max_order, dtype=np.int8),
        float(particle_spacing),
        float(neighbours.influence_radius),
        positive,
        _CHUNK,
    )
    return TaylorCoefficients(gradient, laplacian, order)


def gradient(coefficients: TaylorCoefficients, neighbours: NeighbourList, values) -> np.ndarray:
    """Gradient of a particle field, Eq. (16): sum_j C_ij (f_j - f_i)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    return kernels.apply_gradient(neighbours.offsets, neighbours.indices, coefficients.gradient, values, _NO_DENSITY)


def laplacian(coefficients: TaylorCoefficients, neighbours: NeighbourList, values) -> np.ndarray:
    """Laplacian of a particle field, Eq. (17) summed over the axes."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    return kernels.apply_laplacian(neighbours.offsets, neighbours.indices, coefficients.laplacian, values, _NO_DENSITY)


def divergence(coefficients: TaylorCoefficients, neighbours: NeighbourList, vectors) -> np.ndarray:
    """Divergence of a vector field ``(n, dim)``: the trace of its Eq. (16) gradient."""
    vectors = np.ascontiguousarray(vectors, dtype=np.float64)
    return kernels.apply_divergence(neighbours.offsets, neighbours.indices, coefficients.gradient, vectors)


def vector_laplacian(coefficients: TaylorCoefficients, neighbours: NeighbourList, vectors) -> np.ndarray:
    """Laplacian of every component of a vector field ``(n, dim)``."""
    vectors = np.ascontiguousarray(vectors, dtype=np.float64)
    return kernels.apply_vector_laplacian(neighbours.offsets, neighbours.indices, coefficients.laplacian, vectors)


def pair_weights(neighbours: NeighbourList, density, interface_distance=None) -> np.ndarray:
    """The weights f_ij = 1 / rho_ij of Eqs. (18)-(19), one per pair.

    Eqs. (18)-(19) take rho_ij = (rho_i + rho_j)/2, the mean density along the pair's
    segment when the interface halves it, as it does the nearest and diagonal pairs
    across a lattice interface, but not a pair 2 L0 apart with the interface L0/2 from
    one end (rho_ij = 3/4 rho_w + 1/4 rho_a). Given each particle's distance d to the
    interface (``interface_distance``), rho_ij = (rho_i d_i + rho_j d_j) / (d_i + d_j) is
    the segment mean for a flat interface, and the seed's form when d_i = d_j.
    """
    density = np.ascontiguousarray(density, dtype=np.float64)
    distance = _NO_DENSITY if interface_distance is None else np.ascontiguousarray(interface_distance, np.float64)
    return kernels.pair_weights(neighbours.offsets, neighbours.indices, density, distance)


def two_phase_gradient(coefficients: TaylorCoefficients, neighbours: NeighbourList, values, weights) -> np.ndarray:
    """(grad p / rho)_i = sum_j f_ij C_ij (p_j - p_i), Eq. (18), with f_ij from :func:`pair_weights`."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    return kernels.apply_gradient(neighbours.offsets, neighbours.indices, coefficients.gradient, values, weights)


def two_phase_laplacian(coefficients: TaylorCoefficients, neighbours: NeighbourList, values, weights) -> np.ndarray:
    """(div(grad p / rho))_i = sum_j f_ij C_ij (p_j - p_i), Eq. (19), with f_ij from :func:`pair_weights`."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    return kernels.apply_laplacian(neighbours.offsets, neighbours.indices, coefficients.laplacian, values, weights)


def taylor_derivatives(points, values, particle_spacing: float):
    """Gradient ``(n, dim)`` and Laplacian ``(n,)`` of ``values`` sampled at ``points``.

    Any point cloud of dimension 2 or 3; the influence radius is 2.1 x spacing.
    This is the solver's own path: neighbour list, coefficients, application.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    values = np.ascontiguousarray(values, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (n, 2) or (n, 3), got {points.shape}")
    if values.shape != (points.shape[0],):
        raise ValueError(f"values must have shape ({points.shape[0]},), got {values.shape}")
    if not particle_spacing > 0:
        raise ValueError(f"particle_spacing must be positive, got {particle_spacing}")
    neighbours = find_neighbours(points, influence_radius(particle_spacing))
    coefficients = taylor_coefficients(points, neighbours, particle_spacing)
    return gradient(coefficients, neighbours, values), laplacian(coefficients, neighbours, values)
