"""Density weights of Eqs. (7), (8) and (10) of Luo & Koh (2017), vectorised."""

import numpy as np

from pycpm.operators import _weight_kernels as kernels

#: Influence radius as a multiple of the particle spacing, r_e = 2.1 L0 (seed §3.1).
INFLUENCE_FACTOR = 2.1


def influence_radius(particle_spacing: float) -> float:
    """r_e = 2.1 L0."""
    return INFLUENCE_FACTOR * particle_spacing


_density_scalar = {2: kernels.density_weight_2d.py_func, 3: kernels.density_weight_3d.py_func}


def density_weight(r, re: float, dimensions: int) -> np.ndarray:
    """Weight of Eq. (7) (2D, corrected inner branch) or Eq. (8) (3D) at distances r."""
    if dimensions not in _density_scalar:
        raise ValueError(f"dimensions must be 2 or 3, got {dimensions}")
    f = np.vectorize(_density_scalar[dimensions], otypes=[float])
    return f(np.asarray(r, dtype=float), re)


def compressible_weight(r, re: float) -> np.ndarray:
    """Weight w2 of Eq. (10), used for the density of compressible air."""
    f = np.vectorize(kernels.compressible_weight.py_func, otypes=[float])
    return f(np.asarray(r, dtype=float), re)
