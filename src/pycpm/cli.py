"""The ``pycpm`` command line: a thin layer over the case loader and the builder."""

import argparse
import sys
from pathlib import Path

from pycpm.case import CaseError, builtin_cases, load_case
from pycpm.linalg import SolverUnavailable, get_solver
from pycpm.parallel import ThreadCountError, check_threads, launched_processes, launched_rank, set_threads
from pycpm.plots import plot_final_state
from pycpm.simulation import Simulation

EXIT_CASE_ERROR = 2


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    processes = launched_processes()
    if processes > 1 and args.command not in (_run, _plot, _cases):  # Plot and cases only read
        _say(
            f"pycpm: error: started as {processes} MPI processes: only 'pycpm run' runs over processes; start one "
            "process for this command (--threads N for the cores of one machine)"
        )
        return EXIT_CASE_ERROR
    try:
        return args.command(args)
    except CaseError as error:
        _say(f"pycpm: error: {error.message()}")
        return EXIT_CASE_ERROR


def _say(message: str) -> None:
    """Print ``message`` to stderr, once: on rank 0 of a run over MPI processes (every rank meets the same error)."""
    if launched_rank() == 0:
        print(message, file=sys.stderr)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pycpm", description="Consistent Particle Method simulator")
    commands = parser.add_subparsers(required=True, metavar="COMMAND")

    run = commands.add_parser("run", help="run a case (a TOML file or a built-in case name)")
    run.add_argument("case", metavar="CASE", help="path to a case file, or a built-in case name")
    run.add_argument("--out", metavar="DIR", help="output folder (default: output.directory or runs/NAME)")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a case key by its dotted path, e.g. particle_spacing=0.004 or probes.P1.position=[0.4,0.01]",
    )
    run.add_argument("--threads", type=int, metavar="N", help="threads for the parallel kernels")
    run.add_argument("--solver", metavar="NAME", help="PPE solver (default: numerics.linear_solver of the case)")
    run.add_argument(
        "--restart",
        metavar="DIR",
        help="continue the run in DIR from its checkpoint (same case; end_time may be raised); output goes to DIR "
        "unless --out is given",
    )
    run.set_defaults(command=_run)

    plot = commands.add_parser("plot", help="figures of a run folder: probe series, last state, animation")
    plot.add_argument("directory", metavar="DIR", help="a run's output folder (finished or running)")
    plot.set_defaults(command=_plot)

    cases = commands.add_parser("cases", help="list the built-in cases")
    cases.set_defaults(command=_cases)

    validate = commands.add_parser("validate", help="run a validation, compare with its reference, print a table")
    validate.add_argument("name", metavar="NAME", nargs="?", help=f"one of: {', '.join(_validation_names())}, or all")
    validate.add_argument("--all", action="store_true", help="run every validation (as NAME = all)")
    validate.add_argument("--resolution", choices=("coarse", "full"), default="full")
    validate.add_argument("--out", metavar="DIR", help="output folder (default: runs/validation/NAME)")
    validate.set_defaults(command=_validate)

    bench = commands.add_parser("bench", help="the seed's scaling study (Tables 1-2, Fig. 6) on the dam break")
    bench.add_argument(
        "--tasks", type=int, nargs="+", default=list(range(1, 8)), metavar="J", help="task sizes T_J (default 1..7)"
    )
    bench.add_argument(
        "--budget", type=float, default=600.0, metavar="S", help="seconds per configuration before larger sizes stop"
    )
    bench.add_argument("--steps", type=int, default=5, metavar="N", help="timed steps per configuration")
    bench.add_argument("--warmup", type=int, default=10, metavar="N", help="steps before timing")
    bench.add_argument("--threads", type=int, metavar="N", help="the 'all threads' count (default: all)")
    bench.add_argument(
        "--dimensions", type=int, choices=(2, 3), default=2, help="dam-break (2) or dam-break-3d (3); default 2"
    )
    bench.add_argument("--out", metavar="DIR", default="runs/bench", help="output folder (default: runs/bench)")
    bench.set_defaults(command=_bench)

    study = commands.add_parser(
        "study", help="a convergence study: variants of a case, their summary figures, order p, Richardson, GCI"
    )
    study.add_argument("case", metavar="CASE", help="path to a case file, or a built-in case name")
    study.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a case key and its values, e.g. particle_spacing=0.02,0.01,0.005 (several --vary vary together; "
        "the first is the refinement parameter h)",
    )
    study.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a fixed override for every variant, as for run",
    )
    study.add_argument("--out", metavar="DIR", help="study folder (default: runs/study/NAME)")
    study.add_argument("--jobs", type=int, default=1, metavar="N", help="variants run at once (default 1)")
    study.add_argument("--threads", type=int, metavar="N", help="threads per variant (default: all, or all/N)")
    study.set_defaults(command=_study)
    return parser


def _study(args) -> int:
    from pycpm.study import plan_study, run_study, study_markdown

    if args.threads is not None:
        _check_threads(args.threads)
    if args.jobs < 1:
        raise CaseError("--jobs", args.jobs, "must be at least 1 (variants run at once)")
    plan = plan_study(args.case, args.vary, args.overrides)  # Every variant validated before any runs
    out = Path(args.out or Path("runs") / "study" / plan.variants[0].case.name)
    study = run_study(plan, out, args.jobs, args.threads)
    print(study_markdown(study))
    print(f"study: table in {out / 'study.md'}, data in {out / 'study.json'}")
    if study.interrupted:
        print("pycpm: study interrupted; the same command goes on from where it stopped", file=sys.stderr)
    return study.exit_code


