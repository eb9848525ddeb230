"""A model of the step over many MPI processes, fitted to the costs measured here, projected to 16-1024 processes.

Run: ``.venv/bin/python benchmarks/scaling_model.py ONE.json TWO.json RUN/summary.json [--figure F.png]``:
ONE.json and TWO.json are the JSON lines that ``benchmarks/bench_decomposition.py`` prints in one process and
over 2 (the same case), RUN/summary.json a ``pycpm run`` over 2 processes (for the cost of rank 0's copy).
Prints the fitted constants and a Markdown table; with ``--figure`` draws the projected seconds a step.

The model of one step on P processes of a square (2D) or cubic (3D) tank of N particles, in blocks of
recursive bisection (``pycpm.decomposition.bisect``):

- the blocks: ceil(log2 P) cuts, taken in turn across the axes (on a square or a cube each cut halves
  the longest side), so that a block's side i is n / 2^k_i particles (n = N^(1/d) along an edge, k_i its
  axis's cuts); its halo the box h wider (h = 5 r_e / L0 + 4 spacings) on each side that has a
  neighbour (one side where its axis is cut once, both where more), less the block;
- the rest of the step: ``c`` seconds per particle held, N / P owned plus the halo; ``c`` from the
  measured step over 2 processes less its solve and halo exchanges, per particle held;
- the solve: ``s`` seconds per owned unknown (fitted over 2 processes, where it includes hypre's set-up
  and its exchanges), plus ``k`` allreduces a solve each costing the latency times log2(P);
- halo exchanges: 3 a step, each 2 messages of the halo's state (``B`` bytes a particle) over the network;
- rank 0's copy: every particle's state to rank 0 each step, ``g`` seconds a particle (measured over 2
  processes on this machine) or the network's time for N B bytes, whichever is longer.

The network (``--latency``, ``--bandwidth``) is assumed, not measured: this machine has no second node.
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np

from pycpm.decomposition import HALO_HOPS, MARGIN
from pycpm.operators import influence_radius

#: Bytes of the state a halo particle takes from its owner, and rank 0 from every particle: position,
#: velocity, normal (d each), pressure, density, mass, its number, and three diagnostic flags and counts.
STATE_BYTES = {2: 8 * (3 * 2 + 3) + 8 + 10, 3: 8 * (3 * 3 + 3) + 8 + 10}
#: Bytes a particle of rank 0's copy: the ParticleSet's arrays (134 and 174 on the built-in dam breaks) and the
#: diagnostic flags.
COPY_BYTES = {2: 134 + 10, 3: 174 + 10}
#: Allreduces of a BiCGStab solve (4 a iteration, 3 iterations) and of its residual check.
ALLREDUCES = 14


def fit(one: dict, two: dict, run: dict) -> dict:
    """The model's constants from the measurements."""
    held = max(two["held"])
    steps = run["steps"]
    gathered = max(p["gather_s"] for p in run["processes"]) / steps / sum(run["particles"].values())
    return {
        "c": (two["step_s"] - two["solve_s"] - two["halo_s"]) / held,
        "s": two["solve_s"] / max(two["owned"]),
        "g": gathered,
        "one_process_step": one["step_s"],
        "one_process_particles": one["particles"],
    }


def block_halo(particles: float, processes: int, dim: int) -> float:
    """The halo of a block of the bisection of a square or cube of ``particles`` into ``processes`` (docstring)."""
    h = HALO_HOPS * influence_radius(1.0) + MARGIN
    edge = particles ** (1.0 / dim)
    cuts = math.ceil(math.log2(processes)) if processes > 1 else 0
    per_axis = [cuts // dim + (1 if axis < cuts % dim else 0) for axis in range(dim)]
    sides = [edge / 2**k for k in per_axis]
    widened = [side + min(k, 2) * h for side, k in zip(sides, per_axis)]
    return math.prod(widened) - math.prod(sides)


def project(constants: dict, particles: float, processes: int, dim: int, latency: float, bandwidth: float) -> dict:
    """Seconds a step by term for ``particles`` over ``processes``."""
    halo = block_halo(particles, processes, dim)
    held = particles / processes + halo
    state = STATE_BYTES[dim]
    terms = {
        "rest": constants["c"] * held,
        "solve": constants["s"] * particles / processes + ALLREDUCES * latency * math.log2(max(processes, 2)),
        "halo": 3 * (2 * latency + halo * state / bandwidth),
        "rank 0 copy": max(constants["g"] * particles, particles * state / bandwidth) if processes > 1 else 0.0,
    }
    terms["step"] = sum(terms.values())
    terms["held"] = held
    terms["rank 0 memory GB"] = particles * COPY_BYTES[dim] / 1e9
    return terms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("one", type=Path)
    parser.add_argument("two", type=Path)
    parser.add_argument("run", type=Path)
    parser.add_argument("--dimensions", type=int, choices=(2, 3), default=2)
    parser.add_argument("--latency", type=float, default=2e-6, help="seconds a message (assumed)")
    parser.add_argument("--bandwidth", type=float, default=1e10, help="bytes a second a link (assumed)")
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args()
    read = lambda path: json.loads(path.read_text().strip().splitlines()[-1])  # noqa: E731
    constants = fit(read(args.one), read(args.two), json.loads(args.run.read_text()))
    print("constants: " + ", ".join(f"{key} = {value:.3g}" for key, value in constants.items()))
    print()
    print("| particles | processes | held a process | rest [s] | solve [s] | halo [s] | rank 0 copy [s] | step [s] |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    sizes, counts = (1e7, 1e8), (16, 64, 256, 1024)
    for particles in sizes:
        for processes in counts:
            t = project(constants, particles, processes, args.dimensions, args.latency, args.bandwidth)
            cells = [f"{t[key]:.3g}" for key in ("rest", "solve", "halo", "rank 0 copy", "step")]
            print(f"| {particles:.0e} | {processes} | {t['held']:.3g} | " + " | ".join(cells) + " |")
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        figure, axes = plt.subplots(figsize=(6.5, 4.2))
        ranks = np.unique(np.geomspace(1, 1024, 41).astype(int))
        for particles, style in zip(sizes, ("-", "--")):
            model = [project(constants, particles, p, args.dimensions, args.latency, args.bandwidth) for p in ranks]
            axes.loglog(ranks, [m["step"] for m in model], "k" + style, label=f"{particles:.0e} particles: step")
            without = [m["step"] - m["rank 0 copy"] for m in model]
            axes.loglog(ranks, without, "b" + style, label=f"{particles:.0e}: without rank 0's copy")
            axes.loglog(ranks, model[0]["step"] / ranks, "g" + style, alpha=0.5, label=f"{particles:.0e}: ideal")
        axes.set_xlabel("processes")
        axes.set_ylabel("seconds a step")
        axes.set_title(f"{args.dimensions}D dam break in blocks: model fitted to 1 and 2 processes")
        axes.grid(True, which="both", alpha=0.3)
        axes.legend(fontsize=7)
        figure.tight_layout()
        figure.savefig(args.figure, dpi=110)


if __name__ == "__main__":
    main()
