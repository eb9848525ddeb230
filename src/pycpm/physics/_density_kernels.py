"""Numba kernel of the weight sums behind Eqs. (6) and (9)."""

import math

import numba
import numpy as np

from pycpm.operators._weight_kernels import compressible_weight, density_weight_2d, density_weight_3d


@numba.njit(cache=True, parallel=True)
def weight_sums(positions, offsets, indices, compressible, radius):
    """sum_j w(r_ij) over the neighbours of each particle: Eq. (7)/(8), or Eq. (10) where compressible."""
    n, dim = positions.shape
    sums = np.zeros(n)
    for i in numba.prange(n):
        s = 0.0
        for p in range(offsets[i], offsets[i + 1]):
            j = indices[p]
            r2 = 0.0
            for a in range(dim):
                d = positions[j, a] - positions[i, a]
                r2 += d * d
            r = math.sqrt(r2)
            if compressible[i]:
                s += compressible_weight(r, radius)
            elif dim == 2:
                s += density_weight_2d(r, radius)
            else:
                s += density_weight_3d(r, radius)
        sums[i] = s
    return sums
