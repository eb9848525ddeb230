"""``mpiexec -n N pycpm run`` (``pycpm.ranks``): the outputs of one process, restarts on other counts, stops, errors.

Each test starts ``pycpm run`` under mpiexec (and in one process to compare), with MUMPS so that both
solve the same PPE to round-off. Skipped where petsc4py does not import, unless PYCPM_REQUIRE_MPI=1 (CI).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_petsc import mpiexec_command, needs_petsc

from pycpm import cli
from pycpm.case import load_case
from pycpm.decomposition import DecomposedTimeStepper, NotDecomposable
from pycpm.generation.builder import build_particles
from pycpm.simulation import Simulation
from pycpm.stepping import model_of
from pycpm.io.probe_file import read_series
from pycpm.io.vtk import read_snapshot

PYCPM = [sys.executable, "-m", "pycpm.cli"]


def _run(out: Path, ranks: int, case: str, *options: str, wait: bool = True):
    command, env = mpiexec_command(ranks) if ranks > 1 else ([], None)
    arguments = [*command, *PYCPM, "run", case, "--out", str(out), "--solver", "petsc-mumps", *options]
    arguments += ["--set", "output.snapshot_interval=0.01"]
    if ranks == 1:
        arguments += ["--threads", "1"]
    if not wait:
        return subprocess.Popen(arguments, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return subprocess.run(arguments, env=env, capture_output=True, text=True, timeout=600)


def _series(out: Path) -> tuple[list[str], np.ndarray]:
    return read_series(out / "probes.csv")


def _assert_probes_match(one: Path, many: Path, tolerance: float, rows: int | None = None) -> None:
    """The probe series of ``many`` is that of ``one`` (its first ``rows`` rows) to ``tolerance`` of each probe's
    largest value."""
    names, expected = _series(one)
    theirs, found = _series(many)
    expected = expected[:rows]
    assert theirs == names and found.shape == expected.shape
    scale = np.maximum(np.abs(expected).max(axis=0), 1e-30)  # Per probe
    assert np.all(np.abs(found - expected) <= tolerance * scale), np.abs(found - expected).max(axis=0) / scale


def _completed(out: Path, ranks: int, end_time: float) -> Path:
    """The dam break over ``ranks`` processes to ``end_time`` into ``out``, which it returns."""
    run = _run(out, ranks, "dam-break", "--set", f"end_time={end_time}")
    assert run.returncode == 0, run.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> Path:
    """The dam break in one process to t = 0.05 s (40 steps)."""
    return _completed(tmp_path_factory.mktemp("serial") / "run", 1, 0.05)


@needs_petsc
@pytest.mark.parametrize("ranks", [2, 3])
def test_the_dam_break_over_processes_writes_the_one_process_probes(tmp_path, serial, ranks):
    # To t = 0.02 s (the first 20 steps; the steps land on the same probe times as the longer serial run's); 3 ranks:
    # uneven blocks on this machine's 2 cores
    many = _run(tmp_path / "many", ranks, "dam-break", "--set", "end_time=0.02")
    assert many.returncode == 0, many.stderr[-3000:]
    _assert_probes_match(serial, tmp_path / "many", 1e-8, rows=21)
    summary = json.loads((tmp_path / "many" / "summary.json").read_text())
    particles = json.loads((serial / "summary.json").read_text())["particles"]
    assert summary["steps"] == 20 and summary["particles"] == particles
    processes = summary["processes"]
    assert [p["rank"] for p in processes] == list(range(ranks))
    assert sum(p["owned_particles"] for p in processes) == sum(particles.values())
    assert all(p["held_particles"] > p["owned_particles"] for p in processes)  # Each holds a halo
    assert all(p["halo_exchange_s"] > 0 and p["solve_s"] > 0 for p in processes)
    assert summary["solver"] == f"petsc-mumps over {ranks} processes"
    assert (tmp_path / "many" / "checkpoint.npz").is_file() and (tmp_path / "many" / "particles.png").is_file()
    # The snapshot at t = 0.02 s: one piece per rank, together the one-process snapshot's particles
    index = (tmp_path / "many" / "snapshots" / "particles.pvd").read_text()
    assert "particles_000002.pvtu" in index and ".vtu" not in index.replace(".pvtu", "")
    pieces = sorted((tmp_path / "many" / "snapshots" / "particles_000002").glob("rank_*.vtu"))
    assert [piece.name for piece in pieces] == [f"rank_{k}.vtu" for k in range(ranks)]
    found = read_snapshot(tmp_path / "many" / "snapshots" / "particles_000002.pvtu")
    expected = read_snapshot(serial / "snapshots" / "particles_000002.vtu")
    assert [len(read_snapshot(piece)["points"]) for piece in pieces] == [p["owned_particles"] for p in processes]
    rows, one_rows = np.lexsort(found["points"].T), np.lexsort(expected["points"].T)  # The pieces hold rows by rank
    np.testing.assert_allclose(found["points"][rows], expected["points"][one_rows], rtol=0, atol=1e-9)
    assert found.keys() == expected.keys()
    cells = ("points", "connectivity", "offsets", "types")  # The pieces' own vertex cells, numbered in each
    for name in expected.keys() - set(cells):  # Each rank's piece holds its particles' state as one process has it
        scale = np.abs(expected[name]).max()
        np.testing.assert_allclose(found[name][rows], expected[name][one_rows], rtol=0, atol=1e-7 * scale, err_msg=name)


@needs_petsc
@pytest.mark.parametrize(
    "case, end_time, tolerance",
    [("hydrostatic", 0.05, 1e-12), ("dam-break-3d", 0.01, 1e-8)],  # The resting tank exact, as in one process
)
def test_a_case_over_two_processes_writes_the_one_process_probes(tmp_path, case, end_time, tolerance):
    one = _run(tmp_path / "one", 1, case, "--set", f"end_time={end_time}")
    many = _run(tmp_path / "many", 2, case, "--set", f"end_time={end_time}")
    assert one.returncode == 0 and many.returncode == 0, many.stderr[-3000:]
    _assert_probes_match(tmp_path / "one", tmp_path / "many", tolerance)


@pytest.fixture(scope="module")
def two_processes_to_003(tmp_path_factory) -> Path:
    """The dam break over 2 processes to t = 0.03 s, with its checkpoint there."""
    return _completed(tmp_path_factory.mktemp("two") / "run", 2, 0.03)


@needs_petsc
@pytest.mark.parametrize("ranks", [1, 3])
def test_a_checkpoint_of_two_processes_goes_on_on_one_and_on_three(tmp_path, serial, two_processes_to_003, ranks):
    # Continued to 0.05 s on 1 or 3 processes, the probe series goes on without a gap and is the uninterrupted
    # one-process run's to round-off: the checkpoint holds the viscous operators gathered from their owners
    restart = ["--restart", str(two_processes_to_003)]
    second = _run(tmp_path / "second", ranks, "dam-break", "--set", "end_time=0.05", *restart)
    assert second.returncode == 0, second.stderr[-3000:]
    _, rows = _series(tmp_path / "second")
    np.testing.assert_allclose(np.diff(rows[:, 0]), 0.001, rtol=1e-9)  # Every probe time once, 0 to 0.05 s
    _assert_probes_match(serial, tmp_path / "second", 1e-8)


@needs_petsc
def test_air_over_two_processes_goes_on_on_three_as_in_one(tmp_path):
    # The air spring to t = 0.06 s (14 steps) in one process; over 2 to 0.03 s, then from its checkpoint over 3: the
    # pocket found over the whole run at every step, its period (the step's bound) in the checkpoint
    one = _run(tmp_path / "one", 1, "u-tube-air", "--set", "end_time=0.06")
    first = _run(tmp_path / "first", 2, "u-tube-air", "--set", "end_time=0.03")
    assert one.returncode == 0 and first.returncode == 0, first.stderr[-3000:]
    second = _run(tmp_path / "second", 3, "u-tube-air", "--set", "end_time=0.06", "--restart", str(tmp_path / "first"))
    assert second.returncode == 0, second.stderr[-3000:]
    _assert_probes_match(tmp_path / "one", tmp_path / "second", 1e-8)


@needs_petsc
def test_taking_particles_out_over_processes_is_as_in_one(tmp_path):
    # The gathered stepper's remove (spray out of an open tank) on every rank, then six more steps
    script = Path(__file__).parent / "mpi" / "gathered_removal.py"
    command, env = mpiexec_command(2)
    for arguments, name in (([], "one.npz"), (command, "two.npz")):
        run = subprocess.run(
            [*arguments, sys.executable, str(script), str(tmp_path / name)],
            env=env,
            text=True,
            capture_output=True,
            timeout=600,
        )
        assert run.returncode == 0, run.stderr[-3000:]
    one, two = dict(np.load(tmp_path / "one.npz")), dict(np.load(tmp_path / "two.npz"))
    np.testing.assert_array_equal(one["ident"], two["ident"])
    assert len(one["ident"]) == 5624 - 15
    for name in ("position", "velocity", "pressure", "density_error"):
        np.testing.assert_allclose(two[name], one[name], rtol=0, atol=1e-12 * np.abs(one[name]).max(), err_msg=name)


def _rank_pid(parent: int, rank: int, timeout: float = 60.0) -> int:
    """The process id of ``rank`` among the children of mpiexec ``parent``."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        for child in Path(f"/proc/{parent}/task/{parent}/children").read_text().split():
            try:
                environment = Path(f"/proc/{child}/environ").read_bytes().split(b"\0")
            except OSError:
                continue
            if f"OMPI_COMM_WORLD_RANK={rank}".encode() in environment:
                return int(child)
        time.sleep(0.2)
    raise AssertionError(f"no rank {rank} under mpiexec {parent}")


