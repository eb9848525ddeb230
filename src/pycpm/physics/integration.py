"""Time integration of the fluid particles (seed §3.1): the predictor's drift (Eqs. 3-4), the corrector's
velocity and position updates (Eqs. 11-12) and the time-step bound of Eq. (13).

``euler`` is the seed's r* = r + dt v*, r = r^n + dt v^(n+1); ``verlet`` drifts half a step on each side
of the pressure, r* = r + dt v^n / 2 and r = r* + dt v^(n+1) / 2, which makes the map of an oscillation
symplectic and second order (docs/theory.md, "The time step": time integration).
"""

import math

import numba
import numpy as np

from pycpm.physics.model import Model

#: The time step keeps at least this many steps in the shortest natural period of a closed air pocket
#: (air.pocket_period).
STEPS_PER_POCKET_PERIOD = 20


@numba.njit(cache=True, parallel=True)
def predict(positions, velocities, is_fluid, viscosity, viscous, gravity, dt, verlet):
    """Eqs. (3)-(4) for the fluid: v* = v + dt (nu lap v + g) and r* = r + dt v*, or with ``verlet``
    the half drift r* = r + dt v / 2; wall and dummy particles keep theirs.

    Returns (r*, v*) as new arrays; ``viscosity`` is each particle's kinematic viscosity nu.
    """
    n, dim = positions.shape
    predicted = np.empty((n, dim))
    predicted_velocity = np.empty((n, dim))
    for i in numba.prange(n):
        for a in range(dim):
            v = velocities[i, a]
            x = positions[i, a]
            if is_fluid[i]:
                if verlet:
                    x += 0.5 * dt * v
                v += dt * (viscosity[i] * viscous[i, a] + gravity[a])
                if not verlet:
                    x += dt * v
            predicted_velocity[i, a] = v
            predicted[i, a] = x
    return predicted, predicted_velocity


@numba.njit(cache=True, parallel=True)
def add_scaled(target, selected, factor, values):
    """target_i += factor values_i for the ``selected`` particles, in place (Eq. 11: v = v* - dt grad(p)/rho)."""
    n, dim = target.shape
    for i in numba.prange(n):
        if selected[i]:
            for a in range(dim):
                target[i, a] += factor * values[i, a]


@numba.njit(cache=True, parallel=True)
def advance(positions, start, predicted, velocities, is_fluid, dt, verlet):
    """Eq. (12) into ``positions``: r = r^n + dt v for the fluid, or with ``verlet`` the second half
    drift r = r* + dt v / 2; wall and dummy particles at their r*."""
    n, dim = positions.shape
    for i in numba.prange(n):
        for a in range(dim):
            if not is_fluid[i]:
                positions[i, a] = predicted[i, a]
            elif verlet:
                positions[i, a] = predicted[i, a] + 0.5 * dt * velocities[i, a]
            else:
                positions[i, a] = start[i, a] + dt * velocities[i, a]


@numba.njit(cache=True, parallel=True)
def largest_speed(velocities, is_fluid):
    """max |v_i| over the fluid particles (0 without any)."""
    n, dim = velocities.shape
    largest = 0.0
    for i in numba.prange(n):
        if is_fluid[i]:
            s = 0.0
            for a in range(dim):
                s += velocities[i, a] * velocities[i, a]
            largest = max(largest, s)
    return math.sqrt(largest)


def time_step_bounds(
    model: Model, velocity: np.ndarray, is_fluid: np.ndarray, pocket_period: float = math.inf
) -> dict[str, float]:
    """The bounds of the time step [s], by name: Eq. (13)'s C_max L0 / v_max (``courant``), its value at rest
    C_max sqrt(L0 / |g|) (``rest``), viscosity L0^2 / (8 nu) with the largest of the fluids' and the surface
    band's nu (``viscosity``), the case's ``time_step.max`` and ``air pocket``: the shortest natural period of a
    closed air pocket (air.pocket_period) over STEPS_PER_POCKET_PERIOD. A bound that does not apply is
    left out; none at all: {"courant": inf}."""
    speed = largest_speed(velocity, is_fluid)
    cfl, spacing = model.cfl, model.spacing
    bounds = {"courant": np.inf if speed == 0.0 else cfl * spacing / speed}
    g = float(np.linalg.norm(model.gravity))
    if g > 0:
        bounds["rest"] = cfl * math.sqrt(spacing / g)
    nu = max(max(f.viscosity / f.density for f in model.fluids), model.surface_viscosity)
    if nu > 0:
        bounds["viscosity"] = 0.125 * spacing**2 / nu
    if model.max_time_step is not None:
        bounds["time_step.max"] = model.max_time_step
    if pocket_period < math.inf:
        bounds["air pocket"] = pocket_period / STEPS_PER_POCKET_PERIOD
    return {name: float(value) for name, value in bounds.items()}
