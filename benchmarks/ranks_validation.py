"""A validation's figures of ``pycpm run`` over MPI processes against one process, to the case's end.

Run: ``.venv/bin/python benchmarks/ranks_validation.py OUT [--case dam-break|air-pocket] [--ranks 2 3]
[--set KEY=VALUE ...]`` (after ``make setup-mpi``). It runs the built-in case into OUT/one-1 (one process,
one thread, the case's solver), OUT/one-2 (two threads), OUT/permuted-K (one process, one thread, its
particles first put in a random order of seed K: the same run with its sums in another order, as a run over
processes has them), and for each PETSc solver S of ``--solvers`` OUT/one-S (one process) and OUT/ranks-N-S
(``mpiexec -n N``), each unless its summary.json says it completed, then prints a Markdown table of the
validation's figures (the dam break: :func:`pycpm.validation.dam_break.measure` and the sensor's impulse; the
air pocket: :func:`pycpm.validation.air_pocket.measure`), each with its change against one-1.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from pycpm.case import load_case
from pycpm.parallel import set_threads
from pycpm.simulation import Simulation
from pycpm.stepping import stepper_for
from pycpm.validation import air_pocket, dam_break


def dam_break_figures(folder: Path, summary: dict) -> dict:
    m = dam_break.measure(folder)
    impulse = summary["probes"]["P_far_wall"]["impulse"]
    return {"front": m.front, "height": m.height, "peak": m.peak, "peak_time": m.peak_time, "impulse": impulse}


def air_pocket_figures(folder: Path, summary: dict) -> dict:
    m = air_pocket.measure(folder)
    return {"frequency": m.frequency, "first_impact": m.first_impact, "peak": m.peak, "peak_time": m.peak_time}


#: Per case: its figures' labels and formats, and the function that reads them from a run folder.
CASES = {
    "dam-break": (
        {
            "front": ("front error", "{:.2%}"),
            "height": ("column height error", "{:.2%}"),
            "peak": ("sensor peak [Pa]", "{:.0f}"),
            "peak_time": ("peak time [s]", "{:.4f}"),
            "impulse": ("sensor impulse [Pa s]", "{:.1f}"),
        },
        dam_break_figures,
    ),
    "air-pocket": (
        {
            "frequency": ("ringing after the first impact [Hz]", "{:.4f}"),
            "first_impact": ("first impact [s]", "{:.3f}"),
            "peak": ("pocket peak [Pa]", "{:.0f}"),
            "peak_time": ("peak time [s]", "{:.3f}"),
        },
        air_pocket_figures,
    ),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--case", choices=sorted(CASES), default="dam-break")
    parser.add_argument("--ranks", type=int, nargs="+", default=[2, 3])
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--permutations", type=int, nargs="*", default=[1, 2], metavar="K")
    parser.add_argument("--solvers", nargs="+", default=["petsc-hypre", "petsc-mumps"], metavar="NAME")
    parser.add_argument("--permuted", type=int, help=argparse.SUPPRESS)  # One permuted run, into OUT/permuted-K
    args = parser.parse_args()
    settings = [f"--set={item}" for item in args.overrides]
    if args.permuted is not None:
        return run_permuted(args.case, args.out / f"permuted-{args.permuted}", args.permuted, args.overrides)
    pycpm = [sys.executable, "-m", "pycpm.cli", "run", args.case, *settings]
    figures, read = CASES[args.case]
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    env["OMPI_MCA_rmaps_base_oversubscribe"] = "1"  # More ranks than this machine's cores
    runs = {"one-1": [*pycpm, "--threads", "1"], "one-2": [*pycpm, "--threads", "2"]}
    for seed in args.permutations:
        runs[f"permuted-{seed}"] = [
            *[sys.executable, __file__, str(args.out), "--case", args.case, "--permuted", str(seed)],
            *settings,
        ]
    for solver in args.solvers:
        runs[f"one-{solver}"] = [*pycpm, "--threads", "1", "--solver", solver]
        for ranks in args.ranks:
            runs[f"ranks-{ranks}-{solver}"] = [shutil.which("mpiexec"), "-n", str(ranks), *pycpm, "--solver", solver]
    rows = {}
    for name, command in runs.items():
        folder = args.out / name
        summary = folder / "summary.json"
        if not summary.is_file() or json.loads(summary.read_text())["status"] != "completed":
            out = [] if name.startswith("permuted") else ["--out", str(folder)]
            subprocess.run([*command, *out], env=env, check=True, stdout=subprocess.DEVNULL)
        done = json.loads(summary.read_text())
        rows[name] = read(folder, done) | {
            "steps": done["steps"],
            "wall": done["wall_time_s"],
            "solver": done["solver"],
        }
    base = rows["one-1"]
    print("| run | solver | steps | wall [s] | " + " | ".join(label for label, _ in figures.values()) + " |")
    print("|---|---|---:|---:|" + "---:|" * len(figures))
    for name, row in rows.items():
        cells = []
        for key, (_, form) in figures.items():
            change = "" if name == "one-1" else f" ({row[key] / base[key] - 1:+.2%})"
            cells.append(form.format(row[key]) + change)
        print(f"| {name} | {row['solver']} | {row['steps']} | {row['wall']:.0f} | " + " | ".join(cells) + " |")


def run_permuted(name: str, out: Path, seed: int, overrides: list[str]) -> None:
    """The case ``name`` in one process on one thread, its particles put in a random order before the run."""
    set_threads(1)
    case = load_case(name, overrides).case

    def permuted(case, particles, solver):
        particles.reorder(np.random.default_rng(seed).permutation(len(particles)))
        return stepper_for(case, particles, solver)

    Simulation(case, out, make_stepper=permuted).run(progress=False)


if __name__ == "__main__":
    main()
