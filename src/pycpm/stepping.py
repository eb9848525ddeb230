"""The time step of a case: the physics model (:class:`pycpm.physics.model.Model`) and its stepper, built from
a validated case (this is where the case layer meets the physics)."""

from dataclasses import fields

import numpy as np

from pycpm.case.schema import Case
from pycpm.motion import MovingWalls
from pycpm.particles import Kind, ParticleSet
from pycpm.physics.model import FluidModel, Model, Numerics, relaxation_time
from pycpm.physics.step import TimeStepper


def liquid_height(case: Case, particles: ParticleSet) -> float:
    """The height of the liquid of ``particles`` (the fluids that are not polytropic gases) along gravity: the
    span of its particles plus one spacing (a lattice column of height h spans h - L0); 0 without gravity or
    liquid."""
    gravity = np.asarray(case.gravity, dtype=float)
    is_liquid = np.array([not f.compressible for f in case.fluids.values()])
    liquid = (particles.kind == Kind.FLUID) & is_liquid[particles.fluid]
    if not liquid.any() or not gravity.any():
        return 0.0
    up = -(particles.position[liquid] @ gravity) / np.linalg.norm(gravity)
    return float(np.ptp(up)) + case.particle_spacing


def model_of(case: Case, particles: ParticleSet) -> Model:
    """The physics parameters of ``case`` on its initial ``particles``: spacing, gravity, fluids (in the case's
    order), numerics (an ``auto`` divergence relaxation resolved from the liquid's height), Eq. (13), the
    liquid's height."""
    fluids = tuple(
        FluidModel(f.density, f.viscosity, f.compressible, f.gamma, f.sound_speed, f.vapour_pressure)
        for f in case.fluids.values()
    )
    chosen = {f.name: getattr(case.numerics, f.name) for f in fields(Numerics)}
    height = liquid_height(case, particles)
    tau = chosen["divergence_relaxation"]
    if tau == "auto":
        tau = relaxation_time(case.particle_spacing, np.asarray(case.gravity, dtype=float), height)
    chosen["divergence_relaxation"] = tau or None
    numerics = Numerics(**chosen)
    return Model(
        spacing=case.particle_spacing,
        gravity=np.asarray(case.gravity, dtype=float),
        atmospheric_pressure=case.atmospheric_pressure,
        fluids=fluids,
        numerics=numerics,
        cfl=case.time_step.cfl,
        max_time_step=case.time_step.max,
        liquid_height=height,
    )


def stepper_for(case: Case, particles: ParticleSet, solver: str | None = None) -> TimeStepper:
    """The time stepper of ``case`` on its initial ``particles`` with its moving walls; ``solver``: a PPE solver
    name (default: the case's ``numerics.linear_solver``). A restart's :meth:`TimeStepper.restore` puts back the
    model's values resolved at the start."""
    return TimeStepper(model_of(case, particles), particles, MovingWalls(case), solver or case.numerics.linear_solver)
