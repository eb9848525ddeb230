"""Figures (Matplotlib, headless): particles, and the probe series, last state and animation of a run folder."""

import tomllib
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from pycpm.io.vtk import read_snapshot  # noqa: E402
from pycpm.particles import Kind, ParticleSet  # noqa: E402

_STYLE = {Kind.FLUID: ("tab:blue", "fluid"), Kind.WALL: ("black", "wall"), Kind.DUMMY: ("tab:gray", "dummy")}


def plot_particles(
    particles: ParticleSet, path: Path, title: str = "", colour: str = "kind", atmospheric_pressure: float = 0.0
) -> Path:
    """Particles coloured by kind (fluids by name) or by gauge pressure; 3D as an oblique projection."""
    dim = particles.dimensions
    figure = plt.figure(figsize=(8, 6))
    axes = figure.add_subplot(projection="3d" if dim == 3 else None)
    size = max(0.5, min(8.0, 2.0e4 / max(1, len(particles))))
    if colour == "pressure":
        shown = particles.kind != Kind.DUMMY
        points = axes.scatter(
            *particles.position[shown].T,
            s=size,
            linewidths=0,
            cmap="viridis",
            c=particles.pressure[shown] - atmospheric_pressure,
        )
        figure.colorbar(points, ax=axes, label="gauge pressure [Pa]")
        return _finish(figure, axes, path, title, dim, legend=False)
    for kind, (colour_name, label) in _STYLE.items():
        selected = particles.kind == kind
        if kind == Kind.FLUID:
            for f, name in enumerate(particles.fluid_names):
                chosen = selected & (particles.fluid == f)
                if chosen.any():
                    _scatter(axes, particles.position[chosen], size, None, name)
        elif selected.any():
            _scatter(axes, particles.position[selected], size, colour_name, label)
    return _finish(figure, axes, path, title, dim, legend=True)


def plot_final_state(
    particles: ParticleSet, case_name: str, simulated_time: float, atmospheric_pressure: float, path: Path
) -> Path:
    """A run's ``particles.png``: its last state coloured by gauge pressure, titled with the case and the time."""
    title = f"{case_name}: t = {simulated_time:.3f} s"
    return plot_particles(particles, path, title, colour="pressure", atmospheric_pressure=atmospheric_pressure)


def _finish(figure, axes, path, title, dim, legend):
    labels = ("x [m]", "y [m]", "z [m]")
    axes.set_xlabel(labels[0])
    axes.set_ylabel(labels[1])
    if dim == 3:
        axes.set_zlabel(labels[2])
    else:
        axes.set_aspect("equal")
    if legend:
        axes.legend(loc="upper right", markerscale=4)
    axes.set_title(title)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return Path(path)


def _scatter(axes, points, size, colour, label):
    axes.scatter(*points.T, s=size, c=colour, label=label, linewidths=0)


#: Probe types: axis label of their values.
_UNITS = {"pressure": "gauge pressure [Pa]", "elevation": "free-surface height [m]", "front": "front x [m]"}


def plot_run(directory: Path) -> list[Path]:
    """Figures of a run folder (finished or running) into DIR/plots/: one PNG of probe series per probe type
    (with reference data where the case has some), the last state coloured by pressure, and an animation
    (GIF) of the snapshots. Returns the files written."""
    directory = Path(directory)
    case = tomllib.loads((directory / "case.toml").read_text(encoding="utf-8"))
    out = directory / "plots"
    out.mkdir(exist_ok=True)
    written = []
    probes = np.genfromtxt(directory / "probes.csv", delimiter=",", names=True, ndmin=1)
    for kind, label in _UNITS.items():
        chosen = [p for p in case.get("probes", []) if p["type"] == kind]
        if not chosen or len(probes) < 2:
            continue
        figure, axes = plt.subplots(figsize=(8, 4.5))
        for probe in chosen:
            axes.plot(probes["time"], probes[probe["name"]], label=probe["name"])
        if kind == "pressure" and any(p.get("absolute") for p in chosen):
            label = "pressure [Pa] (absolute where the probe asks)"
        _reference(case, kind, axes)
        axes.set_xlabel("t [s]")
        axes.set_ylabel(label)
        axes.grid(True, alpha=0.3)
        axes.legend()
        axes.set_title(f"{case['name']}: {kind} probes")
        figure.tight_layout()
        written.append(out / f"{kind}.png")
        figure.savefig(written[-1], dpi=110)
        plt.close(figure)
    snapshots = sorted(
        [*(directory / "snapshots").glob("particles_*.vtu"), *(directory / "snapshots").glob("particles_*.pvtu")]
    )
    if snapshots:
        last = read_snapshot(snapshots[-1])
        written.append(_snapshot_figure(last, case, out / "particles.png"))
        written.append(_animation(snapshots, case, out / "animation.gif"))
    return written


