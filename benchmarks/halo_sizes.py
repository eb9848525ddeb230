"""Halo sizes of the blocks of recursive bisection (``pycpm.decomposition.bisect``) against slabs along x.

Run: ``.venv/bin/python benchmarks/halo_sizes.py CASE SPACING [--processes 2 4 8 16]``. Builds the case's
particles at ``particle_spacing = SPACING`` and, for each process count, places the blocks as a run does
at its start, and slabs along x at equal particle counts (the decomposition before the bisection); prints
per layout the particles a process holds (owned and halo within the halo width of its block along every
axis) over those it owns, largest and mean, and the largest owned count over the mean, and the seconds the
bisection took to place the blocks and to find each particle's. No MPI needed.
"""

import argparse
import time

import numpy as np

from pycpm.case import load_case
from pycpm.decomposition import HALO_HOPS, MARGIN, Blocks, bisect
from pycpm.generation.builder import build_particles
from pycpm.operators import influence_radius


def slabs(position: np.ndarray, processes: int) -> tuple[Blocks, np.ndarray]:
    """Slabs along x at equal particle counts, and each particle's slab."""
    cuts = np.quantile(position[:, 0], np.arange(1, processes) / processes)
    low, high = np.full((processes, position.shape[1]), -np.inf), np.full((processes, position.shape[1]), np.inf)
    low[1:, 0], high[:-1, 0] = cuts, cuts
    return Blocks(low, high, ()), np.searchsorted(cuts, position[:, 0], side="right")


def bisection(position: np.ndarray, processes: int, halo: float) -> tuple[Blocks, np.ndarray]:
    """The blocks of a run's start, and each particle's block; prints the seconds each took."""
    started = time.perf_counter()
    blocks = bisect(position, processes, halo)
    placed = time.perf_counter()
    owner = blocks.owner(position)
    found = time.perf_counter() - placed
    print(f"{processes} blocks placed in {placed - started:.2f} s, owners found in {found:.2f} s")
    return blocks, owner


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("case")
    parser.add_argument("spacing", type=float)
    parser.add_argument("--processes", type=int, nargs="+", default=[2, 4, 8, 16])
    args = parser.parse_args()
    case = load_case(args.case, [f"particle_spacing={args.spacing}"]).case
    position = build_particles(case).position
    halo = HALO_HOPS * influence_radius(case.particle_spacing) + MARGIN * case.particle_spacing
    print(f"{args.case}, L0 = {args.spacing} m: {len(position)} particles, halo {halo:.4g} m")
    print("| processes | layout | held / owned, largest | held / owned, mean | owned, largest / mean |")
    print("|---:|---|---:|---:|---:|")
    for processes in args.processes:
        layouts = (("slabs", slabs(position, processes)), ("bisection", bisection(position, processes, halo)))
        for name, (blocks, owner) in layouts:
            owned = np.bincount(owner, minlength=processes)
            held = np.array([blocks.holds(rank, position, halo).sum() for rank in range(processes)])
            ratio, balance = held / owned, owned.max() / owned.mean()
            print(f"| {processes} | {name} | {ratio.max():.2f} | {ratio.mean():.2f} | {balance:.3f} |")


if __name__ == "__main__":
    main()
