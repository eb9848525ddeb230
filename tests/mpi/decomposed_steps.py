"""Steps of a built-in case, decomposed over the ranks of mpiexec or in one process; the particles saved by number.

Usage: ``[mpiexec -n N] python decomposed_steps.py CASE STEPS OUT.npz [KEY=VALUE ...]``. Without
mpiexec it runs the serial stepper. Both solve the PPE with petsc-mumps and take the stable step;
rank 0 saves every particle's position, velocity and pressure by increasing number, the steps, and
per rank the owned and held counts and the repartitions, and over ranks the last blocks (``low``, ``high``).
"""

import sys

import numpy as np
from abort_on_error import abort_on_error

from pycpm.case import load_case
from pycpm.decomposition import DecomposedTimeStepper, mpi_world
from pycpm.generation.builder import build_particles
from pycpm.motion import MovingWalls
from pycpm.stepping import model_of, stepper_for

name, steps, out, overrides = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4:]
case = load_case(name, overrides).case
particles = build_particles(case)
comm = mpi_world()
abort_on_error(comm)
if comm.size == 1:
    particles.ident = np.arange(len(particles))  # Numbered as the decomposed stepper numbers them; moves with rows
    stepper = stepper_for(case, particles, "petsc-mumps")
else:
    stepper = DecomposedTimeStepper(model_of(case, particles), particles, MovingWalls(case), "petsc-mumps", comm)
dts = []
for _ in range(steps):
    dts.append(stepper.stable_time_step())
    stepper.step(dts[-1])
p = stepper.particles
owned = np.ones(len(p), bool) if comm.size == 1 else stepper.owned
piece = {
    "ident": p.ident[owned],
    "position": p.position[owned],
    "velocity": p.velocity[owned],
    "pressure": p.pressure[owned],
}
pieces = comm.gather(piece, root=0)
counts = comm.gather((int(owned.sum()), len(p), getattr(stepper, "repartitions", 0)), root=0)
if comm.rank == 0:
    joined = {key: np.concatenate([q[key] for q in pieces]) for key in piece}
    order = np.argsort(joined["ident"])
    blocks = {"low": stepper.blocks.low, "high": stepper.blocks.high} if comm.size > 1 else {}
    np.savez(
        out,
        dt=np.array(dts),
        counts=np.array(counts),
        **blocks,
        **{key: value[order] for key, value in joined.items()},
    )