@needs_petsc
@pytest.mark.parametrize("ranks_signalled", [(1,), (0, 1)])
def test_a_signal_on_any_rank_stops_every_rank_after_the_step_with_a_checkpoint(tmp_path, ranks_signalled):
    # SIGTERM on rank 1 alone (passed to rank 0 with the step's state), or SIGINT on every rank as MPICH's launcher
    # sends it (one stop, not rank 0's "second SIGINT, stop at once"); then a restart goes on from the checkpoint
    out = tmp_path / "run"
    number = signal.SIGTERM if ranks_signalled == (1,) else signal.SIGINT
    quick = ["--set", "particle_spacing=0.005", "--set", "output.checkpoint_interval=0.01"]
    run = _run(out, 2, "dam-break", "--set", "end_time=2", *quick, wait=False)
    pids = [_rank_pid(run.pid, rank) for rank in ranks_signalled]
    deadline = time.time() + 300
    while not (out / "checkpoint.npz").is_file() and time.time() < deadline:  # The first at t = 0.01 s
        time.sleep(0.2)
    for pid in pids:
        os.kill(pid, number)
    _, stderr = run.communicate(timeout=300)
    assert run.returncode == 130, stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["reason"].startswith(f"stopped by {number.name}")
    if 0 not in ranks_signalled:  # Rank 0 says whose signal it was
        assert summary["reason"].startswith("stopped by SIGTERM on rank 1 after the step")
    assert 0.01 <= summary["simulated_time"] < 2
    _, rows = _series(out)
    assert rows[-1, 0] <= summary["simulated_time"] + 1e-12
    end = f"end_time={summary['simulated_time'] + 0.005}"
    restart = _run(out, 1, "dam-break", "--set", end, *quick, "--restart", str(out))
    assert restart.returncode == 0, restart.stderr[-3000:]


