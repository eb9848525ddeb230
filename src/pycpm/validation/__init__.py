"""Validations against experiment and theory: each runs a case, compares, tabulates and plots.

``VALIDATIONS`` maps a name to its module; each module has ``run(resolution, out)``
returning a :class:`~pycpm.validation.report.Validation`, for ``resolution`` "coarse"
(what CI runs) or "full" (the resolution of the figures in docs/ and validation/README.md).
"""

from pycpm.validation import (
    air_pocket,
    air_water_hydrostatic,
    dam_break,
    dam_break_3d,
    hydrostatic,
    hydrostatic_3d,
    hydrostatic_chamfered,
    hydrostatic_cylinder,
    lobovsky,
    seawall,
    sloshing,
    sloshing_3d,
    sloshing_3d_prismatic,
    sloshing_cylinder,
    sloshing_modes_3d,
    sloshing_stability,
    spheric_dam_break_3d,
    tank_acceleration,
    tank_tilt,
    u_tube_air,
    u_tube_air_open,
    wave_flume,
)

VALIDATIONS = {
    "hydrostatic": hydrostatic,
    "dam-break": dam_break,
    "sloshing": sloshing,
    "sloshing-stability": sloshing_stability,
    "tank-acceleration": tank_acceleration,
    "tank-tilt": tank_tilt,
    "wave-flume": wave_flume,
    "seawall": seawall,
    "air-water-hydrostatic": air_water_hydrostatic,
    "u-tube-air": u_tube_air,
    "u-tube-air-open": u_tube_air_open,
    "air-pocket": air_pocket,
    "hydrostatic-3d": hydrostatic_3d,
    "hydrostatic-cylinder": hydrostatic_cylinder,
    "hydrostatic-chamfered": hydrostatic_chamfered,
    "dam-break-3d": dam_break_3d,
    "sloshing-modes-3d": sloshing_modes_3d,
    "sloshing-3d": sloshing_3d,
    "sloshing-3d-prismatic": sloshing_3d_prismatic,
    "sloshing-cylinder": sloshing_cylinder,
    "lobovsky-dam-break": lobovsky,
    "spheric-dam-break-3d": spheric_dam_break_3d,
}

__all__ = ["VALIDATIONS"]
