"""The PETSc solvers against the built-in AMG and Pardiso on the same PPE systems: seconds, iterations, residual.

Run: .venv/bin/python benchmarks/bench_petsc.py [--threads 1 2] [--out runs/bench-petsc]
(after ``make setup-mpi``). Systems are taken from dam-break (2D) and dam-break-3d runs with the
``auto`` solver: for each spacing the run takes ``--steps`` steps, then the systems of the next
``--systems`` steps are kept. Every solver solves every system once, cold (no initial guess); the
first system is a warm-up that compiles the kernels and is not timed. Threads are Numba's (``amg``),
MKL's (``pardiso``) and OpenMP's (hypre). Prints a Markdown table and writes it with the raw figures
(JSON) to ``--out``.
"""

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from pycpm.case import load_case
from pycpm.generation.builder import build_particles
from pycpm.linalg import available_solvers, get_solver, solve
from pycpm.parallel import set_threads
from pycpm.stepping import stepper_for

SOLVERS = ("amg", "petsc-hypre", "petsc-gamg", "pardiso", "petsc-mumps")
SIZES = (
    ("dam-break", 0.0025),
    ("dam-break", 0.00125),
    ("dam-break", 0.000625),
    ("dam-break-3d", 0.02),
    ("dam-break-3d", 0.01),
)


def systems(case_name: str, spacing: float, steps: int, count: int) -> list:
    case = load_case(case_name, [f"particle_spacing={spacing}"]).case
    stepper = stepper_for(case, build_particles(case), "auto")
    kept = []
    for k in range(steps + count):
        stepper.step(stepper.stable_time_step())
        if k >= steps:
            kept.append(stepper.last_system)
    return kept


def measure(system, name: str) -> dict:
    solver = get_solver(name)
    start = time.perf_counter()
    x = solve(solver, system.matrix, system.rhs)
    seconds = time.perf_counter() - start
    residual = np.linalg.norm(system.matrix @ x - system.rhs) / np.linalg.norm(system.rhs)
    iterations = getattr(solver, "iterations", [1])
    return {"seconds": seconds, "iterations": iterations[0] if iterations else 0, "residual": float(residual)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--systems", type=int, default=4)
    parser.add_argument("--out", type=Path, default=Path("runs/bench-petsc"))
    args = parser.parse_args()
    names = [name for name in SOLVERS if available_solvers()[name] == ""]
    rows = []
    for case_name, spacing in SIZES:
        kept = systems(case_name, spacing, args.steps, args.systems)
        for threads in args.threads:
            set_threads(threads)
            with threadpool_limits(limits=threads, user_api="openmp"):
                for name in names:
                    measure(kept[0], name)
                    figures = [measure(system, name) for system in kept[1:]]
                    row = {
                        "case": case_name,
                        "unknowns": int(np.median([s.matrix.shape[0] for s in kept[1:]])),
                        "threads": threads,
                        "solver": name,
                        "seconds": statistics.median(f["seconds"] for f in figures),
                        "iterations": statistics.median(f["iterations"] for f in figures),
                        "residual": max(f["residual"] for f in figures),
                    }
                    rows.append(row)
                    print(
                        f"{case_name} {row['unknowns']} unknowns, {threads} thread(s), {name}: "
                        f"{row['seconds']:.4f} s, {row['iterations']:g} iterations, residual {row['residual']:.1e}",
                        flush=True,
                    )
    table = [
        "| case | unknowns | threads | solver | solve [s] | iterations | largest residual |",
        "|---|---:|---:|---|---:|---:|---:|",
    ]
    table += [
        f"| {r['case']} | {r['unknowns']} | {r['threads']} | {r['solver']} | {r['seconds']:.4f} | "
        f"{r['iterations']:g} | {r['residual']:.1e} |"
        for r in rows
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "petsc.md").write_text("\n".join(table) + "\n")
    (args.out / "petsc.json").write_text(json.dumps(rows, indent=1))
    print("\n".join(table))


if __name__ == "__main__":
    main()
