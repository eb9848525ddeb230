"""Figures of particles (Matplotlib, headless)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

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
