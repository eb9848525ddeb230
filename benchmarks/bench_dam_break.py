"""Seconds per time step of the dam break, split into PPE solve and everything else.

Run: .venv/bin/python benchmarks/bench_dam_break.py [--spacings ...] [--solvers pardiso superlu] [--steps 10]
Each configuration builds the dam break, advances it through --warmup steps (so the
column is collapsing, not at rest), then times --steps steps: min / median / max of the
whole step, and the mean solver and other-stage times per step.
"""

import argparse
import statistics
import time

import numba

from pycpm.case import load_case
from pycpm.case.builder import build_particles
from pycpm.linalg import available_solvers
from pycpm.physics.time_step import TimeStepper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # About 1e4, 4e4 and 1.6e5 particles in all.
    parser.add_argument("--spacings", type=float, nargs="+", default=[0.0014, 0.0007, 0.00035])
    parser.add_argument("--solvers", nargs="+", default=["pardiso", "superlu"])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    print(f"threads: {args.threads}")
    print("| L0 [m] | particles | unknowns | solver | step min / median / max [s] | solver [s/step] | other [s/step] |")
    print("|---:|---:|---:|---|---|---:|---:|")
    for spacing in args.spacings:
        for solver in args.solvers:
            if available_solvers().get(solver):
                print(f"| {spacing} | | | {solver} | unavailable: {available_solvers()[solver]} | | |")
                continue
            case = load_case("dam-break", [f"particle_spacing={spacing}"]).case
            stepper = TimeStepper(case, build_particles(case), solver)
            for _ in range(args.warmup):
                stepper.step(stepper.stable_time_step())
            solver_before, other_before = stepper.times.solver, stepper.times.other
            durations = []
            for _ in range(args.steps):
                started = time.perf_counter()
                stepper.step(stepper.stable_time_step())
                durations.append(time.perf_counter() - started)
            solve = (stepper.times.solver - solver_before) / args.steps
            other = (stepper.times.other - other_before) / args.steps
            print(
                f"| {spacing} | {len(stepper.particles)} | {stepper.diagnostics.unknowns} | {stepper.solver.name} | "
                f"{min(durations):.3f} / {statistics.median(durations):.3f} / {max(durations):.3f} | "
                f"{solve:.3f} | {other:.3f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
