"""Schema of a pycpm case file (TOML), checked by Pydantic.

The keys follow ``docs/case-file.md``; everything is in SI units. This module
checks types and ranges of single values; :mod:`pycpm.case.checks` checks what
depends on several keys (dimensions, names referring to other entries).
"""

from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field

Vector = list[float]
Corners = Annotated[list[Vector], Field(min_length=2, max_length=2)]
Face = Literal["x-", "x+", "y-", "y+", "z-", "z+", "top"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)  # true is not 1.0


class TimeStep(_Strict):
    cfl: float = Field(0.2, gt=0.0, le=1.0, description="Courant number C_max of Eq. (13)")
    max: float | None = Field(None, gt=0.0, description="Upper bound on the time step [s]")
    fixed: float | None = Field(
        None, gt=0.0, description="Fixed time step [s], checked against Eq. (13) with a warning"
    )


class Fluid(_Strict):
    density: float = Field(
        gt=0.0, description="Reference density rho_0 [kg/m^3]; of a compressible fluid, at atmospheric_pressure"
    )
    viscosity: float = Field(ge=0.0, description="Dynamic viscosity mu [Pa s]")
    compressible: bool = Field(False, description="Polytropic gas (Eqs. 20-21) instead of incompressible")
    gamma: float = Field(1.4, ge=1.0, description="Polytropic exponent (Eq. 20); used only when compressible")
    sound_speed: float | None = Field(
        None,
        gt=0.0,
        description="Artificial sound speed c [m/s] of a slightly compressible liquid (PPE rows of Eq. 21's form "
        "with rho c^2 for gamma p); unset: incompressible",
    )
    vapour_pressure: float = Field(
        2339.0,
        gt=0.0,
        description="Liquid: the absolute pressure [Pa] at which it cavitates; the pressure solve's values below it "
        "are raised to it (water at 20 C: 2339 Pa); unused when compressible",
    )


class Region(_Strict):
    fluid: str = Field(description="Name of a [fluids.*] entry")
    box: Corners | None = Field(None, description="[min corner, max corner] [m]")
    polygon: Annotated[list[Vector], Field(min_length=3)] | None = Field(
        None, description="2D: closed polygon of vertices [m]"
    )
    conform: bool = Field(
        False, description="Re-space each vertical lattice column so its top particle lies on the region's top"
    )
    pack: bool = Field(
        False,
        description="Relax the region's particles within 4 L0 of a wall in their horizontal layers, so that they "
        "sit evenly beside curved walls (pycpm.generation.packing)",
    )
    pressure: float | None = Field(
        None, gt=0.0, description="Compressible fluid: initial absolute pressure [Pa]; default atmospheric_pressure"
    )
    mesh: str | None = Field(
        None, min_length=1, description="3D: a closed triangle mesh (STL, OBJ, PLY), relative to the case file"
    )
    scale: float = Field(1.0, gt=0.0, description="mesh: factor on its coordinates (0.001 for millimetres)")
    offset: Vector | None = Field(None, description="mesh: translation after the scaling [m]")


class Wall(_Strict):
    name: str = Field(min_length=1)
    box: Corners | None = Field(None, description="Container [min corner, max corner] [m]")
    open: list[Face] = Field(default_factory=list, description="Faces of the box left open")
    polyline: Annotated[list[Vector], Field(min_length=2)] | None = Field(
        None, description="2D: an open wall line; the fluid is on its left-hand side [m]"
    )
    polygon: Annotated[list[Vector], Field(min_length=3)] | None = Field(
        None, description="2D: a closed wall line, a container (fluid inside) or with obstacle an obstacle [m]"
    )
    mesh: str | None = Field(
        None,
        min_length=1,
        description="3D: a triangle mesh (STL, OBJ, PLY), relative to the case file: closed, a container (fluid "
        "inside) or with obstacle an obstacle; open, a plate with the fluid on the side its normals point to",
    )
    scale: float = Field(1.0, gt=0.0, description="mesh: factor on its coordinates (0.001 for millimetres)")
    offset: Vector | None = Field(None, description="mesh: translation after the scaling [m]")
    obstacle: bool = Field(
        False, description="box, polygon or closed mesh: a solid body with the fluid outside it, not a container"
    )
    motion: str | None = Field(None, description="Name of a [motions.*] entry")


