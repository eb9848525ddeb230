"""What one time step carries from stage to stage: the prediction at r* and what the particles see there."""

from dataclasses import dataclass

import numpy as np

from pycpm.neighbours import NeighbourList
from pycpm.operators import TaylorCoefficients
from pycpm.physics.air import Phases
from pycpm.physics.trapped_gas import TrappedGas


@dataclass
class Prediction:
    """The predictor's result (Eqs. 3-4) with the moving walls placed for the step."""

    fluid: np.ndarray  # Per particle: Kind.FLUID (computed once a step)
    start: np.ndarray  # r^n
    position: np.ndarray  # r*
    velocity: np.ndarray  # v*
    gravity: np.ndarray  # Per particle, g - a_wall for moving-wall particles, g elsewhere
    walls: object | None  # The moving walls' state at t + dt (rows, position, velocity, acceleration, normal)


@dataclass
class Surroundings:
    """What every particle sees at r*: neighbours, free surface, wall states, phases and the operators."""

    neighbours: NeighbourList
    surface: np.ndarray  # Free-surface fluid
    near_surface: np.ndarray  # Surface particles and those with one in their support
    wet: np.ndarray  # Fluid, and wall and dummy particles below the water
    include: np.ndarray  # Per pair: both particles wet
    held: np.ndarray  # Surface particles whose pressure is their neighbours' mean (voids in air)
    phases: Phases
    fluid_neighbours: np.ndarray  # Per particle, how many fluid neighbours
    coefficients: TaylorCoefficients  # Eqs. (14)-(17) at r*
    weights: np.ndarray  # Per pair, f_ij of Eqs. (18)-(19)
    density: np.ndarray  # rho* of Eq. (6)
    pocket_period: float  # The closed air pockets' shortest natural period (air.pocket_period) [s]; inf: none
    trapped: TrappedGas  # The closed voids' gas (trapped_gas)
    void_pressure: np.ndarray | None  # Per particle, the gauge pressure of the trapped void it borders; None: off
