"""Swirling sloshing under roll and pitch in a prismatic tank from a mesh (built-in case
``sloshing-3d-prismatic``): ``sloshing-3d``'s excitation, probes, resolutions and checks (a swirl of
at least three revolutions in one direction, round, and the run completed: no particle out of the
mesh tank) on ``prismatic-tank.stl``, the same box with the corners of its y-z section chamfered.

Not in CI: its coarse run takes minutes, as ``sloshing-3d``'s.
"""

from pathlib import Path

from pycpm.validation.report import Validation
from pycpm.validation.sloshing_3d import run_case


def run(resolution: str, out: Path) -> Validation:
    return run_case("sloshing-3d-prismatic", resolution, out)
