"""Checkpoint and restart: a run stopped half-way and restarted gives the uninterrupted run's probes, bitwise."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from xml.etree import ElementTree

import numba
import numpy as np
import pytest

from pycpm.case import CaseError, load_case
from pycpm.checkpoint import FILE_NAME, load
from pycpm.cli import main
from pycpm.parallel import set_threads
from pycpm.simulation import Simulation

COARSE = ["particle_spacing=0.02", "output.snapshot_interval=0.02", "output.checkpoint_interval=0.01"]


@pytest.fixture
def one_thread():
    before = numba.get_num_threads()
    set_threads(1)
    yield
    set_threads(before)


@pytest.mark.parametrize("name, end", [("dam-break", 0.08), ("tank-tilt", 0.1)])
def test_restart_reproduces_the_uninterrupted_run_bitwise(name, end, tmp_path, one_thread):
    whole = tmp_path / "whole"
    Simulation(load_case(name, COARSE + [f"end_time={end}"]).case, whole).run(progress=False)
    half = tmp_path / "half"
    first = Simulation(load_case(name, COARSE + [f"end_time={end / 2}"]).case, half).run(progress=False)
    assert first.status == "completed" and (half / FILE_NAME).is_file()
    second = Simulation(load_case(name, COARSE + [f"end_time={end}"]).case, half, restart=half).run(progress=False)
    assert second.status == "completed" and second.steps > first.steps
    assert (half / "probes.csv").read_bytes() == (whole / "probes.csv").read_bytes()
    a, b = load(whole), load(half)
    for field in ("position", "velocity", "pressure"):
        np.testing.assert_array_equal(getattr(a.particles, field), getattr(b.particles, field))
    pvd = (half / "snapshots" / "particles.pvd").read_text()
    assert pvd.count("<DataSet") == len(list((whole / "snapshots").glob("*.vtu")))


def test_restart_refuses_another_case(tmp_path):
    Simulation(load_case("dam-break", COARSE + ["end_time=0.01"]).case, tmp_path).run(progress=False)
    other = load_case("dam-break", COARSE + ["end_time=0.02", "gravity=[0.0,-9.0]"]).case
    with pytest.raises(CaseError, match="gravity"):
        Simulation(other, tmp_path, restart=tmp_path)
    with pytest.raises(CaseError, match="checkpoint"):
        Simulation(other, tmp_path / "nothing", restart=tmp_path / "nothing")


def test_cli_restart_continues_in_the_folder(tmp_path, capsys):
    out = tmp_path / "run"
    common = ["--set", "particle_spacing=0.02", "--threads", "1"]
    assert main(["run", "dam-break", "--out", str(out), "--set", "end_time=0.02", *common]) == 0
    assert main(["run", "dam-break", "--restart", str(out), "--set", "end_time=0.04", *common]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulated_time"] == pytest.approx(0.04)
    times = np.genfromtxt(out / "probes.csv", delimiter=",", names=True)["time"]
    np.testing.assert_allclose(times, np.arange(41) * 0.001, atol=1e-12)  # No gap, no duplicate


def test_sigterm_stops_after_the_step_with_a_checkpoint(tmp_path):
    case = load_case("dam-break", COARSE + ["end_time=0.5"]).case
    simulation = Simulation(case, tmp_path)

    def stop_once(sim):
        if sim.stepper.steps == 5:
            os.kill(os.getpid(), signal.SIGTERM)

    assert threading.current_thread() is threading.main_thread()
    summary = simulation.run(progress=False, on_step=stop_once)
    assert summary.status == "interrupted" and "SIGTERM" in summary.reason
    assert summary.steps == 5
    saved = load(tmp_path)
    assert saved.schedule.next_probe > simulation.time - 1e-12
    np.testing.assert_array_equal(saved.particles.position, simulation.particles.position)
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "interrupted"


@pytest.mark.slow  # 24 s: five processes
def test_sigkill_at_random_moments_leaves_readable_files_and_a_restartable_checkpoint(tmp_path):
    """Killed hard (SIGKILL) at three random moments, each time every file in the folder reads whole and the run
    restarts from its checkpoint; the last restart completes."""
    out = tmp_path / "run"
    common = [sys.executable, "-m", "pycpm.cli", "run", "dam-break", "--threads", "1"]
    sets = ["--set", "particle_spacing=0.02", "--set", "output.checkpoint_interval=0.002"]
    sets += ["--set", "output.snapshot_interval=0.002", "--set", "end_time=0.4"]
    rng = np.random.default_rng(7)
    for attempt in range(3):
        restart = ["--restart", str(out)] if (out / FILE_NAME).is_file() else ["--out", str(out)]
        process = subprocess.Popen(common + restart + sets, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(4.0, 8.0))
        process.kill()
        process.wait()
        # Whatever exists reads whole (a kill before a file's first write leaves it absent).
        if (out / "case.toml").is_file():
            tomllib.loads((out / "case.toml").read_text())
        if (out / "probes.csv").is_file():
            probes = np.genfromtxt(out / "probes.csv", delimiter=",", names=True, ndmin=1)
            assert np.all(np.isfinite(probes["time"])) and np.all(np.diff(probes["time"]) > 0)
        if (out / "snapshots" / "particles.pvd").is_file():
            index = ElementTree.parse(out / "snapshots" / "particles.pvd").getroot()
            for entry in index.iter("DataSet"):
                snapshot = (out / "snapshots" / entry.get("file")).read_bytes()  # Listed means whole
                assert snapshot.startswith(b"<?xml") and snapshot.rstrip().endswith(b"</VTKFile>")
        if (out / FILE_NAME).is_file():
            assert np.isfinite(load(out).particles.position).all()
    assert (out / FILE_NAME).is_file(), "no checkpoint written in three runs of 4-8 s"
    finished = subprocess.run(common + ["--restart", str(out)] + sets, capture_output=True, text=True)
    assert finished.returncode == 0, finished.stderr
    probes = np.genfromtxt(out / "probes.csv", delimiter=",", names=True)
    np.testing.assert_allclose(probes["time"], np.arange(401) * 0.001, atol=1e-9)


@pytest.mark.parametrize("solver", ["superlu", "pardiso", "amg"])
def test_same_case_threads_and_solver_give_bitwise_identical_runs(solver, tmp_path):
    """Determinism at the machine's thread count: two runs, the same bytes in probes.csv and the same final state."""
    if solver == "pardiso":
        pytest.importorskip("pypardiso")
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        case = load_case("dam-break", COARSE + ["end_time=0.05"]).case
        Simulation(case, out, solver).run(progress=False)
        runs.append(out)
    assert (runs[0] / "probes.csv").read_bytes() == (runs[1] / "probes.csv").read_bytes()
    a, b = load(runs[0]), load(runs[1])
    np.testing.assert_array_equal(a.particles.position, b.particles.position)


