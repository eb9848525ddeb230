"""Seconds per dam-break step in one process and decomposed over MPI ranks, split into solve, halo and the rest.

Run: ``[mpiexec -n N] .venv/bin/python benchmarks/bench_decomposition.py [--spacing 0.0005] [--steps 10]``
(after ``make setup-mpi``). One process runs the serial stepper with ``--serial-solver`` (default
``amg``); N ranks run :class:`pycpm.decomposition.DecomposedTimeStepper` with ``--solver`` (default
``petsc-hypre``). Each rank uses one thread. After ``--warmup`` steps (kernels compiled), ``--steps``
steps of the stable step are timed; rank 0 prints the median step, the PPE solve (the slowest rank's),
the halo exchanges (the halo refresh after each step and the solver's two exchanges of unknown
numbers and solution) and the particles each rank owns and holds, as one JSON line.
"""

import argparse
import json
import statistics
import time

from pycpm.case import load_case
from pycpm.decomposition import DecomposedTimeStepper, mpi_world
from pycpm.generation.builder import build_particles
from pycpm.motion import MovingWalls
from pycpm.parallel import set_threads
from pycpm.stepping import model_of, stepper_for


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="dam-break")
    parser.add_argument("--spacing", type=float, default=0.0005)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--solver", default="petsc-hypre")
    parser.add_argument("--serial-solver", default="amg")
    args = parser.parse_args()
    set_threads(1)
    comm = mpi_world()
    case = load_case(args.case, [f"particle_spacing={args.spacing}"]).case
    particles = build_particles(case)
    if comm.size == 1:
        stepper = stepper_for(case, particles, args.serial_solver)
    else:
        stepper = DecomposedTimeStepper(model_of(case, particles), particles, MovingWalls(case), args.solver, comm)
    for _ in range(args.warmup):
        stepper.step(stepper.stable_time_step())
    exchanged = getattr(stepper, "exchange_time", 0.0)  # Seconds in halo exchanges so far (none in one process)
    steps, solve_before = [], stepper.times.solver
    for _ in range(args.steps):
        dt = stepper.stable_time_step()
        comm.Barrier()
        started = time.perf_counter()
        stepper.step(dt)
        comm.Barrier()
        steps.append(time.perf_counter() - started)
    solve = (stepper.times.solver - solve_before) / args.steps
    halo = (getattr(stepper, "exchange_time", 0.0) - exchanged) / args.steps
    owned = int(stepper.owned.sum()) if comm.size > 1 else len(stepper.particles)
    counts = comm.gather((owned, len(stepper.particles)), root=0)
    solves, halos = comm.gather(solve, root=0), comm.gather(halo, root=0)
    if comm.rank == 0:
        step = statistics.median(steps)
        print(
            json.dumps(
                {
                    "ranks": comm.size,
                    "particles": sum(c[0] for c in counts),
                    "solver": stepper.solver.name,
                    "step_s": round(step, 4),
                    "solve_s": round(max(solves), 4),
                    "halo_s": round(max(halos), 4),
                    "halo_share": round(max(halos) / step, 4),
                    "owned": [c[0] for c in counts],
                    "held": [c[1] for c in counts],
                }
            )
        )


if __name__ == "__main__":
    main()
