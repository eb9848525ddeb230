"""The time step decomposed over MPI processes (``pycpm.decomposition``) against the one-process step.

Each MPI test runs ``tests/mpi/decomposed_steps.py`` under mpiexec and in one process, both with MUMPS, and
compares every particle. Skipped where petsc4py does not import, unless PYCPM_REQUIRE_MPI=1 (CI).
"""

import subprocess
import sys
import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from test_petsc import needs_petsc, mpiexec_command

from pycpm.case import load_case
from pycpm.decomposition import _unbalanced, bisect
from pycpm.generation.builder import build_particles
from pycpm.particles import Kind
from pycpm.physics import air

SCRIPT = Path(__file__).parent / "mpi" / "decomposed_steps.py"


def _steps(tmp_path: Path, ranks: int, case: str, steps: int, *overrides: str) -> dict:
    out = tmp_path / f"{case}-{ranks}.npz"
    command, env = mpiexec_command(ranks) if ranks > 1 else ([], None)
    run = subprocess.run(
        [*command, sys.executable, str(SCRIPT), case, str(steps), str(out), *overrides],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return dict(np.load(out))


def _both(tmp_path: Path, ranks: int, case: str, steps: int, *overrides: str) -> tuple[dict, dict]:
    """The steps of ``case`` in one process and over ``ranks``."""
    return _steps(tmp_path, 1, case, steps, *overrides), _steps(tmp_path, ranks, case, steps, *overrides)


#: Least scales of the comparison (m, m/s, Pa): water at rest has round-off velocities only.
FLOOR = {"position": 0.0, "velocity": 0.1, "pressure": 0.0}


def _assert_same(one: dict, many: dict, tolerance: float) -> None:
    np.testing.assert_array_equal(one["ident"], many["ident"])  # Every particle once, none lost or doubled
    np.testing.assert_allclose(many["dt"], one["dt"], rtol=tolerance)
    for name in ("position", "velocity", "pressure"):
        scale = max(np.abs(one[name]).max(), FLOOR[name])
        np.testing.assert_allclose(many[name], one[name], rtol=0, atol=tolerance * scale, err_msg=name)


@needs_petsc
@pytest.mark.parametrize("ranks, spacing, band", [(2, "0.0025", "0.0"), (3, "0.005", "0.0"), (2, "0.005", "0.1")])
def test_twenty_dam_break_steps_over_ranks_are_the_one_process_steps(tmp_path, ranks, spacing, band):
    # 3 ranks (more than this machine's cores; at 20 across to stay quick): uneven blocks. Round-off only: the sums
    # over neighbours run in another order. The third runs the band viscosity, which the case leaves off.
    one, many = _both(
        tmp_path, ranks, "dam-break", 20, f"particle_spacing={spacing}", f"numerics.surface_viscosity={band}"
    )
    _assert_same(one, many, 1e-12)
    owned, held, _ = many["counts"].T
    assert owned.sum() == len(one["ident"]) and np.all(held > owned)  # Each rank holds a halo beside its block
    assert owned.max() <= 1.1 * owned.mean()  # Balanced within 10 %


@needs_petsc
def test_four_ranks_take_blocks_cut_along_both_axes_and_keep_the_steps(tmp_path):
    # Recursive bisection: the tank is first cut across its height (through the column, 0.1 m wide, where a cut
    # across its width would run 0.2 m through it), the lower half then across its width. 4 ranks on 2 cores.
    one, many = _both(tmp_path, 4, "dam-break", 20, "particle_spacing=0.005")
    _assert_same(one, many, 1e-12)
    cut = np.isfinite(many["low"]) | np.isfinite(many["high"])
    assert cut[:, 0].any() and cut[:, 1].any()  # Blocks, not slabs
    owned, held, _ = many["counts"].T
    assert owned.max() <= 1.1 * owned.mean()


@needs_petsc
def test_repartitions_migrate_particles_and_keep_the_steps(tmp_path):
    # Repartitions every 10 steps, on the steps where the one-process stepper reorders: particles change rank as
    # the column collapses, and the steps stay the one-process steps.
    one, many = _both(tmp_path, 2, "dam-break", 45, "numerics.reorder_interval=10")
    _assert_same(one, many, 1e-12)


@needs_petsc
def test_a_repartition_between_reorders_carries_the_viscous_operators(tmp_path):
    # No reorder after the first step: the repartitions come where particles have moved by half the margin, and the
    # viscous operators go with their particles (one process keeps them on those steps). Recomputed there, the
    # steps differed from one process's by 1e-7 m in the front within ten steps.
    one, many = _both(tmp_path, 2, "dam-break", 60, "numerics.reorder_interval=1000")
    assert np.all(many["counts"][:, 2] >= 1)
    _assert_same(one, many, 1e-12)


@needs_petsc
def test_the_hydrostatic_tank_over_two_ranks_is_exact_as_in_one(tmp_path):
    one, many = _both(tmp_path, 2, "hydrostatic", 30)
    _assert_same(one, many, 1e-12)


@needs_petsc
def test_the_3d_dam_break_over_two_ranks(tmp_path):
    one, many = _both(tmp_path, 2, "dam-break-3d", 10)
    _assert_same(one, many, 1e-12)
    owned, held, _ = many["counts"].T
    assert held.min() < len(one["ident"])  # A rank holds less than the whole tank


#: The closed tank's air 7 cm deep, a closed void of 3 cm between it and the lid: the air and the void span the cuts.
AIR_UNDER_A_VOID = ("time_step.fixed=none", "regions.1.box=[[0.0, 0.2], [0.4, 0.27]]")


@needs_petsc
@pytest.mark.parametrize("ranks", [2, 3])
def test_air_under_a_closed_void_over_ranks_keeps_its_pocket_and_its_step(tmp_path, ranks):
    # A block's own grid would see the void run out of its box, call it open and the air's top vented (the step then
    # 4.5 ms, 1e-4 m off in 10 steps); the pocket's graph cut at the blocks would not ring as one. The Courant step is
    # the pocket's (its period over 20: 3.1 ms), not the velocity's or the case's largest step.
    one, many = _both(tmp_path, ranks, "air-water-hydrostatic", 20, *AIR_UNDER_A_VOID)
    assert 3.0e-3 < one["dt"][0] < 3.3e-3
    _assert_same(one, many, 1e-12)


@needs_petsc
def test_twenty_u_tube_air_steps_over_ranks_are_the_one_process_steps(tmp_path):
    # The air spring's pocket in the closed leg, the open leg's water at p_atm, the channel between: the stiff air
    # rows carry round-off a little further than the dam break's (5e-12 of the velocity over 20 steps).
    one, many = _both(tmp_path, 2, "u-tube-air", 20)
    _assert_same(one, many, 1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_bisection_gives_every_point_one_owner_at_shares_of_the_particles(dim):
    points = np.random.default_rng(dim).random((20_000, dim)) * [1.0, 0.5, 0.3][:dim]
    for size in range(1, 8):
        blocks = bisect(points, size, halo_width=0.02)
        inside = np.array([blocks.holds(rank, points) for rank in range(size)])
        assert np.all(inside.sum(axis=0) == 1)
        np.testing.assert_array_equal(blocks.owner(points), np.argmax(inside, axis=0))
        owned = np.bincount(blocks.owner(points), minlength=size)
        assert owned.max() <= 1.02 * owned.mean()  # n // 2 of n ranks take n // 2 / n of the points
    one = bisect(points, 1, halo_width=0.02)
    assert np.all(one.low == -np.inf) and np.all(one.high == np.inf)


def test_blocks_of_fewer_particles_than_ranks_still_part_space():
    # Three particles on a diagonal over 8 ranks: most blocks hold none, and each cut stays inside its block, so that
    # every point of space (here a grid around and beyond the particles) has one owner
    blocks = bisect(np.array([[5.0, 5.0], [6.0, 6.0], [7.0, 7.0]]), 8, halo_width=0.5)
    grid = np.stack(np.meshgrid(np.linspace(-20, 20, 81), np.linspace(-20, 20, 81)), axis=-1).reshape(-1, 2)
    inside = np.array([blocks.holds(rank, grid) for rank in range(8)])
    assert np.all(inside.sum(axis=0) == 1)


def test_the_empty_space_of_every_rank_is_the_one_process_space():
    # Two ranks in threads, an allreduce between them: each holds its half of the particles along x and a halo of
    # 0.1 m (far less than the 0.4 m wide closed void over the air). Each rank's rows border open space and closed
    # voids as in one process; a rank's own grid would see the void run out at the edge of its halo and open it.
    case = load_case("air-water-hydrostatic", ["regions.1.box=[[0.0, 0.2], [0.4, 0.27]]"]).case
    particles = build_particles(case)
    position, fluid = particles.position, particles.kind == Kind.FLUID
    whole = air.open_space(position, case.particle_spacing)
    assert whole.closed.any() and not whole.vented[fluid].any()  # Only the walls' outer layers face the outside
    barrier, shared = threading.Barrier(2), [None, None]

    def rank(me: int, found: list) -> None:
        def reduce(array, op):
            shared[me] = array
            barrier.wait()
            result = (np.minimum if op == "min" else np.maximum)(shared[0], shared[1])
            barrier.wait()
            return result

        owned = (position[:, 0] < 0.2) if me == 0 else (position[:, 0] >= 0.2)
        held = owned | (np.abs(position[:, 0] - 0.2) < 0.1)
        space = air.open_space(position[held], case.particle_spacing, reduce, owned[held])
        alone = air.open_space(position[held], case.particle_spacing)
        found[me] = (owned, space, alone, owned[held], (owned & fluid)[held])

    found = [None, None]
    threads = [threading.Thread(target=rank, args=(me, found)) for me in (0, 1)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for owned, space, alone, mine, my_fluid in found:
        np.testing.assert_array_equal(space.vented[mine], whole.vented[owned])
        np.testing.assert_array_equal(space.ambient[mine], whole.ambient[owned])
        assert alone.vented[my_fluid].any()  # Its own grid: the void open at the halo's edge, the air's top vented


def test_a_repartition_comes_early_for_a_move_of_half_the_margin_or_an_imbalance():
    model = SimpleNamespace(spacing=0.01)  # Half the margin: 2 cm
    assert not _unbalanced([(0.019, 100), (0.0, 100)], model, 0.0)
    assert _unbalanced([(0.0, 100), (0.021, 100)], model, 0.0)
    assert not _unbalanced([(0.0, 109), (0.0, 91)], model, 0.0)  # 9 % over the mean
    assert _unbalanced([(0.0, 89), (0.0, 111)], model, 0.0)
    # Where the last cuts could not do better than 8 %, not again before 13 %
    assert not _unbalanced([(0.0, 88), (0.0, 112)], model, 0.08)
    assert _unbalanced([(0.0, 86), (0.0, 114)], model, 0.08)