class _Motion(_Strict):
    start: float = Field(0.0, ge=0.0, description="Time the motion starts [s]")
    stop: float | None = Field(None, gt=0.0, description="Time the motion stops [s]")


class Translation(_Motion):
    type: Literal["translation"]
    axis: Literal["x", "y", "z"]
    amplitude: float = Field(description="[m]; x(t) = amplitude sin(omega (t - start) + phase)")
    omega: float = Field(ge=0.0, description="[rad/s]")
    phase: float = Field(0.0, description="[rad]")
    ramp: float = Field(
        0.0,
        ge=0.0,
        description="[s]; the amplitude rises as (1 - cos(pi (t - start) / ramp)) / 2 over this time, "
        "so that the wall starts without a jump in acceleration (0: at once)",
    )


class Sinusoid(_Strict):
    amplitude: float = Field(description="[degrees]")
    omega: float = Field(ge=0.0, description="[rad/s]")
    phase: float = Field(0.0, description="[rad]")


class Rotation(_Motion):
    type: Literal["rotation"]
    pivot: Vector = Field(description="Centre of rotation [m]")
    amplitude: float | None = Field(None, description="2D: angle amplitude [degrees]")
    omega: float | None = Field(None, ge=0.0, description="2D: [rad/s]")
    phase: float = Field(0.0, description="2D: [rad]")
    roll: Sinusoid | None = Field(None, description="3D: rotation about x")
    pitch: Sinusoid | None = Field(None, description="3D: rotation about y")


class Table(_Motion):
    type: Literal["table"]
    file: str = Field(min_length=1, description="CSV file, relative to the case file")
    pivot: Vector | None = Field(None, description="Centre of rotation for angle tables [m]")


Motion = Annotated[Union[Translation, Rotation, Table], Field(discriminator="type")]


class Probe(_Strict):
    name: str = Field(min_length=1)
    type: Literal["pressure", "elevation", "front"]
    position: Vector | None = Field(
        None, description="pressure: a point; elevation: [x] in 2D, [x, y] in 3D; front: none"
    )
    wall: str | None = Field(None, description="Name of the wall the probe moves with")
    absolute: bool = Field(False, description="Report absolute instead of gauge pressure")
    diameter: float = Field(
        0.0,
        ge=0.0,
        description="pressure on a wall face: the sensor's diameter [m], the face averaged over a disc (3D) or a "
        "segment along the wall (2D) of it; 0: the point",
    )
    window: float = Field(
        0.0,
        ge=0.0,
        description="pressure: report the mean over the last window seconds of the per-step values [s]; 0: the "
        "value at the step",
    )


class Output(_Strict):
    probe_interval: float = Field(0.001, gt=0.0, description="[s]")
    snapshot_interval: float = Field(0.02, gt=0.0, description="[s]")
    checkpoint_interval: float = Field(
        0.1, gt=0.0, description="[s] of simulated time between checkpoints (one is also written at the end)"
    )
    directory: str | None = Field(None, description="Output folder; --out overrides it")


