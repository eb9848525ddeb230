"""A liquid cavitates at its vapour pressure (``fluids.NAME.vapour_pressure``): the solve's pressures below it are
raised to it, so that water pulled apart opens a cavity instead of holding a tension below absolute zero."""

import numpy as np
import pytest

from pycpm.case import load_case
from pycpm.generation.builder import build_particles
from pycpm.particles import Kind
from pycpm.simulation import Simulation
from pycpm.stepping import stepper_for

G = 981.0  # 100 g, upwards: holding the 0.2 m column on its floor would take 196 kPa of tension
HEIGHT = 0.2
PULLED = ["particle_spacing=0.01", f"gravity=[0.0, {G}]", "end_time=0.005", "time_step.fixed=0.001"]


def test_a_column_pulled_off_its_floor_rises_against_the_atmosphere_over_a_vapour_cavity():
    # Gravity pulls the column up and off its floor; the atmosphere pushes on its free surface and the cavity under
    # it holds the vapour pressure, so the column's mean acceleration is g - (p_atm - p_v) / (rho H), half of g
    # here (the free-surface layer, at p_atm, starts from rest; the interior's mean: 485.5, 486.0 and 486.1 m/s^2 at
    # L0 = 0.02, 0.01 and 0.005 m against 486.2). Held in tension (before the floor) the water at the floor would
    # read -95 kPa absolute and the column would not move.
    case = load_case("hydrostatic", PULLED).case
    stepper = stepper_for(case, build_particles(case), "superlu")
    dt = 0.001
    stepper.step(dt)
    p = stepper.particles
    water = p.kind == Kind.FLUID
    vapour = case.fluids["water"].vapour_pressure
    assert p.pressure[water].min() == pytest.approx(vapour, rel=1e-12)
    expected = G - (case.atmospheric_pressure - vapour) / (1000.0 * HEIGHT)
    interior = water & ~stepper.diagnostics.surface
    assert np.mean(p.velocity[interior, 1]) / dt == pytest.approx(expected, rel=0.002)
    assert stepper.diagnostics.cavitating > 0.3 * water.sum()  # The lower half, at least


def test_a_cavitating_run_completes_and_counts_its_steps(tmp_path):
    # The run that the check of zero absolute pressure ended at its first step. Once the column has left its floor
    # the gap under it is a free surface (one phase: at p_atm), so the cavity's steps are the first few.
    cavitating = []
    summary = Simulation(load_case("hydrostatic", PULLED).case, tmp_path).run(
        progress=False, on_step=lambda simulation: cavitating.append(simulation.stepper.diagnostics.cavitating)
    )
    assert summary.status == "completed", summary.reason
    assert summary.steps == 5 and cavitating[0] > 0
    assert summary.cavitation_steps == np.count_nonzero(cavitating)
