"""Comparison figures of the validations: panels of lines, simulation against reference."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def figure(path: Path, title: str, panels, columns: int | None = None) -> Path:
    """``panels``: (x label, y label, [(x, y, label), ...]), in rows of ``columns`` (default: one row); the
    first series is drawn as a line, series labelled as data (Martin & Moyce, ...) as markers."""
    columns = columns or len(panels)
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(6 * columns, 4.5 * rows), squeeze=False)
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    for ax, (xlabel, ylabel, series) in zip(axes.ravel(), panels):
        for x, y, label in series:
            if "Moyce" in label or "data" in label:
                ax.plot(x, y, "o", label=label, markerfacecolor="none")
            else:
                ax.plot(x, y, "-", label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
