"""The parameters the time step runs on: plain values, so that the physics does not depend on the case files
(the run layer builds them from a case, :func:`pycpm.stepping.model_of`)."""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FluidModel:
    """One fluid: incompressible water (optionally slightly compressible) or polytropic air (Eq. 20)."""

    density: float  # rho_0 [kg/m^3]; of a compressible fluid, at the atmospheric pressure
    viscosity: float  # Dynamic viscosity mu [Pa s]
    compressible: bool  # Polytropic gas (Eqs. 20-21)
    gamma: float  # Polytropic exponent of Eq. (20)
    sound_speed: float | None  # Artificial sound speed c of a slightly compressible liquid [m/s]; None: incompressible
    vapour_pressure: float  # Absolute pressure [Pa] at which a liquid cavitates (its solved pressure's floor)


@dataclass(frozen=True)
class Numerics:
    """The numerical choices of the step (their meaning: docs/case-file.md, ``[numerics]``)."""

    time_integration: str  # "euler" or "verlet"
    pressure_source: str  # "split", "mixed" or "density"
    density_relaxation: float  # alpha of the density-error term
    error_compensation: bool  # Khayyer & Gotoh's (2011) error-compensating source added to the pressure's
    divergence_relaxation: float | None  # tau [s] over which the left-over divergence is removed; None: one step
    clamp_negative_pressure: bool
    collision_distance: float  # In units of L0; 0: off
    collision_restitution: float
    shifting: float  # A of D = A h U dt; 0: off
    surface_shifting: bool  # Shift the free-surface band along the surface too
    trapped_gas: bool  # Closed voids of a run with air keep their gas on the adiabat
    surface_viscosity: float  # beta of the band viscosity nu = beta L0 sqrt(|g| L0); 0: off
    surface_blend: float | None  # Void-ball clearance from which surface rows are blended; None: off
    reorder_interval: int  # Steps between reorderings of the particles by cell


@dataclass(frozen=True)
class Model:
    """Everything the time step needs besides the particles and the moving walls."""

    spacing: float  # L0 [m]
    gravity: np.ndarray  # [m/s^2], shape (dim,)
    atmospheric_pressure: float  # [Pa]
    fluids: tuple[FluidModel, ...]  # Indexed by ParticleSet.fluid
    numerics: Numerics
    cfl: float  # C_max of Eq. (13)
    max_time_step: float | None  # [s]
    liquid_height: float  # h of the liquid at the start along gravity [m] (stepping.liquid_height); 0: none

    @property
    def surface_viscosity(self) -> float:
        """nu = beta L0 sqrt(|g| L0) of the free-surface band's pairwise viscosity [m^2/s]."""
        return (
            self.numerics.surface_viscosity * self.spacing * float(np.sqrt(np.linalg.norm(self.gravity) * self.spacing))
        )

    def per_fluid(self, name: str) -> np.ndarray:
        """The fluids' attribute ``name`` as an array indexed by fluid."""
        return np.array([getattr(f, name) for f in self.fluids])


def relaxation_time(spacing: float, gravity: np.ndarray, liquid_height: float) -> float | None:
    """tau = L0 / sqrt(2 |g| h) [s]: the time a particle that has fallen through the liquid's height h takes to
    cross one spacing, the time over which the wall's particle layer stops it when it arrives; None (the
    one-step removal) without gravity or liquid."""
    speed = float(np.sqrt(2.0 * np.linalg.norm(gravity) * liquid_height))
    return None if speed == 0.0 else spacing / speed
