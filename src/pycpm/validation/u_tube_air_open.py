"""The air spring of a narrower U-tube with air over both legs (built-in case ``u-tube-air-open``): the mass-spring
model of :mod:`pycpm.validation.u_tube_air`, with the open leg's air venting at its top."""

from pathlib import Path

from pycpm.validation import u_tube_air
from pycpm.validation.report import Validation


def run(resolution: str, out: Path) -> Validation:
    """The built-in ``u-tube-air-open``."""
    return u_tube_air.validate("u-tube-air-open", resolution, out)