@needs_petsc
def test_a_checkpoint_before_the_first_step_goes_on_over_processes(tmp_path):
    # A run stopped before its first step (as by a signal then): its checkpoint's diagnostics by particle are empty
    overrides = ["output.snapshot_interval=0.01", "end_time=0.005"]
    simulation = Simulation(load_case("dam-break", overrides).case, tmp_path / "run")
    simulation.stepper.stop_requested = "the test"
    assert simulation.run(progress=False).status == "interrupted" and simulation.stepper.steps == 0
    second = _run(tmp_path / "run", 2, "dam-break", "--set", "end_time=0.005", "--restart", str(tmp_path / "run"))
    assert second.returncode == 0, second.stderr[-3000:]
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["steps"] == 5


@needs_petsc
def test_more_processes_than_work_is_refused_before_the_run(tmp_path):
    # The tank at 0.1 m spacing (51 particles): the first block of three is 0.2 m wide, r_e is 0.21 m
    run = _run(tmp_path / "run", 3, "hydrostatic", "--set", "particle_spacing=0.1")
    assert run.returncode == 2
    assert run.stderr.count("pycpm: error: key 'processes' = 3: 3 processes are more than this case's work") == 1
    assert "narrower than the influence radius r_e = 0.21 m; start at most 2 processes" in run.stderr
    assert not (tmp_path / "run" / "probes.csv").exists()


@needs_petsc
def test_a_launcher_that_mpi_does_not_see_is_refused_before_the_run(tmp_path):
    # The launcher's environment says 2 processes, MPI's world has 1 (mpi4py built against another MPI)
    env = dict(os.environ, OMPI_COMM_WORLD_SIZE="2", OMPI_COMM_WORLD_RANK="0")
    command = [*PYCPM, "run", "hydrostatic", "--out", str(tmp_path / "run")]
    run = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "the launcher started 2 processes but MPI sees 1" in run.stderr
    assert not (tmp_path / "run").exists()


def test_a_run_with_trapped_gas_is_refused_before_any_message():
    case = load_case("u-tube-air", ["numerics.trapped_gas=true"]).case
    particles = build_particles(case)
    with pytest.raises(NotDecomposable, match="numerics.trapped_gas = true cannot be decomposed"):
        DecomposedTimeStepper(model_of(case, particles), particles, None, "petsc-mumps", comm=None)


def test_under_a_launcher_other_commands_are_refused_on_rank_zero_only(monkeypatch, capsys):
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "2")
    for rank, said in (("0", 1), ("1", 0)):
        monkeypatch.setenv("OMPI_COMM_WORLD_RANK", rank)
        assert cli.main(["validate", "hydrostatic"]) == cli.EXIT_CASE_ERROR
        assert capsys.readouterr().err.count("only 'pycpm run' runs over processes") == said


def test_under_a_launcher_a_run_takes_a_petsc_solver(monkeypatch, capsys):
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "2")
    monkeypatch.setenv("OMPI_COMM_WORLD_RANK", "0")
    assert cli.main(["run", "hydrostatic", "--solver", "amg"]) == cli.EXIT_CASE_ERROR
    assert "key '--solver' = 'amg': a run over 2 processes takes a PETSc solver" in capsys.readouterr().err