def test_second_sigint_stops_at_once_and_keeps_the_last_checkpoint(tmp_path):
    case = load_case("dam-break", COARSE + ["end_time=0.5"]).case
    simulation = Simulation(case, tmp_path)

    def interrupt_twice(sim):
        if sim.stepper.steps == 15:
            os.kill(os.getpid(), signal.SIGINT)  # Stop after this step...
            os.kill(os.getpid(), signal.SIGINT)  # ...no: at once

    before = signal.getsignal(signal.SIGINT)  # Python's default, or SIG_IGN in a background job
    summary = simulation.run(progress=False, on_step=interrupt_twice)
    assert summary.status == "interrupted" and "during a step" in summary.reason
    saved = load(tmp_path)  # The checkpoint before the interruption, whole
    assert saved._meta["stepper"]["steps"] < 15 and np.isfinite(saved.particles.position).all()
    assert signal.getsignal(signal.SIGINT) is before  # Handlers restored


def test_a_restart_keeps_the_gas_of_a_trapped_void(tmp_path, one_thread):
    # At L0 = 0.02 m the 1 cm slit of the air pocket's left tank is closed: the void over its water is trapped gas
    # (physics.trapped_gas) from the first step, and a restart must carry its grid and amount on
    keys = COARSE + ["time_step.fixed=0.001", "end_time=0.02", "numerics.trapped_gas=true"]
    run = Simulation(load_case("air-pocket", keys).case, tmp_path)
    summary = run.run(progress=False)
    saved = run.stepper.trapped
    assert saved.amount.max() > 0.1  # m^2: the left tank's top, 1 m by about 0.3 m
    assert summary.trapped_gas_steps == summary.steps  # Closed from the first step, and counted
    assert (
        summary.trapped_gas_gauge[0] <= saved.gauge_range()[0] <= saved.gauge_range()[1] <= summary.trapped_gas_gauge[1]
    )
    resumed = Simulation(load_case("air-pocket", keys).case, tmp_path / "again", restart=tmp_path).stepper.trapped
    for field in ("labels", "low", "amount"):
        np.testing.assert_array_equal(getattr(resumed, field), getattr(saved, field))
    assert resumed.cell == saved.cell
