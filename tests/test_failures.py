"""Each numerical failure stops the run with status ``failed``, its reason, the last good checkpoint and every
probe row written so far."""

import json

import numpy as np
import pytest

from pycpm.case import load_case
from pycpm.checkpoint import load
from pycpm.linalg import SolverError
from pycpm.physics import step as time_step
from pycpm.simulation import Simulation

CASE = ["particle_spacing=0.02", "end_time=0.05", "output.checkpoint_interval=0.005"]
BREAK_AT = 12  # The step after which the state is spoilt


def _spoil_velocity(value):
    def spoil(stepper):
        stepper.particles.velocity[np.flatnonzero(stepper.particles.kind == 0)[0]] = value

    return spoil


def _vacuum(stepper):
    stepper.particles.pressure[np.flatnonzero(stepper.particles.kind == 0)[0]] = 0.0


def _throw_out(stepper):
    first = np.flatnonzero(stepper.particles.kind == 0)[0]
    stepper.particles.position[first] = [50.0, 50.0]


def _fail_solve(*args, **kwargs):
    raise SolverError("pardiso: relative residual 3.2e-02 above 1e-08; try --solver superlu")


# The fit-fallback class on a real flow: the column's surge at L0 = 0.02 m has at most 22 % of its fluid
# interior with a first-order fit (the default limit is 40 %), 2 % by t = 0.15 s; a limit of 1 % is crossed
# (measured with the default band numerics, which it keeps).
FIT_LIMIT = [
    "end_time=0.3",
    "numerics.max_unfitted_fraction=0.01",
    "numerics.surface_shifting=false",
    "numerics.surface_viscosity=0.1",
]


@pytest.mark.parametrize(
    "spoil, patch_solver, extra, reason",
    [
        (_spoil_velocity([np.nan, 0.0]), False, [], "NaN"),
        (_throw_out, False, [], "left the closed tank"),
        (_vacuum, False, [], "zero absolute pressure"),
        (_spoil_velocity([1e7, 0.0]), False, [], "time step collapsed"),
        (None, True, [], "residual"),
        (None, False, FIT_LIMIT, "first-order or no Taylor fit"),
    ],
    ids=["nan", "left-domain", "vacuum", "step-collapse", "solver", "fit-fallback"],
)
def test_failure_keeps_checkpoint_and_probes(spoil, patch_solver, extra, reason, tmp_path, monkeypatch):
    case = load_case("dam-break", CASE + extra).case
    simulation = Simulation(case, tmp_path)
    original = time_step.TimeStepper.step

    def step(self, dt):
        if patch_solver and self.steps == BREAK_AT:
            monkeypatch.setattr(time_step, "solve", _fail_solve)
        original(self, dt)
        if spoil is not None and self.steps == BREAK_AT:
            spoil(self)

    monkeypatch.setattr(time_step.TimeStepper, "step", step)
    summary = simulation.run(progress=False)
    assert summary.status == "failed" and reason in summary.reason, summary.reason
    assert "checkpoint" in summary.reason
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["status"] == "failed" and reason in written["reason"]
    saved = load(tmp_path)  # The last good state: before the failure, finite, restartable
    assert 0 < saved.schedule.next_probe <= summary.simulated_time + 1e-12
    assert np.isfinite(saved.particles.velocity).all() and np.abs(saved.particles.position).max() < 1.0
    probes = np.genfromtxt(tmp_path / "probes.csv", delimiter=",", names=True)
    assert len(probes) >= 10 and np.all(np.diff(probes["time"]) > 0)
    resumed = Simulation(load_case("dam-break", CASE + extra).case, tmp_path, restart=tmp_path)
    assert resumed.time == pytest.approx(saved._meta["stepper"]["time"])


def test_fluid_out_of_an_open_tank_is_taken_out_of_the_run_and_counted(tmp_path, monkeypatch):
    """Spray over the top of an open tank that falls outside it is not a failure: the particle leaves the run,
    summary.json counts it and says which share of the mass left, and the checkpoint restarts without it."""
    case = load_case("dam-break", CASE + ['walls.tank.open=["top"]']).case
    simulation = Simulation(case, tmp_path)
    fluid = simulation.particles.count(0)
    original = time_step.TimeStepper.step

    def step(self, dt):
        original(self, dt)
        if self.steps == BREAK_AT:
            _throw_out(self)

    monkeypatch.setattr(time_step.TimeStepper, "step", step)
    summary = simulation.run(progress=False)
    assert summary.status == "completed", summary.reason
    assert summary.removed_particles == 1 and summary.particles["fluid"] == fluid - 1
    assert any("1 fluid particles (2 % of the fluid's mass) left the domain" in w for w in summary.warnings)
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["removed_particles"] == 1
    resumed = Simulation(load_case("dam-break", CASE + ['walls.tank.open=["top"]']).case, tmp_path, restart=tmp_path)
    assert resumed.particles.count(0) == fluid - 1 and resumed.schedule.removed == 1
    # tau as resolved from the column at the start, not from the collapsed column of the restart
    tau = simulation.stepper.model.numerics.divergence_relaxation
    assert resumed.stepper.model.numerics.divergence_relaxation == tau == pytest.approx(0.02 / np.sqrt(2 * 9.81 * 0.2))
