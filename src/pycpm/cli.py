"""The ``pycpm`` command line: a thin layer over the case loader and the builder."""

import argparse
import json
import sys
import time
from pathlib import Path

from pycpm.case import CaseError, builtin_cases, load_case, resolved_toml
from pycpm.case.builder import build_particles
from pycpm.io.atomic import write_text
from pycpm.io.vtk import SnapshotWriter
from pycpm.plots import plot_particles

EXIT_CASE_ERROR = 2


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return args.command(args)
    except CaseError as error:
        print(f"pycpm: error: {error.message()}", file=sys.stderr)
        return EXIT_CASE_ERROR


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pycpm", description="Consistent Particle Method simulator")
    commands = parser.add_subparsers(required=True, metavar="COMMAND")

    run = commands.add_parser("run", help="run a case (a TOML file or a built-in case name)")
    run.add_argument("case", metavar="CASE", help="path to a case file, or a built-in case name")
    run.add_argument("--out", metavar="DIR", help="output folder (default: output.directory or runs/NAME)")
    run.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override a case key by its dotted path, e.g. particle_spacing=0.004 or probes.P1.position=[0.4,0.01]",
    )
    run.add_argument("--threads", type=int, metavar="N", help="threads for the parallel kernels")
    run.set_defaults(command=_run)

    cases = commands.add_parser("cases", help="list the built-in cases")
    cases.set_defaults(command=_cases)
    return parser


def _cases(args) -> int:
    for name, description in builtin_cases().items():
        print(f"{name:24s} {description}")
    return 0


def _run(args) -> int:
    started = time.perf_counter()
    loaded = load_case(args.case, args.overrides)
    case = loaded.case
    if args.threads is not None:
        _set_threads(args.threads)
    out = Path(args.out or case.output.directory or Path("runs") / case.name)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "case.toml", resolved_toml(case))

    particles = build_particles(case)
    snapshots = SnapshotWriter(out / "snapshots", case.atmospheric_pressure)
    snapshots.write(particles, 0.0)
    figure = plot_particles(particles, out / "particles.png", f"{case.name}: initial particles")
    counts = particles.counts_by_kind()
    summary = {
        "status": "initialised",
        "case": case.name,
        "source": loaded.source,
        "dimensions": case.dimensions,
        "steps": 0,
        "simulated_time": 0.0,
        "wall_time_s": time.perf_counter() - started,
        "particles": counts,
    }
    write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    total = sum(counts.values())
    print(
        f"{case.name}: {total} particles ({counts['fluid']} fluid, {counts['wall']} wall, "
        f"{counts['dummy']} dummy); wrote {out / 'case.toml'}, {out / 'snapshots' / 'particles.pvd'}, {figure}"
    )
    return 0


def _set_threads(threads: int) -> None:
    import numba

    available = numba.config.NUMBA_NUM_THREADS
    if not 1 <= threads <= available:
        raise CaseError("--threads", threads, f"must be between 1 and {available} on this machine")
    numba.set_num_threads(threads)


if __name__ == "__main__":
    sys.exit(main())
