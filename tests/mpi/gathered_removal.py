"""Steps of the dam break with particles taken out midway, through rank 0's gathered stepper or in one process.

Usage: ``[mpiexec -n N] python gathered_removal.py OUT.npz``. Rank 0 (or the one process) takes 6 stable
steps, takes out the 15 highest fluid particles, as the time loop takes out spray, then 6 more, and saves
every particle's number, position, velocity and pressure, and the step diagnostics' density error.
"""

import sys

import numpy as np
from abort_on_error import abort_on_error

from pycpm.case import load_case
from pycpm.decomposition import mpi_world
from pycpm.generation.builder import build_particles
from pycpm.particles import Kind
from pycpm.ranks import ROOT, GatheredStepper, _Rank, follow
from pycpm.stepping import stepper_for

case = load_case("dam-break", ["particle_spacing=0.0025"]).case
comm = mpi_world()
abort_on_error(comm)
if comm.rank != ROOT:
    follow(case, "petsc-mumps", comm)
    sys.exit(0)
particles = build_particles(case)
if comm.size == 1:
    particles.ident = np.arange(len(particles))  # Moves with its row through the stepper's reorders
    stepper = stepper_for(case, particles, "petsc-mumps")
else:
    stepper = GatheredStepper(_Rank(case, "petsc-mumps", comm), particles)
    stepper.start()
errors = []
for step in range(12):
    if step == 6:
        p = stepper.particles
        fluid = np.flatnonzero(p.kind == Kind.FLUID)
        highest = np.sort(p.ident[fluid[np.argsort(p.position[fluid, 1])[-15:]]])
        stepper.remove(np.isin(p.ident, highest))
    stepper.step(stepper.stable_time_step())
    errors.append(stepper.diagnostics.density_error)
if comm.size > 1:
    comm.bcast(("stop", None), root=ROOT)
p = stepper.particles
order = np.argsort(p.ident)
np.savez(
    sys.argv[1],
    ident=p.ident[order],
    position=p.position[order],
    velocity=p.velocity[order],
    pressure=p.pressure[order],
    density_error=np.array(errors),
)