class Numerics(_Strict):
    linear_solver: str = Field(
        "auto", description="PPE solver: auto, pardiso, superlu, amg, gmres, petsc-hypre, petsc-gamg, petsc-mumps"
    )
    time_integration: Literal["euler", "verlet"] = Field(
        "euler",
        description="Positions of the step: the seed's r* = r + dt v* and r = r^n + dt v (euler), or the half "
        "drifts r* = r + dt v^n / 2 and r = r* + dt v / 2 (verlet: no damping of waves, second order)",
    )
    pressure_source: Literal["split", "mixed", "density"] = Field(
        "split",
        description="PPE source: div(v*) for the velocity and the density error for the positions only (split), "
        "both in one pressure (mixed), or Eq. (5)'s density alone",
    )
    density_relaxation: float = Field(
        0.05, ge=0.0, le=1.0, description="Weight alpha of the density-error term (split and mixed sources)"
    )
    error_compensation: bool = Field(
        False,
        description="Add the error-compensating source of Khayyer & Gotoh (2011) to the pressure's: the density "
        "error weighted by |div(v*)| dt and the divergence weighted by the relative density error",
    )
    divergence_relaxation: Annotated[float, Field(ge=0.0)] | Literal["auto"] = Field(
        "auto",
        description="Time tau [s] over which the pressure removes the divergence a step leaves: the source "
        "-grad v* : grad v*^T + (1 - exp(-dt / tau)) (div(v*) / dt + grad v* : grad v*^T); auto: tau = "
        "L0 / sqrt(2 |g| h), h the liquid's initial height (the time a particle that has fallen through it takes "
        "to cross one spacing); 0: removed in one step, div(v*) / dt",
    )
    clamp_negative_pressure: bool = Field(
        False,
        description="Set negative gauge pressures to zero after the solve (with air: negative absolute pressures); "
        "off, water may hold the tension a wall's suction or a decelerating jet asks for",
    )
    collision_distance: float = Field(
        0.5, ge=0.0, lt=1.0, description="Collision model distance in units of L0; 0 switches it off"
    )
    collision_restitution: float = Field(0.2, ge=0.0, le=1.0, description="Restitution of the collision model")
    shifting: float = Field(
        2.0,
        ge=0.0,
        description="Particle shifting coefficient A of D = A h |v| dt (Lind et al. 2012); 0 switches it off",
    )
    surface_shifting: bool = Field(
        False,
        description="Shift the particles on and next to the free surface too, along the surface only: the part of "
        "-D grad C along the normal (from the centroid of the particle's neighbours) removed (Lind et al. 2012)",
    )
    trapped_gas: bool = Field(
        False,
        description="With air in the model: a closed void larger than a gap that no air particle borders keeps the "
        "gas it closed over on the air's adiabat, p = p_atm (V0 / V)^gamma, as its free-surface particles' value "
        "(pycpm.physics.trapped_gas; off: p_atm)",
    )
    surface_viscosity: float = Field(
        0.1,
        ge=0.0,
        description="Coefficient beta of the pairwise viscosity nu = beta L0 sqrt(|g| L0) on and next to the free "
        "surface, where shifting does not act, and between such particles and walls along the wall normal (it "
        "damps particle-scale motion there); 0 switches it off",
    )
    surface_blend: float | None = Field(
        None,
        ge=0.75,
        lt=1.0,
        description="Void-ball clearance (in units of the ball's radius, 1 being the free-surface test's void) from "
        "which an interior particle's PPE row is blended linearly towards p = p_atm, so that its pressure changes "
        "continuously as it nears the free surface; none: the surface flag alone (a step)",
    )
    reorder_interval: int = Field(20, ge=1, description="Steps between reorderings of the particles by cell")
    max_unfitted_fraction: float = Field(
        0.4,
        gt=0.0,
        le=1.0,
        description="Largest share of the fluid particles that are interior (PPE unknowns) yet whose neighbours "
        "support only a first-order or no Taylor fit (a disordered particle distribution); above it the run fails",
    )


class Case(_Strict):
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    description: str = Field("", description="One line shown by `pycpm cases`")
    dimensions: Literal[2, 3]
    particle_spacing: float = Field(gt=0.0, description="Initial particle spacing L0 [m]")
    end_time: float = Field(gt=0.0, description="[s]")
    gravity: Vector = Field(description="[m/s^2]; the last axis is vertical")
    atmospheric_pressure: float = Field(1.013e5, gt=0.0, description="[Pa]")
    time_step: TimeStep = Field(default_factory=TimeStep)
    fluids: Annotated[dict[str, Fluid], Field(min_length=1)]
    regions: Annotated[list[Region], Field(min_length=1)]
    walls: list[Wall] = Field(default_factory=list)
    motions: dict[str, Motion] = Field(default_factory=dict)
    probes: list[Probe] = Field(default_factory=list)
    output: Output = Field(default_factory=Output)
    numerics: Numerics = Field(default_factory=Numerics)
