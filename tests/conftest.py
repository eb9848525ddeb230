import numpy as np
import pytest


def perturbed_lattice(dim: int, cells: int, spacing: float, perturbation: float, seed: int = 0, margin: int = 0):
    """A lattice of ``cells + 1 + 2 margin`` nodes per axis, each moved by up to ``perturbation`` L0."""
    rng = np.random.default_rng(seed)
    axis = np.arange(-margin, cells + margin + 1)
    nodes = np.stack(np.meshgrid(*[axis] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    points = nodes * spacing + rng.uniform(-perturbation, perturbation, nodes.shape) * spacing
    return nodes, points


@pytest.fixture
def lattice():
    return perturbed_lattice