def _validation_names() -> list[str]:
    from pycpm.validation import VALIDATIONS

    return list(VALIDATIONS)


def _validate(args) -> int:
    from pycpm.validation import VALIDATIONS
    from pycpm.validation.report import write_report

    if args.all or args.name == "all":
        names = list(VALIDATIONS)
    elif args.name is None:
        raise CaseError("NAME", None, f"name a validation ({', '.join(VALIDATIONS)}) or give --all")
    else:
        names = [args.name]
    for name in names:
        if name not in VALIDATIONS:
            raise CaseError("NAME", name, f"must be one of: {', '.join(VALIDATIONS)}, all")
    base = Path(args.out or Path("runs") / "validation")
    results = []
    for name in names:
        out = base / name if len(names) > 1 or not args.out else base
        out.mkdir(parents=True, exist_ok=True)
        results.append(VALIDATIONS[name].run(args.resolution, out))
        print(results[-1].table(), flush=True)
        report = write_report(results, base / "report.md")  # After each, so a stopped series keeps its report
    print(f"report: {report}")
    return 1 if any(not r.passed for r in results) else 0


def _bench(args) -> int:
    from pycpm.bench import run_study
    from pycpm.parallel import available_threads

    threads = args.threads or available_threads()
    _check_threads(threads)
    if args.steps < 1:
        raise CaseError("--steps", args.steps, "must be at least 1")
    if args.warmup < 1:
        raise CaseError("--warmup", args.warmup, "must be at least 1 (the first step is never timed)")
    if not args.budget > 0:
        raise CaseError("--budget", args.budget, "must be a positive number of seconds")
    bad = [j for j in args.tasks if not 1 <= j <= 10]
    if bad:
        raise CaseError("--tasks", bad, "task sizes are 1..10 (T_j = 25.6k x 2^(j-1) particles)")
    tasks = sorted(set(args.tasks))
    run_study(tasks, args.budget, args.steps, args.warmup, threads, Path(args.out), dimensions=args.dimensions)
    print(f"bench: tables in {Path(args.out) / 'bench.md'}, data in {Path(args.out) / 'bench.json'}")
    return 0


def _plot(args) -> int:
    from pycpm.plots import plot_run

    directory = Path(args.directory)
    if not (directory / "case.toml").is_file() or not (directory / "probes.csv").is_file():
        raise CaseError("DIR", str(directory), "must be a run's output folder (with case.toml and probes.csv)")
    for path in plot_run(directory):
        print(path)
    return 0


def _check_threads(threads: int) -> None:
    """The ``--threads`` value, refused with a CaseError naming the option where this machine cannot give it."""
    try:
        check_threads(threads)
    except ThreadCountError as reason:
        raise CaseError("--threads", threads, str(reason)) from None


def _cases(args) -> int:
    for name, description in builtin_cases().items():
        print(f"{name:24s} {description}")
    return 0


def _run(args) -> int:
    loaded = load_case(args.case, args.overrides)
    case = loaded.case
    processes = launched_processes()
    if args.threads is not None:
        _check_threads(args.threads)
        set_threads(args.threads)
    elif processes > 1:
        set_threads(1)  # One core per process unless --threads says more
    solver = args.solver or case.numerics.linear_solver
    if processes > 1 and not solver.startswith("petsc-"):
        if args.solver:
            raise CaseError("--solver", solver, f"a run over {processes} processes takes a PETSc solver: {_PETSC}")
        solver = "petsc-hypre"
    try:
        get_solver(solver)
    except SolverUnavailable as reason:
        raise CaseError("--solver" if args.solver else "numerics.linear_solver", solver, str(reason)) from None
    out = Path(args.out or args.restart or case.output.directory or Path("runs") / case.name)
    if processes > 1:
        simulation, summary = _run_over_processes(case, out, solver, args.restart, processes)
        if simulation is None:  # A rank other than 0: rank 0 reports
            return 0
    else:
        simulation = Simulation(case, out, solver, restart=args.restart)
        summary = simulation.run()
    figure = plot_final_state(
        simulation.particles, case.name, summary.simulated_time, case.atmospheric_pressure, out / "particles.png"
    )
    counts = summary.particles
    print(
        f"{case.name}: {summary.status} at t = {summary.simulated_time:.4g} s after {summary.steps} steps, "
        f"{sum(counts.values())} particles ({counts['fluid']} fluid), {summary.wall_time_s:.1f} s wall "
        f"(solver {summary.time_solver_s:.1f} s, rest {summary.time_other_s:.1f} s); output in {out}, plot {figure}"
    )
    if summary.status != "completed":
        print(f"pycpm: {summary.status}: {summary.reason}", file=sys.stderr)
        return 130 if summary.status == "interrupted" else 1
    return 0


_PETSC = "petsc-hypre (the default over processes), petsc-gamg or petsc-mumps"


def _run_over_processes(case, out: Path, solver: str, restart: str | None, processes: int):
    """``pycpm run`` under an MPI launcher: :func:`pycpm.ranks.run` on its world."""
    from pycpm import ranks
    from pycpm.decomposition import mpi_world

    comm = mpi_world()
    if comm.size != processes:
        raise CaseError(
            "processes",
            processes,
            f"the launcher started {processes} processes but MPI sees {comm.size}: mpi4py is built against another "
            "MPI than this mpiexec's (make setup-mpi installs both)",
        )
    return ranks.run(case, out, solver, None if restart is None else Path(restart), comm)


if __name__ == "__main__":
    sys.exit(main())