def _reference(case, kind, axes) -> None:
    """The dam break's front against Martin & Moyce (1952), in metres and seconds of this case."""
    if case["name"] != "dam-break" or kind != "front":
        return
    from pycpm.validation.dam_break import GRAVITY, WIDTH, reference

    data = reference("martin_moyce_1952_front.csv")
    axes.plot(data[:, 0] / np.sqrt(2 * GRAVITY / WIDTH), data[:, 1] * WIDTH, "o", mfc="none", label="Martin & Moyce")


def _snapshot_figure(arrays, case, path) -> Path:
    figure, axes = plt.subplots(figsize=(8, 5))
    _draw(axes, arrays, case)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return Path(path)


def _draw(axes, arrays, case, limits=None):
    """Fluid coloured by gauge pressure, walls in black, in the x-y plane (3D: seen from the side)."""
    kind, points = arrays["kind"], arrays["points"]
    vertical = case["dimensions"] - 1
    fluid = kind == Kind.FLUID
    size = max(0.5, min(8.0, 2.0e4 / max(1, len(kind))))
    axes.scatter(points[kind == Kind.WALL, 0], points[kind == Kind.WALL, vertical], s=size, c="black", linewidths=0)
    shown = axes.scatter(
        points[fluid, 0], points[fluid, vertical], s=size, c=arrays["pressure"][fluid], cmap="viridis", linewidths=0,
        vmin=None if limits is None else limits[0], vmax=None if limits is None else limits[1],
    )  # fmt: skip
    axes.set_aspect("equal")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("xyz"[vertical] + " [m]")
    return shown


def _animation(snapshots, case, path, frames: int = 60) -> Path:
    """A GIF of at most ``frames`` snapshots, evenly chosen, one pressure colour scale throughout."""
    chosen = [snapshots[k] for k in np.unique(np.linspace(0, len(snapshots) - 1, frames).astype(int))]
    states = [read_snapshot(s) for s in chosen]
    low = min(float(s["pressure"][s["kind"] == Kind.FLUID].min(initial=0.0)) for s in states)
    high = max(float(s["pressure"][s["kind"] == Kind.FLUID].max(initial=1.0)) for s in states)
    figure, axes = plt.subplots(figsize=(7, 4.5))
    shown = _draw(axes, states[0], case, (low, high))
    figure.colorbar(shown, ax=axes, label="gauge pressure [Pa]")
    every = np.concatenate([s["points"] for s in states])
    vertical = case["dimensions"] - 1
    axes.set_xlim(every[:, 0].min(), every[:, 0].max())
    axes.set_ylim(every[:, vertical].min(), every[:, vertical].max())

    def frame(k):
        for collection in list(axes.collections):
            collection.remove()
        _draw(axes, states[k], case, (low, high))
        axes.set_title(f"{case['name']}: snapshot {chosen[k].stem}")

    animation = FuncAnimation(figure, frame, frames=len(states))
    animation.save(path, writer=PillowWriter(fps=10))
    plt.close(figure)
    return Path(path)
