"""3D hydrostatics in a tank from a triangle mesh: the checks of :mod:`pycpm.validation.hydrostatic` on the
built-in case ``hydrostatic-chamfered``."""

from pathlib import Path

from pycpm.validation.hydrostatic import run_case
from pycpm.validation.hydrostatic_3d import RESOLUTIONS
from pycpm.validation.report import Validation


def run(resolution: str, out: Path) -> Validation:
    return run_case("hydrostatic-chamfered", RESOLUTIONS[resolution], resolution, out)
